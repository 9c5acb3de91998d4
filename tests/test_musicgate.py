"""The music gate: only music with a beat is danced (issue 17, part 3).

Real signals the tests make themselves: espeak-ng speech, applause-like clap trains, pink room
noise at -40 dBFS, a sine tone, synthetic tunes, and a tune with speech 10 dB below it.
"""

from __future__ import annotations

import shutil
import warnings

import numpy as np
import pytest

from livedance.audio import soundscape as ss
from livedance.audio.beats import OnlineBeatTracker
from livedance.audio.io import load_audio, write_audio
from livedance.audio.musicgate import DECISION, TRACE, MusicGate, beat_note, music_share
from livedance.audio.synth import click_track, make_tune
from livedance.cli import main
from livedance.stream import check_streaming, identical

SR = 22050
needs_espeak = pytest.mark.skipif(shutil.which("espeak-ng") is None,
                                  reason="espeak-ng not installed (apt-get install espeak-ng)")


@pytest.fixture(scope="module")
def gate():
    return MusicGate(SR)


def tune(bpm=120, meter=4, seconds=20.0, seed=0):
    bars = int(np.ceil(seconds * bpm / 60.0 / meter))
    return make_tune(bpm, meter, bars=bars, sr=SR, seed=seed).y


@pytest.fixture(scope="module")
def speech():
    if shutil.which("espeak-ng") is None:
        pytest.skip("espeak-ng not installed (apt-get install espeak-ng)")
    return {f"{v} {r}": ss.speech(20.0, v, r, seed=i)
            for i, (v, r) in enumerate([("en-us", 160), ("en-gb+f3", 130), ("de+m3", 200)])}


# ------------------------------------------------------------------ what is music
@pytest.mark.parametrize("bpm, meter", [(120, 4), (90, 3), (170, 4), (70, 4)])
def test_a_tune_is_gated_as_music_within_three_seconds(gate, bpm, meter):
    dec = gate.process(tune(bpm, meter, seed=bpm))
    assert dec.dtype == DECISION
    assert np.allclose(np.diff(dec["time"]), 0.1)
    assert music_share(dec, skip=3.0) > 0.95
    assert dec["time"][dec["music"]][0] < 3.0
    # the held tempo is the tune's (or its double or half)
    bpm_held = np.nanmedian(dec["bpm"][dec["music"]])
    assert min(abs(np.log2(bpm_held / bpm) - k) for k in (-1, 0, 1)) < 0.05


@needs_espeak
def test_espeak_speech_in_several_voices_is_not_music(gate, speech):
    for name, y in speech.items():
        assert music_share(gate.process(y), skip=3.0) < 0.05, name


@needs_espeak
def test_speech_that_starts_a_stream_never_opens_the_gate(gate, speech):
    # each cut is a fresh stream, as after a pause (the engine resets the gate at a section's
    # start): no window may reach before it into the zeros of the empty history, where speech
    # starting abruptly correlated by chance and opened the gate at 1.9 s (3 of these 48 cuts)
    for name, y in speech.items():
        for room in (False, True):
            z0 = y + ss.pink_noise(len(y) / SR, -55.0, seed=7)[:len(y)] if room else y
            for j in range(0, 15, 2):
                dec = gate.process(z0[j * SR:(j + 6) * SR].astype(np.float32))
                assert not dec["music"].any(), (name, room, j)


def test_applause_like_clap_trains_are_not_music(gate):
    for i, rate in enumerate((4, 15, 60)):
        y = ss.applause(20.0, rate, seed=i)
        assert music_share(gate.process(y), skip=3.0) < 0.1, rate


def test_pink_room_noise_at_minus_40_dbfs_is_not_music(gate):
    y = ss.pink_noise(20.0, -40.0, seed=3)
    assert abs(ss.rms_db(y) + 40.0) < 0.01
    assert not gate.process(y)["music"].any()


@pytest.mark.parametrize("freq", [110.0, 440.0, 1000.0])
def test_a_sine_tone_is_not_music(gate, freq):
    assert not gate.process(ss.tone(15.0, freq))["music"].any()


def test_a_metronome_is_music_inside_the_beat_range_and_not_at_300_bpm(gate):
    assert music_share(gate.process(click_track(120, 4, 20.0, sr=SR).y), skip=3.0) > 0.9
    assert not gate.process(click_track(300, 4, 20.0, sr=SR).y)["music"].any()


