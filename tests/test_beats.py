"""Beat, tempo and bar-line tracking: synthetic music with exact beats, edge cases, CLI."""

from __future__ import annotations

import numpy as np
import pytest

from livedance.audio.beats import BeatReport, OfflineBeatTracker, OnlineBeatTracker
from livedance.audio.onset import OnsetFeatures
from livedance.audio.synth import SynthTrack, _add_at, _tone, click_track, make_tune
from livedance.stream import check_streaming

TOL = 0.07  # s, the usual beat-evaluation window


def hit_rate(est: np.ndarray, ref: np.ndarray, after: float = 0.0) -> tuple[float, float]:
    """(precision, recall) of beats ``est`` against ``ref`` within ±TOL, beyond ``after`` s."""
    est = est[est >= after]
    ref = ref[ref >= after]
    if len(est) == 0 or len(ref) == 0:
        return 0.0, 0.0
    d_est = np.abs(est[:, None] - ref[None, :]).min(axis=1)
    d_ref = np.abs(ref[:, None] - est[None, :]).min(axis=1)
    return float(np.mean(d_est <= TOL)), float(np.mean(d_ref <= TOL))


# ------------------------------------------------------------------ onset front end
def test_onset_block_invariance_and_rate():
    t = make_tune(120, 4, bars=4, sr=44100, seed=1)
    of = OnsetFeatures(44100)
    whole = of.process(t.y)

    def close(a, b):  # the FFT batches follow the blocks: equal to float32 rounding
        return a.shape == b.shape and np.allclose(a, b, rtol=0.0, atol=1e-4)

    same = check_streaming(lambda: OnsetFeatures(44100), t.y, (64, 441, 1000, 4096), close)
    assert all(same.values()), same
    assert whole.shape[1] == 3 and np.all(np.isfinite(whole))
    # flux peaks sit on the beats (within one frame)
    flux = whole[:, 0]
    peaks = np.nonzero((flux > np.roll(flux, 1)) & (flux >= np.roll(flux, -1))
                       & (flux > 0.3 * flux.max()))[0] / of.fps
    assert hit_rate(peaks, t.beats)[1] > 0.9


# ------------------------------------------------------------------ synthetic music
@pytest.mark.parametrize("bpm", [60, 100, 140, 200])
@pytest.mark.parametrize("meter", [3, 4])
def test_click_tracks_online_and_offline(bpm, meter):
    t = click_track(bpm, meter, duration=16.0, sr=22050)
    for cls in (OnlineBeatTracker, OfflineBeatTracker):
        r = cls(t.sr).track(t.y)
        after = 6.0 if cls is OnlineBeatTracker else 0.0  # online: allowed time to lock
        p, rec = hit_rate(r.beats, t.beats, after)
        assert p > 0.9 and rec > 0.9, (cls.__name__, bpm, meter, p, rec)
        assert abs(r.tempo - bpm) / bpm < 0.04


def bar_rhythm(bpm: float, meter: int, bars: int, sr: int = 22050, seed: int = 0) -> SynthTrack:
    """A rhythm with the usual bar-line cues: kick and bass note on each downbeat, a chord that
    changes every bar, hi-hats on every beat.  Exact beats from 0.5 s."""
    rng = np.random.default_rng(seed)
    ibi = 60.0 / bpm
    beats = np.arange(bars * meter) * ibi + 0.5
    pos = np.arange(bars * meter) % meter + 1
    y = np.zeros(int((beats[-1] + 2.0) * sr))
    t = np.arange(int(0.25 * sr)) / sr
    kick = np.sin(2 * np.pi * (50 + 90 * np.exp(-t / 0.03)) * t) * np.exp(-t / 0.12)
    _add_at(y, kick, beats[pos == 1], sr)
    n_hh = int(0.04 * sr)
    hh = rng.standard_normal(n_hh) * np.exp(-np.arange(n_hh) / sr / 0.01)
    _add_at(y, 0.3 * hh, beats, sr)
    for b, root in enumerate(np.resize([48, 53, 55, 45], bars)):
        hz = [440.0 * 2 ** ((m - 69) / 12) for m in (root + 12, root + 16, root + 19)]
        chord = sum(_tone(f, meter * ibi, sr, 3, 2.0) for f in hz)
        bass = _tone(440.0 * 2 ** ((root - 69) / 12), 0.9 * ibi, sr, 3, 0.3)
        _add_at(y, 0.1 * chord + 0.3 * np.resize(bass, len(chord)) * (np.arange(len(chord))
                < len(bass)), beats[b * meter:b * meter + 1], sr)
    y /= np.abs(y).max() / 0.8
    return SynthTrack(y.astype(np.float32), sr, beats, pos, meter)


