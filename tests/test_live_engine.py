"""The live engine end to end on a synthetic tune with the shipped model."""

from __future__ import annotations

import numpy as np
import pytest

from livedance.audio.synth import make_tune
from livedance.live.engine import SR, LiveEngine


@pytest.fixture(scope="module")
def tune():
    return make_tune(bpm=120, meter=4, bars=14, sr=SR, seed=3)


@pytest.fixture(scope="module")
def whole(model, tune):
    eng = LiveEngine(model, fps=30, style="C", read_ahead=0.0)
    return eng, eng.process(tune.y)


def _same(a, b, atol=1e-7, beat_atol=1e-9):
    assert len(a) == len(b)
    assert [f.label for f in a] == [f.label for f in b]
    # the figure's style and the beat's place in its bar, in a dance and between dances
    assert [(f.style, f.beat_in_bar, f.meter) for f in a] == \
        [(f.style, f.beat_in_bar, f.meter) for f in b]
    assert np.allclose([f.beat for f in a], [f.beat for f in b], equal_nan=True,
                       atol=beat_atol)
    assert np.allclose(np.array([f.angles for f in a]), np.array([f.angles for f in b]),
                       atol=atol)


def test_frames_at_the_clock_and_dancing_on_the_beat(whole, tune):
    eng, frames = whole
    dur = len(tune.y) / SR
    assert abs(len(frames) - dur * 30) <= 1
    assert np.allclose(np.diff([f.time_s for f in frames]), 1 / 30)
    danced = [f for f in frames if f.label]
    assert danced and frames[0].label == "" and danced[-1].style == "C"
    figs = eng.state.figures
    assert len(figs) >= 3 and all(g.label.startswith("C-") for g in figs)
    # figures start on beats (danced beats within 70 ms of the tune's) and on the bar lines
    # the tracker gave when the dance was placed (the dance's beats are the danced ones:
    # eng.danced.log, which a filled-in or halved beat sets apart from the tracker's)
    true_beats = np.append(tune.beats, tune.beats[-1] + 0.5)
    tracked = eng.danced.log.t
    for g in figs:
        if g.start_beat < len(tracked):
            assert np.min(np.abs(true_beats - tracked[g.start_beat])) < 0.07, g
        assert (g.start_beat - eng.start_beat) % 4 == 0
    r = eng.ref_beat
    assert (eng.danced.log.beat_in_bar[r] - 1 + eng.start_beat - r) % 4 == 0
    # the dance clock is on the beat: at the true beats (after the dance starts) it reads a
    # whole beat (within 0.15 beat)
    t_frames = np.array([f.time_s for f in frames])
    clock = np.array([f.beat if f.has_beat else np.nan for f in frames])
    start_t = next(f.time_s for f in danced)
    for tb in true_beats[(true_beats > start_t + 1.0) & (true_beats < dur - 1.0)]:
        c = np.interp(tb, t_frames, clock)
        assert abs(c - np.round(c)) < 0.15, (tb, c)
    # a new figure event on each figure start, a beat event per beat
    starts = [f for f in frames if f.figure_start and f.label]
    assert len(starts) == len({(f.label, round(f.beat)) for f in starts})
    assert sum(f.beat_start is not None for f in danced) >= \
        0.9 * (danced[-1].beat - danced[0].beat)


@pytest.mark.parametrize("block", [512, 1000, 4096])
def test_block_by_block_equals_the_whole_signal(model, tune, whole, block):
    _, ref = whole
    eng = LiveEngine(model, fps=30, style="C", read_ahead=0.0)
    out = []
    for i in range(0, len(tune.y), block):
        out += eng.process_online(tune.y[i:i + block])
    out += eng.finish()
    _same(out, ref)