@needs_espeak
def test_a_tune_with_speech_10_db_below_it_is_still_music(gate, speech):
    y = tune(110, 4, seed=4)
    for name, s in speech.items():
        mixed = ss.mix(y, s, 10.0)
        assert music_share(gate.process(mixed), skip=3.0) > 0.8, name


# ------------------------------------------------------------------ latency
@needs_espeak
def test_the_gate_opens_within_3_s_of_the_music_and_closes_within_3_s_after(gate, speech):
    talk = list(speech.values())
    y = np.concatenate([talk[0][:10 * SR], tune(125, 4, 20.0, seed=5)[:20 * SR],
                        talk[1][:10 * SR]])
    dec = gate.process(y)
    t, m = dec["time"], dec["music"]
    assert not m[t < 10.0].any()  # the announcer is not danced
    opened = t[m & (t >= 10.0)][0]
    assert opened - 10.0 < 3.0
    assert m[(t > opened) & (t < 30.0)].all()  # no gap in the music
    closed = t[~m & (t >= 30.0)][0]
    assert closed - 30.0 < 3.0  # bench/music_gate.py: median 1.8 s on real music
    assert not m[t > closed].any()


def test_the_trace_says_why_the_gate_opened_when_it_did_and_changes_nothing(gate):
    """``trace=True`` keeps per hop what the decision saw: the same decisions, and the hops
    before the opening show which test held it back."""
    y = np.concatenate([ss.pink_noise(3.0, -40.0), tune(120, 4, 8.0, seed=3)])
    g = MusicGate(SR, trace=True)
    dec = g.process(y)
    assert identical(dec, gate.process(y))
    tr = g.traced()
    assert tr.dtype == TRACE and len(tr) == len(dec)
    assert np.array_equal(tr["time"], dec["time"]) and np.array_equal(tr["music"], dec["music"])
    assert np.array_equal(tr["salience"], dec["salience"])
    k = int(np.flatnonzero(dec["music"])[0])
    assert dec["time"][k] > 3.0  # not in the noise
    # it opened after open_hops hops that passed a way to open, and none of the noise's did
    ways = tr["by_salience"] | tr["by_comb"]
    assert ways[k - g.open_hops + 1:k + 1].all()
    assert not ways[tr["time"] < 3.0].any()
    assert (tr["need"] >= g.open_salience).all() and tr["active"][k]
    assert abs(np.log2(np.median(tr["bpm"][k:]) / 120.0)) < 1.05  # the tune, or its octave
    g.reset()
    assert len(g.trace_) == 0


# ------------------------------------------------------------------ streaming
def test_block_by_block_equals_the_whole_signal_bit_for_bit():
    y = np.concatenate([ss.pink_noise(3.0, -40.0), tune(128, 4, 6.0, seed=6)])
    ok = check_streaming(lambda: MusicGate(SR), y, sizes=(1, 7, 64, 512, 2205, 4096))
    assert all(ok.values()), ok


def test_44100_hz_input_gives_the_decisions_of_22050_hz(gate):
    from livedance.audio.io import resample

    y = tune(100, 4, 12.0, seed=8)
    a = gate.process(y)
    b = MusicGate(44100).process(resample(y, SR, 44100))
    assert len(b) in (len(a), len(a) - 1)
    assert (a["music"][:len(b)] == b["music"]).mean() > 0.97
    assert identical(check_streaming(lambda: MusicGate(44100), resample(y, SR, 44100)[:8 * 44100],
                                     sizes=(512, 3000)), {512: True, 3000: True})


def test_the_trackers_frames_give_the_own_front_ends_decisions():
    """What the live engine does: the tracker's onset frames and activation, no second front
    end; the same decisions as the gate alone (values equal within float rounding)."""
    y = np.concatenate([ss.applause(6.0, 10), tune(140, 3, 12.0, seed=9)])
    tr = OnlineBeatTracker(SR)
    g = MusicGate(SR)
    out = []
    for i in range(0, len(y), 512):
        F = tr.onset.process_online(y[i:i + 512])
        tr.process_frames(F)
        assert len(tr.last_activation) == len(F)
        out.append(g.process_frames(F, tr.last_activation))
    shared = np.concatenate(out)
    alone = MusicGate(SR).process(y)
    n = min(len(shared), len(alone))
    assert n >= len(alone) - 1
    assert (shared["music"][:n] == alone["music"][:n]).all()
    assert np.allclose(shared["salience"][:n], alone["salience"][:n], atol=1e-5)
    assert np.array_equal(shared["time"][:n], alone["time"][:n])