@pytest.mark.parametrize("bpm,meter", [(60, 3), (90, 3), (150, 3), (70, 4), (120, 4), (200, 4)])
def test_meter_and_downbeats(bpm, meter):
    t = bar_rhythm(bpm, meter, bars=max(10, int(bpm / 8)), seed=bpm)
    end = t.beats[-1] + 0.1
    for cls in (OfflineBeatTracker, OnlineBeatTracker):
        r = cls(t.sr).track(t.y)
        assert r.meter == meter, cls.__name__
        after = 0.0 if cls is OfflineBeatTracker else 4 * meter * 60.0 / bpm  # 4 bars to lock
        inside = r.beats < end
        p, rec = hit_rate(r.beats[inside], t.beats, after)
        # online, on this sparse rhythm (hats only between the bar lines) the beat after a slow
        # downbeat is sometimes reported ~80 ms early: a known weakness, bounded here
        need = 0.9 if cls is OfflineBeatTracker else 0.75
        assert p > need and rec > need, (cls.__name__, p, rec)
        dp, drec = hit_rate(r.downbeats[r.downbeats < end], t.downbeats, after)
        need = 0.9 if cls is OfflineBeatTracker else 0.75  # online labels a bar as it starts
        assert dp > need and drec > need, (cls.__name__, dp, drec)


@pytest.mark.parametrize("bpm,meter", [(90, 3), (120, 4), (150, 3), (180, 4)])
def test_synthetic_tunes_beats_and_tempo(bpm, meter):
    # make_tune's melody changes pitch on every beat, more than its chords do at bar lines, so
    # only beats and tempo are asserted here (bar lines: test_meter_and_downbeats)
    t = make_tune(bpm, meter, bars=int(bpm / 8), sr=22050, seed=bpm)
    for cls in (OfflineBeatTracker, OnlineBeatTracker):
        r = cls(t.sr).track(t.y)
        after = 0.5 if cls is OfflineBeatTracker else 4.0
        p, rec = hit_rate(r.beats[r.beats < t.beats[-1] + 0.1], t.beats, after)
        assert p > 0.9 and rec > 0.9, (cls.__name__, p, rec)
        assert abs(r.tempo - bpm) / bpm < 0.04


def test_tempo_step_relocks_within_two_bars():
    meter, bars = 4, 24
    bpm = np.where(np.arange(bars * meter) < 12 * meter, 100.0, 130.0)
    t = make_tune(bpm, meter, bars=bars, sr=22050, seed=3)
    step_time = t.beats[12 * meter]
    r = OnlineBeatTracker(t.sr).track(t.y)
    relock = step_time + 2 * meter * 60.0 / 130.0
    p, rec = hit_rate(r.beats, t.beats, relock)
    assert p > 0.9 and rec > 0.9, (p, rec)
    late = r.beats[r.beats > relock]
    assert abs(60.0 / np.median(np.diff(late)) - 130.0) < 4.0


def test_silence_before_the_music():
    t = make_tune(120, 4, bars=12, sr=22050, start=5.0, seed=4)
    for cls in (OnlineBeatTracker, OfflineBeatTracker):
        r = cls(t.sr).track(t.y)
        assert len(r.beats) and r.beats[0] > 4.8, cls.__name__
        p, rec = hit_rate(r.beats, t.beats, 5.0 + 4 * 0.5)
        assert p > 0.9 and rec > 0.9