def test_the_analysis_runs_in_chunks_while_the_music_goes_on_and_frames_every_block(
        model, tune, whole):
    """512-sample blocks: in steady music the beats and the music gate are analysed once per
    ANALYSIS_BLOCK samples, never further behind the received samples than that, while every
    block still brings the frames due at the time received; the frames equal the whole
    signal's."""
    eng = LiveEngine(model, fps=30, style="C")
    calls = []
    onset = eng.tracker.onset
    real = onset.process_online

    def counted(x):
        calls.append(len(x))
        return real(x)

    onset.process_online = counted
    out, lag, steady = [], [], 0
    for i in range(0, len(tune.y), 512):
        new = eng.process_online(tune.y[i:i + 512])
        steady += eng.gate.steady
        lag.append(eng.received - eng.samples)
        # every frame up to the time received is out (no added pose lag)
        assert len(out) + len(new) == int(np.floor(eng.now * 30 + 1e-9))
        assert eng.now == eng.received / SR and eng.received > len(tune.y[:i + 512]) - 512
        out += new
    out += eng.finish()
    n_blocks = -(-len(tune.y) // 512)
    assert steady > 0.8 * n_blocks and max(lag) < LiveEngine.ANALYSIS_BLOCK
    assert len(calls) < 0.5 * n_blocks
    _same(out, whole[1])


def test_read_ahead_and_auto_style(model, tune):
    """With read-ahead the output trails the analysis by it; without --style the classifier
    picks one of the model's styles from the first seconds and the dance follows."""
    eng = LiveEngine(model, fps=20, read_ahead=2.0, style_seconds=6.0)
    y = tune.y
    out = eng.process_online(y[: 10 * SR])
    # (the analysis trails the input by up to a level hop, 11.6 ms: up to a frame more)
    assert abs(out[-1].time_s - (10.0 - 2.0)) <= 0.05 + 1 / 20 + 1e-9
    out += eng.process_online(y[10 * SR:]) + eng.finish()
    assert eng.style in model.style.styles_
    if model.style_labels(eng.style) and model.dance is not None:
        assert any(f.label for f in out)


def test_bad_arguments(model):
    with pytest.raises(ValueError, match="style"):
        LiveEngine(model, style="X")
    with pytest.raises(ValueError, match="read_ahead"):
        LiveEngine(model, read_ahead=-1)


def test_threaded_engine_gives_the_same_frames(model, tune, whole):
    """Figures decided and generated in the worker thread: the same frames, block by block."""
    _, ref = whole
    eng = LiveEngine(model, fps=30, style="C", read_ahead=0.0, threaded=True)
    try:
        out = []
        for i in range(0, len(tune.y), 512):
            out += eng.process_online(tune.y[i:i + 512])
        out += eng.finish()
    finally:
        eng.close()
    _same(out, ref)


def test_a_long_piece_gives_the_same_frames_however_it_is_cut(model):
    """A 150-s piece (one section): the measure frames are read at their own rate (99.77 / 5
    fps), so the frame of a beat late in the piece is ready within the decision margin as
    early in it — no figure's decision waits for it, and cuts 256 samples apart and 2048-sample
    blocks give the same frames.  (Read as 20 fps, the frame a beat at song time ``t`` needs
    is ready at ``1.00227 t`` + 0.3 s: from ~85 s on decisions waited for blocks, and frames
    depended on where the blocks were cut.)"""
    tune = make_tune(bpm=120, meter=4, bars=75, sr=SR, seed=11)  # 151 s
    runs = []
    for first, block in ((256, 512), (0, 2048)):
        eng = LiveEngine(model, fps=30, style="C")
        out = eng.process_online(tune.y[:first]) if first else []
        for i in range(first, len(tune.y), block):
            out += eng.process_online(tune.y[i:i + block])
        out += eng.finish()
        assert sum(d.choreo.waits for d in eng.dances) == 0
        runs.append(out)
    assert runs[0][-1].time_s > 145.0 and sum(bool(f.label) for f in runs[0]) > 0.9 * len(runs[0])
    _same(runs[0], runs[1])


def test_dance_clock_follows_a_tempo_step(model):
    """110 → 132 BPM halfway: from two bars after the step the dance clock reads a whole beat
    at every beat of the tune again (within 0.15 beat), and the dance goes on."""
    bpm = np.concatenate([np.full(40, 110.0), np.full(40, 132.0)])
    tune = make_tune(bpm=bpm, meter=4, bars=20, sr=SR, seed=6)
    eng = LiveEngine(model, fps=30, style="C")
    frames = eng.process(tune.y)
    t = np.array([f.time_s for f in frames])
    clock = np.array([f.beat if f.has_beat else np.nan for f in frames])
    after = tune.beats[(tune.beats > tune.beats[48]) & (tune.beats < t[-1] - 1.0)]
    assert len(after) > 20
    for tb in after:
        c = np.interp(tb, t, clock)
        assert abs(c - np.round(c)) < 0.15, (tb, c)
    late = [f for f in frames if f.time_s > tune.beats[48]]
    assert all(f.label for f in late) and np.isclose(np.median([f.bpm for f in late]), 132, atol=5)


def test_dance_clock_keeps_the_beat_through_a_tempo_ramp(model):
    """The thesis' speed-up scenario (§5.3): 100 → 130 BPM over 24 beats.  During the ramp and
    after it the dance clock reads a whole beat (within 0.12 beat) at the tune's beats: it
    follows the last beat interval (a line through the last eight beats fell behind: 81 % of
    these beats)."""
    bpm = np.concatenate([np.full(32, 100.0), np.linspace(100, 130, 24), np.full(32, 130.0)])
    tune = make_tune(bpm=bpm, meter=4, bars=22, sr=SR, seed=9)
    eng = LiveEngine(model, fps=30, style="C")
    frames = eng.process(tune.y)
    t = np.array([f.time_s for f in frames])
    clock = np.array([f.beat if f.has_beat else np.nan for f in frames])
    ramp = tune.beats[(tune.beats >= tune.beats[36]) & (tune.beats < t[-1] - 1.0)]
    c = np.interp(ramp, t, clock)
    err = np.abs(c - np.round(c))
    assert len(ramp) > 40
    assert np.mean(err < 0.12) > 0.9, np.round(err, 2)


# --- sections (pauses) and style changes --------------------------------------------------

@pytest.fixture(scope="module")
def set_with_a_pause():
    """2 s of silence, a 120-BPM tune, 4 s of silence, a 100-BPM tune."""
    a = make_tune(bpm=120, meter=4, bars=10, sr=SR, seed=3)
    b = make_tune(bpm=100, meter=4, bars=10, sr=SR, seed=4)
    t_b = 2.0 + len(a.y) / SR + 4.0
    y = np.concatenate([np.zeros(2 * SR), a.y, np.zeros(4 * SR), b.y]).astype(np.float32)
    return y, a, b, t_b


def _joint_steps(frames):
    A = np.array([f.angles for f in frames])
    return np.abs(np.diff(A[:, 4:], axis=0)).max(axis=1)  # joint rotations, rad per frame


def test_a_pause_ends_the_dance_and_the_next_music_starts_a_new_one(model, set_with_a_pause):
    y, a, b, t_b = set_with_a_pause
    eng = LiveEngine(model, fps=30, style="C")
    frames = eng.process(y)
    s0, s1 = eng.sections
    assert abs(s0.start - 2.0) < 0.05 and abs(s1.start - t_b) < 0.05
    # the music gate danced each from its opening, 1.5-3 s in, and closed the first about 1.5 s
    # after its music (before the level's 2-s gap): quiet from within 0.5 s of the music's end
    assert 1.0 < s0.music_from - s0.start < 5.0 and 1.0 < s1.music_from - s1.start < 5.0
    assert t_b - 4.0 - 1.5 < s0.quiet_from < t_b - 4.0 + 0.1 and s0.end <= t_b - 4.0 + 2.05
    assert np.isinf(s1.end)
    d0, d1 = eng.dances
    assert (d0.section, d1.section) == (0, 1) and d0.end_beat is not None
    # standing in the pause: no figure, no beat, the rest pose (joint rotations zero)
    pause = [f for f in frames if s0.end + eng.BLEND_S + 0.05 < f.time_s < t_b]
    assert pause and all(f.label == "" and not f.has_beat
                         for f in pause)
    assert np.allclose(np.array([f.angles for f in pause])[:, 4:], 0.0)
    # the second dance: figures on the second tune's beats, on the bar lines it was placed on
    true_b = t_b + b.beats
    figs2 = [g for g in eng.state.figures if g.start_beat >= d1.start_beat]
    assert len(figs2) >= 2
    for g in figs2:
        danced = eng.danced.log.t
        if g.start_beat < len(danced) and danced[g.start_beat] < true_b[-1] + 0.3:
            assert np.min(np.abs(true_b - danced[g.start_beat])) < 0.07, g
        assert (g.start_beat - d1.start_beat) % 4 == 0
    assert (eng.danced.log.beat_in_bar[d1.ref_beat] - 1 + d1.start_beat - d1.ref_beat) % 4 == 0
    # the clock reads whole beats on the second tune's beats once its dance is on
    t = np.array([f.time_s for f in frames])
    clock = np.array([f.beat if f.has_beat else np.nan for f in frames])
    on2 = next(f.time_s for f in frames if f.time_s > t_b and f.label)
    for tb in true_b[(true_b > on2 + 1.0) & (true_b < t[-1] - 1.0)]:
        c = np.interp(tb, t, clock)
        assert abs(c - np.round(c)) < 0.15, (tb, c)
    # no pose jumps where the dance stops or starts: every step within the dancing ones
    steps = _joint_steps(frames)
    dancing = np.array([bool(f.label) for f in frames[1:]])
    assert steps.max() <= 1.05 * steps[dancing].max()


@pytest.mark.parametrize("block", [512, 4096])
def test_sections_block_by_block_equal_the_whole_signal(model, set_with_a_pause, block):
    y = set_with_a_pause[0]
    ref = LiveEngine(model, fps=30, style="C").process(y)
    eng = LiveEngine(model, fps=30, style="C", threaded=block == 512)
    try:
        out = []
        for i in range(0, len(y), block):
            out += eng.process_online(y[i:i + block])
        out += eng.finish()
    finally:
        eng.close()
    _same(out, ref)
    assert [f.beat_in_bar for f in out] == [f.beat_in_bar for f in ref]


class _ScriptedStyles:
    """The shipped model, but its classifier names the styles of a script, window by window
    (the engine's switching logic is under test, not the classifier)."""

    def __init__(self, model, script):
        self._m, self.script, self.calls = model, list(script), 0

    def __getattr__(self, name):
        return getattr(self._m, name)

    def classify(self, mfcc, beats=None, beat_in_bar=None, rhythm_weight=None, rhythm=None):
        st = self.script[min(self.calls, len(self.script) - 1)]
        if rhythm_weight == 8.0:  # a section's provisional style, from its first beats
            self.provisional = getattr(self, "provisional", 0) + 1
            return st  # what the next window will say
        assert rhythm_weight == 2.0  # the engine weighs the rhythm term of short windows more
        self.calls += 1
        return st


def test_a_confident_change_of_style_changes_the_dance(model):
    if not model.style_labels("R"):
        pytest.skip("the shipped model has no rumba figures")
    tune = make_tune(bpm=110, meter=4, bars=36, sr=SR, seed=8)
    # windows end at 8, 24, 40, 56 s: cha-cha, then rumba twice (confident) -> change at 41 s;
    # an unconfident vote in between does not count
    script = [("C", 0.9), ("R", 0.3), ("R", 0.9), ("R", 0.9), ("R", 0.9)]
    eng = LiveEngine(_ScriptedStyles(model, script), fps=30)
    frames = eng.process(tune.y)
    assert [d.style for d in eng.dances] == ["C", "R"]
    assert [st for _, st in eng.state.switches] == ["C", "R"]
    assert eng.state.switches[1][0] == pytest.approx(56.0, abs=0.05)
    d0, d1 = eng.dances
    # the first dance starts on the tracker's first guess of the bar lines (here, 4 s into
    # the tune, still wrong: its bar position settles at ~10 s); a later one on its settled
    # bar lines: a downbeat of the tune
    assert eng.danced.log.beat_in_bar[d1.ref_beat] - 1 + (d1.start_beat - d1.ref_beat) % 4 \
        in (0, 4)
    # the change cuts the old dance short: the new one starts on the first bar line its
    # motion can be ready for after the decision (56 s + the 1 s the window's beats take),
    # not after the figures the old one had decided (to beat 117 here)
    t1 = float(eng.danced.log.t[d1.start_beat - eng.danced.log.first])
    assert d1.start_beat < d0.end_beat and 57.0 + 0.35 < t1 <= 57.0 + 0.35 + 5 * 60 / 110
    t = np.array([f.time_s for f in frames])
    lab = np.array([f.label[:1] for f in frames])
    assert set(lab[(t > 56.0) & (t < t1 - 0.05)]) == {"C"}  # the old one up to the cut
    assert set(lab[(t > t1 + 0.05) & (t < t1 + 4.0)]) == {"R"}
    # and the dancer goes on from where it was on the floor at the cut (root x, z)
    root = np.array([[f.angles[0], f.angles[2]] for f in frames])
    moves = np.hypot(*np.diff(root, axis=0).T)
    near = (t[1:] > t1 - 0.5) & (t[1:] < t1 + 0.5)
    assert moves[near].max() <= 1.05 * moves[t[1:] < t1 - 0.5].max()
    first_r = next(g for g in eng.state.figures if g.label.startswith("R"))
    t_r = eng.danced.log.t[first_r.start_beat - 1] + 60 / 110  # (the last beat is before it)
    assert np.min(np.abs(tune.beats[tune.beat_in_bar == 1] - t_r)) < 0.07
    labels = [g.label for g in eng.state.figures]
    assert {lab[0] for lab in labels} == {"C", "R"}
    k = labels.index(next(lab for lab in labels if lab.startswith("R")))
    assert all(lab.startswith("C") for lab in labels[:k]) and \
        all(lab.startswith("R") for lab in labels[k:])
    assert {f.style for f in frames if f.label.startswith("R")} == {"R"}
    steps = _joint_steps(frames)
    dancing = np.array([bool(f.label) for f in frames[1:]])
    assert steps.max() <= 1.05 * steps[dancing].max()
    # block by block: the same
    eng2 = LiveEngine(_ScriptedStyles(model, script), fps=30)
    out = []
    for i in range(0, len(tune.y), 2048):
        out += eng2.process_online(tune.y[i:i + 2048])
    # the same figures, beats and clock; the angles agree to 2e-6 rad (not 1e-7 as with a
    # given style: rounding in the motion of a dance started on a provisional style, not found)
    _same(out + eng2.finish(), frames, atol=2e-6)


def test_silence_throughout_stands_still(model):
    eng = LiveEngine(model, fps=30)
    frames = eng.process(np.zeros(5 * SR, dtype=np.float32))
    assert not eng.sections and not eng.dances and len(frames) == 151  # 0 … 5 s
    assert all(f.label == "" and not f.has_beat for f in frames)


def test_read_ahead_clock_on_the_beat_and_dancing_until_the_music_stops(model, set_with_a_pause):
    """With the analysis 4 s ahead the clock follows the beats either side of each frame, and
    the figures still undecided when the music stops are decided then: the dance lasts until
    the music's last bar, not until the last figure the look-ahead could decide."""
    y, a, b, t_b = set_with_a_pause
    eng = LiveEngine(model, fps=30, style="C", read_ahead=4.0)
    frames = eng.process(y)
    t = np.array([f.time_s for f in frames])
    clock = np.array([f.beat if f.has_beat else np.nan for f in frames])
    true_a = 2.0 + a.beats
    start = next(f.time_s for f in frames if f.label)
    for tb in true_a[(true_a > start + 0.5) & (true_a < true_a[-1] - 0.5)]:
        c = np.interp(tb, t, clock)
        assert abs(c - np.round(c)) < 0.1, (tb, c)
    last_danced = max(f.time_s for f in frames if f.label and f.time_s < t_b)
    assert last_danced >= true_a[-1] - 0.3


def test_real_music_a_cut_from_cha_cha_to_rumba_changes_the_dance(model, shared_data):
    """ChoreoNet cha-cha C/3 (40 s) cut straight into rumba R/3: the engine starts on cha-cha
    and, a few style windows after the cut, dances rumba figures (a DJ's set without a pause;
    the shipped model was trained on these pieces, so this checks the engine, not the
    classifier's accuracy — that is bench/live_styles.py).  The music gate closes for 0.4 s
    at the cut, within its hold: the dance goes on.  (C/1 and R/1, this test's first pair, are
    the corpus songs the gate hears least as music with a beat: 28 % of R/1, see
    docs/music_gate.md.)"""
    from livedance.audio.io import load_audio

    choreonet_dir = shared_data / "choreonet"
    a, _ = load_audio(choreonet_dir / "music" / "C" / "3.mp3", sr=SR, duration=40)
    b, _ = load_audio(choreonet_dir / "music" / "R" / "3.mp3", sr=SR, offset=10, duration=80)
    eng = LiveEngine(model, fps=20)
    frames = eng.process(np.concatenate([a, b]))
    assert len(eng.sections) == 1  # no pause
    assert [st for _, st in eng.state.switches] == ["C", "R"]
    assert 40.0 < eng.state.switches[1][0] < 100.0  # style windows end at 8 + 16 k s
    late = [f for f in frames if f.time_s > 112.0]
    assert late and all(f.style == "R" and f.label.startswith("R-") for f in late)
    early = [f for f in frames if 15.0 < f.time_s < 40.0]
    assert early and all(f.label.startswith("C-") for f in early)


# --- the music gate in the engine: only music with a beat is danced ----------------------

@pytest.fixture(scope="module")
def speech_music_speech():
    """1 s of silence, 10 s of espeak-ng speech, a 120-BPM tune (20 s) straight after it, then
    12 s of speech again: no pause the level gate could see."""
    import shutil

    from livedance.audio import soundscape as ss

    if shutil.which("espeak-ng") is None:
        pytest.skip("espeak-ng not installed (apt-get install espeak-ng)")
    talk = ss.speech(10.0, sr=SR)
    talk2 = ss.speech(12.0, sr=SR, seed=1)
    tune = make_tune(bpm=120, meter=4, bars=10, sr=SR, seed=3)
    y = np.concatenate([np.zeros(SR), talk, tune.y, talk2]).astype(np.float32)
    return y, 11.0, 11.0 + len(tune.y) / SR


def test_speech_is_not_danced_and_music_after_it_is_danced_within_seconds(
        model, speech_music_speech):
    y, t_on, t_off = speech_music_speech
    eng = LiveEngine(model, fps=30)
    frames = eng.process(y)
    t = np.array([f.time_s for f in frames])
    danced = np.array([bool(f.label) for f in frames])
    beats = np.array([f.beat_start is not None for f in frames])
    talk = t < t_on
    assert not danced[talk].any() and not beats[talk].any()
    first = t[danced & (t >= t_on)].min()
    assert first - t_on <= 5.0, first  # the start budget (part 1: 3 s median, 5 s p90)
    # the music ends (speech follows it without a pause): the dancer stops within the
    # gate's close (4.9 s here: the speech keeps its held salience up), its 2-s hold and a
    # bar, and stands to the end
    after = t > t_off + 8.0
    assert after.any() and not danced[after].any() and not beats[after].any()
    assert np.allclose(np.array([f.angles for f in frames])[after][:, 4:], 0.0)
    kinds = [(e.kind, e.data.get("music")) for f in frames for e in f.events if e.kind == "gate"]
    assert ("gate", True) in kinds and ("gate", False) in kinds


def test_speech_after_a_pause_is_not_danced(model):
    # each utterance after 2 s of silence starts a section and a fresh music gate; with the
    # gate's windows reaching into the empty history before it, this one (speech in a quiet
    # room) opened the gate at 1.9 s and was danced for 3.9 s
    import shutil

    from livedance.audio import soundscape as ss

    if shutil.which("espeak-ng") is None:
        pytest.skip("espeak-ng not installed (apt-get install espeak-ng)")
    talk = ss.speech(30.0, "en-gb+f3", 130, seed=1, sr=SR)[:10 * SR]
    talk = talk + ss.pink_noise(10.0, -55.0, seed=101, sr=SR)[:len(talk)]
    y = np.concatenate([np.zeros(2 * SR), talk, np.zeros(3 * SR), talk]).astype(np.float32)
    frames = LiveEngine(model, fps=30).process(y)
    assert len(frames) > 30 * 20
    assert not any(f.label for f in frames)
    assert not any(f.beat_start is not None for f in frames)


@pytest.mark.parametrize("block", [512, 4096])
def test_gate_and_provisional_start_block_by_block_equal_the_whole_signal(
        model, speech_music_speech, block):
    y = speech_music_speech[0]
    ref = LiveEngine(model, fps=30).process(y)
    eng = LiveEngine(model, fps=30, threaded=block == 512)
    try:
        out = []
        for i in range(0, len(y), block):
            out += eng.process_online(y[i:i + block])
        out += eng.finish()
    finally:
        eng.close()
    # the same figures, events and frames; the clock agrees to 1e-6 beat, the angles to
    # 2e-6 rad (rounding, left: see the note in _same's callers above)
    _same(out, ref, atol=2e-6, beat_atol=1e-6)
    # the same events (a frame carries those decided since the last one: in the whole signal
    # all come with the first)
    ev = sorted((e.kind, round(e.t, 6)) for f in out for e in f.events)  # to 1 us
    assert ev == sorted((e.kind, round(e.t, 6)) for f in ref for e in f.events)


def test_a_player_far_behind_a_live_engine_catches_up_without_losing_a_recorded_frame(
        model, tune):
    """The machine stalls for a second (the engine is fed nothing): the player, now ~60 frames
    behind a source that keeps only its last 20, skips to the due frame, and its recorder
    still gets every frame in order (a catch-up that first made the due frame asked the
    source for frames it had already dropped: an IndexError in the middle of a show)."""
    import time

    from livedance.live.source import EngineSource
    from livedance.sinks.player import Player, WallClock

    def blocks():
        for k, i in enumerate(range(0, len(tune.y), 512)):
            if k == 60:
                time.sleep(1.0)
            yield tune.y[i:i + 512]

    class Recorder:
        every_frame, name = True, "recorder"

        def __init__(self):
            self.got = []

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            pass

        def send(self, frame):
            self.got.append(frame.index)

    eng = LiveEngine(model, fps=60.0, style="C")
    src = EngineSource(eng, blocks(), keep=20)
    src.frame(0)
    rec = Recorder()
    st = Player(src, [rec], WallClock(0.0)).run(max_frames=240)
    assert st.dropped >= 40, st
    assert rec.got == list(range(len(rec.got))) and len(rec.got) >= st.sent + st.dropped - 1


@pytest.mark.parametrize("bpm, seed", [(120, 11), (97, 12), (134, 13)])
def test_a_dance_the_first_window_places_is_placed_from_its_verdict(model, bpm, seed):
    # no provisional style: the first style window (its end at 8 s) decides, its verdict
    # comes 1 s later (when its beats are in); the dance may not show before that, and block
    # by block it is the same as the whole signal (it was placed from the window's end, and
    # the whole signal showed it up to 0.5 s before the verdict)
    y = make_tune(bpm=bpm, meter=4, bars=int(20 * bpm / 240), sr=SR, seed=seed).y

    def run(block):
        eng = LiveEngine(model, fps=30)
        eng.watch.provisional_beats = 10 ** 9
        if block is None:
            return eng, eng.process(y)
        out = []
        for i in range(0, len(y), block):
            out += eng.process_online(y[i:i + block])
        return eng, out + eng.finish()

    eng, whole = run(None)
    verdicts = [e.t for f in whole for e in f.events if e.kind == "style"]
    assert verdicts
    first = next(f.time_s for f in whole if f.label)
    assert first >= verdicts[0] + 1.0  # not before the verdict (the window ends at verdicts[0])
    _, blocks = run(512)
    _same(blocks, whole, atol=2e-6, beat_atol=1e-6)


@pytest.fixture(scope="module")
def fast_tune():
    return make_tune(bpm=150, meter=4, bars=16, sr=SR, seed=5)


def test_a_rumba_tracked_at_double_tempo_is_danced_at_half_of_it(model, fast_tune):
    """The corpus' rumba is danced at ~81 BPM: on 150-BPM music the tracker's beats are twice
    the rumba's, and the dance follows every other one; a cha-cha on the same music follows
    every beat."""
    y, true_b = fast_tune.y, fast_tune.beats
    eng = LiveEngine(model, fps=30, style="R")
    frames = eng.process(y)
    danced = eng.danced.log.t
    assert eng.danced.halved > 0 and eng.dances
    # (from the first review of the octave on, 4 s after the first beats' decision: the
    # tracker's first intervals, as it locks on, are not yet its tempo)
    late = danced[(danced > 7.0) & (danced < true_b[-1] + 0.1)]
    assert np.median(np.diff(late)) == pytest.approx(2 * 60 / 150, rel=0.05)
    # on the tune's beats, always the same set of every other one (the more strongly heard:
    # the snare's back beats here)
    d = np.abs(late[:, None] - true_b[None, :])
    assert np.all(d.min(axis=1) < 0.07)
    assert len(set(np.argmin(d, axis=1) % 2)) == 1
    # the beat events and the bar positions are the dance's: a beat message per danced beat
    on = [f for f in frames if f.label.startswith("R-")]
    assert on and {f.meter for f in on} == {4}
    beats = np.array([f.time_s for f in on if f.beat_start is not None])
    assert np.median(np.diff(beats)) == pytest.approx(2 * 60 / 150, rel=0.1)
    # block by block, the same
    for block in (512, 4096):
        out, eng2 = [], LiveEngine(model, fps=30, style="R")
        for i in range(0, len(y), block):
            out += eng2.process_online(y[i:i + block])
        out += eng2.finish()
        _same(out, frames)
    # a cha-cha is danced at the tracked tempo
    cha = LiveEngine(model, fps=30, style="C")
    cha.process(y)
    assert cha.danced.halved == 0 and len(cha.danced.log) == len(cha.beats) + cha.danced.filled


def test_real_rumba_tracked_at_double_tempo_halved_the_same_for_any_blocks(model, shared_data):
    """ChoreoNet R/7, a 65-BPM rumba, style classified: from ~50 s the tracker takes it at 130
    BPM, and the dance, a rumba, follows every other tracked beat, on the annotated beats;
    block by block it is the same as the whole signal (the octave decided at the provisional
    style, the windows and the 4-s reviews)."""
    from livedance.audio.io import load_audio
    from livedance.data.beatfile import read_beats

    root = shared_data / "choreonet"
    y, _ = load_audio(root / "music" / "R" / "7.mp3", sr=SR, duration=80)
    ref, _ = read_beats(root / "beats" / "R" / "7.beats")
    whole = LiveEngine(model, fps=20)
    frames = whole.process(y)
    tracked = whole.beats
    late = tracked[(tracked > 55.0) & (tracked < 78.0)]
    assert np.median(np.diff(late)) < 0.5  # the tracker at double tempo
    dl = whole.danced.log.t
    halved = dl[(dl > 58.0) & (dl < 78.0)]
    assert whole.danced.halved > 20 and np.median(np.diff(halved)) > 0.8
    near = np.abs(halved[:, None] - ref[None, :]).min(axis=1)
    assert np.mean(near < 0.07) > 0.8
    assert {f.style for f in frames if 58.0 < f.time_s < 78.0} == {"R"}
    for block in (700, 4096):
        eng, out = LiveEngine(model, fps=20), []
        for i in range(0, len(y), block):
            out += eng.process_online(y[i:i + block])
        out += eng.finish()
        assert np.array_equal(eng.danced.log.t, dl)
        _same(out, frames, atol=2e-6, beat_atol=1e-6)