def test_reset_forgets_the_stream_and_state_stays_bounded():
    g = MusicGate(SR)
    y = tune(120, 4, 8.0, seed=10)
    first = g.process(y)
    g.reset()
    for _ in range(3):  # a longer stream keeps the same history sizes
        g.process_online(ss.pink_noise(5.0, -40.0))
    assert g._hh.shape == (2, g.n_hist_) and len(g._samples) < g.chunk_
    assert identical(g.process(y), first)


def test_frames_and_activation_must_match_in_length():
    with pytest.raises(ValueError, match="onset frames"):
        MusicGate(SR).process_frames(np.zeros((3, 77), np.float32), [0.1, 0.2])


def test_a_silent_or_short_input_is_never_music(gate):
    assert not gate.process(np.zeros(10 * SR, np.float32))["music"].any()
    assert len(gate.process(np.zeros(100, np.float32))) == 0
    assert beat_note(gate.process(np.zeros(SR, np.float32))) is None  # too short to tell


# ------------------------------------------------------------------ the commands
def test_beats_says_in_one_note_when_the_input_is_not_music(tmp_path, capsys):
    noise = tmp_path / "noise.wav"
    rng = np.random.default_rng(0)
    write_audio(noise, (0.1 * rng.standard_normal(12 * SR)).astype(np.float32), SR)
    clicks = tmp_path / "clicks300.wav"
    write_audio(clicks, click_track(300, 4, 12.0, sr=SR).y, SR)
    music = tmp_path / "tune.wav"
    write_audio(music, tune(120, 4, 12.0, seed=11), SR)
    # clicks faster than the tracker's range get the more specific note of the pulse
    for f, says in ((noise, "not sound like music with a beat"),
                    (clicks, "faster than the tracker's range")):
        for extra in ([], ["--online"]):
            assert main(["beats", str(f), *extra]) == 0
            err = capsys.readouterr().err
            notes = [ln for ln in err.splitlines() if "note:" in ln]
            assert len(notes) == 1 and says in notes[0], err
            assert str(f) in notes[0]
    assert main(["beats", str(music)]) == 0
    assert "note:" not in capsys.readouterr().err


def test_classify_says_in_one_note_when_the_input_is_not_music(tmp_path, capsys):
    from livedance.learn.model import train_model
    from livedance.learn.modelfile import save_model
    from livedance.learn.synthetic import synthetic_songs

    model = tmp_path / "m.ldm"
    save_model(train_model(synthetic_songs(n_songs=3, figures_per_song=8, seed=1)), model)
    noise = tmp_path / "pink.wav"
    write_audio(noise, ss.pink_noise(12.0, -40.0, seed=1), SR)
    assert main(["classify", str(noise), "--model", str(model)]) == 0
    err = capsys.readouterr().err
    assert err.count("note:") == 1 and "not sound like music with a beat" in err
    music = tmp_path / "tune.wav"
    write_audio(music, tune(120, 4, 12.0, seed=12), SR)
    assert main(["classify", str(music), "--model", str(model)]) == 0
    assert "music with a beat" not in capsys.readouterr().err


# ------------------------------------------------------------------ shared music
@pytest.mark.shared
def test_shared_clips_are_gated_as_music(shared_data, gate):
    from livedance.audio.io import load_audio

    clips = [shared_data / "beats" / "gtzan" / f"{g}.00000.flac"
             for g in ("disco", "pop", "reggae", "blues")]
    clips += [shared_data / "choreonet" / "music" / s for s in ("C/3.mp3", "T/5.mp3")]
    clips = [c for c in clips if c.exists()]
    if not clips:
        pytest.skip(f"no GTZAN or ChoreoNet music under {shared_data}")
    for c in clips:
        y, _ = load_audio(c, sr=SR, allow_truncated=True)
        assert music_share(gate.process(y[:30 * SR]), skip=5.0) > 0.8, c.name


def test_an_open_gate_stays_open_through_a_cha_chas_busy_eighth_notes(shared_data):
    """C/1 from 24 s: in its quieter bars the eighth notes make ``r`` at a lag below the beat
    range reach 0.9 x the salience; that closed the gate for 6 s (58 % open) before the open
    gate ignored a faster pulse while the held beat goes on (94 %)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        y, _ = load_audio(shared_data / "choreonet" / "music" / "C" / "1.mp3", sr=SR,
                          offset=24.0, duration=20.0)
    dec = MusicGate(SR).process(y)
    assert music_share(dec, skip=5.0) > 0.85