def test_a_quiet_beat_inside_a_run_is_bridged_but_never_two_in_a_row():
    # with a strict beat_evidence some of the tune's beats lack it: the run breaks there
    t = make_tune(120, 4, bars=10, sr=22050, seed=3)

    def beats(evidence, bridge):
        tr = OnlineBeatTracker(t.sr, beat_evidence=evidence, bridge_confidence=bridge)
        return np.array([e.time for e in tr.process(t.y)])

    plain, bridged = beats(0.8, None), beats(0.8, 0.95)
    assert hit_rate(plain, t.beats, 4.0)[1] < 0.95
    p, rec = hit_rate(bridged, t.beats, 4.0)
    assert rec == 1.0 and p > 0.95, (p, rec)
    assert np.isin(np.round(plain, 4), np.round(bridged, 4)).all()  # only beats added
    assert len(bridged) <= len(plain) + 3
    # where almost no beat has the evidence, at most one bridged beat follows a heard one
    rare_plain, rare = beats(0.9, None), beats(0.9, 0.95)
    assert 0 < len(rare_plain) < len(rare) <= 2 * len(rare_plain)


def test_silence_throughout():
    y = np.zeros(22050 * 8, dtype=np.float32)
    for cls in (OnlineBeatTracker, OfflineBeatTracker):
        r = cls(22050).track(y)
        assert len(r.beats) == 0
        assert np.all(np.isfinite(r.onset))
    tr = OnlineBeatTracker(22050)
    for i in range(0, len(y), 1000):
        assert tr.process_online(y[i:i + 1000]) == []
    rep = tr.report
    assert isinstance(rep, BeatReport) and not rep.active and rep.confidence == 0.0


def test_white_noise_does_not_crash_and_is_not_confident():
    rng = np.random.default_rng(0)
    y = (0.3 * rng.standard_normal(22050 * 10)).astype(np.float32)
    tr = OnlineBeatTracker(22050)
    for i in range(0, len(y), 512):
        tr.process_online(y[i:i + 512])
    noise = tr.report
    assert np.isfinite(noise.bpm) and np.isfinite(noise.next_beat)
    assert 0.0 <= noise.confidence <= 1.0
    off = OfflineBeatTracker(22050).process(y)
    assert np.all(np.isfinite(off.beats))
    t = click_track(120, 4, duration=10.0, sr=22050)
    tr.reset()
    tr.process_online(t.y)
    assert tr.report.confidence > noise.confidence


@pytest.mark.parametrize("sr", [22050, 44100, 16000])
def test_block_size_invariance(sr):
    t = make_tune(128, 4, bars=10, sr=sr, seed=5)
    same = check_streaming(lambda: OnlineBeatTracker(sr), t.y, (128, 512, 1500, 8192))
    assert all(same.values()), same
    tr = OnlineBeatTracker(sr)
    events = tr.process(t.y)  # the whole signal's events are the result's beats
    ref = tr.result()
    assert len(ref.beats) > 20
    assert [e.time for e in events] == list(ref.beats)
    assert [e.beat_in_bar for e in events] == list(ref.beat_in_bar)


def test_fast_paths_match_their_definitions():
    """The forward step's shift and the cached chroma windows are the plain formulas."""
    tr = OnlineBeatTracker(22050)
    sp, tm = tr.space_, tr.transition_
    rng = np.random.default_rng(3)
    a = rng.random(sp.n_states)
    ref = np.empty_like(a)
    ref[sp.nonfirst] = a[sp.nonfirst - 1]  # every position advances by one frame
    ref[tm.first_all] = tm.M @ a[tm.last_all] @ tm.T
    np.testing.assert_array_equal(tm.forward_step(a, out=np.empty_like(a)), ref)
    of = OnsetFeatures(22050, harm_window=5)
    w, hist, got, want = 5, np.zeros((10, 12)), [], []
    for n in (1, 3, 1, 2, 7, 1):  # uneven batches through the reused window buffer
        c = rng.random((n, 12))
        got.append(of._harmonic_change(c))
        hist = np.concatenate([hist, c])
        for j in range(len(hist) - n, len(hist)):
            r = hist[j - w + 1:j + 1].sum(axis=0)
            b = hist[j - 2 * w + 1:j - w + 1].sum(axis=0)
            r, b = r - r.mean(), b - b.mean()
            den = np.sqrt((r @ r) * (b @ b))
            want.append(0.5 * (1 - (r @ b / den if den > 1e-9 else 1.0)))  # silence: no change
    np.testing.assert_allclose(np.concatenate(got), want, rtol=1e-12, atol=1e-12)


def test_online_report_predicts_next_beat():
    t = bar_rhythm(120, 4, bars=16, seed=6)
    tr = OnlineBeatTracker(t.sr)
    errs, derrs = [], []
    for i in range(0, len(t.y) - 22050, 2205):
        tr.process_online(t.y[i:i + 2205])
        r = tr.report
        if r.time < 6.0:
            continue
        assert r.time - 0.1 <= r.next_beat <= r.time + 0.6
        future = t.beats[t.beats > r.time - 0.03]
        fdown = t.downbeats[t.downbeats > r.time - 0.03]
        if len(future) and len(fdown):
            errs.append(abs(r.next_beat - future[0]))
            derrs.append(abs(r.next_downbeat - fdown[0]))
        assert r.meter == 4 and 0 <= r.position < 4 and abs(r.bpm - 120) < 5
    assert np.median(errs) < 0.04 and np.median(derrs) < 0.04


def test_rejects_bad_rate():
    with pytest.raises(ValueError):
        OnlineBeatTracker(0)


# ------------------------------------------------------------------ CLI
def test_cli_writes_beats_and_plot(tmp_path, capsys):
    from livedance.audio.io import write_audio
    from livedance.cli import main

    t = make_tune(120, 3, bars=10, sr=22050, seed=7)
    wav = tmp_path / "tune.wav"
    write_audio(wav, t.y, t.sr)
    out = tmp_path / "tune.beats"
    png = tmp_path / "tune.png"
    assert main(["beats", str(wav), "-o", str(out), "--plot", str(png)]) == 0
    lines = out.read_text().splitlines()
    assert len(lines) > 20
    for ln in lines:
        ts, k = ln.split("\t")
        float(ts)
        assert int(k) in (1, 2, 3, 4)
    assert png.stat().st_size > 1000
    # refuses to overwrite without --force
    assert main(["beats", str(wav), "-o", str(out)]) == 2
    assert "already exists" in capsys.readouterr().err
    assert main(["beats", str(wav), "--online"]) == 0
    cap = capsys.readouterr()
    rows = [ln.split("\t") for ln in cap.out.splitlines()]
    assert len(rows) > 20 and all(len(r) == 2 for r in rows)
    assert "online" in cap.err
    # --cues: the hand-made cue tracker, a different front end, also on the beat
    assert main(["beats", str(wav), "--cues"]) == 0
    cues = np.array([float(ln.split("\t")[0]) for ln in capsys.readouterr().out.splitlines()])
    assert len(cues) > 20 and np.median(np.abs(cues[:, None] - t.beats[None]).min(1)) < 0.05


def test_cli_errors(tmp_path, capsys):
    from livedance.cli import main

    assert main(["beats", str(tmp_path / "missing.wav")]) == 2
    assert "no such file" in capsys.readouterr().err
    bad = tmp_path / "bad.wav"
    bad.write_bytes(b"not audio at all")
    assert main(["beats", str(bad)]) == 2
    assert "bad.wav" in capsys.readouterr().err
    good = tmp_path / "x.wav"
    from livedance.audio.io import write_audio

    write_audio(good, np.zeros(22050, np.float32), 22050)
    assert main(["beats", str(good), "--online", "--block", "0"]) == 2
    assert main(["beats", str(good), "-o", str(tmp_path / "nodir" / "o.beats")]) == 2
    assert main(["beats", str(good)]) == 0  # silence: no beats, no crash
    assert capsys.readouterr().out == ""


@pytest.mark.shared
def test_choreonet_waltz_is_in_three(shared_data):
    from livedance.audio.io import load_audio

    f = sorted((shared_data / "choreonet" / "music" / "W").glob("*.mp3"))[0]
    y, sr = load_audio(f, sr=22050, duration=40.0)
    assert OnlineBeatTracker(sr).track(y).meter == 3
