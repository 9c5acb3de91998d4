"""The live engine end to end on a synthetic tune with the shipped model."""

from __future__ import annotations

import numpy as np
import pytest

from livedance.audio.synth import make_tune
from livedance.live.engine import SR, LiveEngine


@pytest.fixture(scope="module")
def model():
    from livedance.learn.modelfile import default_model_path, load_model

    p = default_model_path()
    if not p.exists():
        pytest.skip(f"no shipped model at {p}")
    return load_model(p)


@pytest.fixture(scope="module")
def tune():
    return make_tune(bpm=120, meter=4, bars=14, sr=SR, seed=3)


@pytest.fixture(scope="module")
def whole(model, tune):
    eng = LiveEngine(model, fps=30, style="C", read_ahead=0.0)
    return eng, eng.process(tune.y)


def _same(a, b):
    assert len(a) == len(b)
    assert [f.figure for f in a] == [f.figure for f in b]
    assert np.allclose([f.beat for f in a], [f.beat for f in b], equal_nan=True, atol=1e-9)
    assert np.allclose(np.array([f.angles for f in a]), np.array([f.angles for f in b]),
                       atol=1e-7)


def test_frames_at_the_clock_and_dancing_on_the_beat(whole, tune):
    eng, frames = whole
    dur = len(tune.y) / SR
    assert abs(len(frames) - dur * 30) <= 1
    assert np.allclose(np.diff([f.time for f in frames]), 1 / 30)
    danced = [f for f in frames if f.figure]
    assert danced and frames[0].figure == "" and danced[-1].style == "C"
    figs = eng.state.figures
    assert len(figs) >= 3 and all(g.label.startswith("C-") for g in figs)
    # figures start on beats (tracked beats within 70 ms of the tune's) and on the bar lines
    # the tracker gave when the dance was placed
    true_beats = np.append(tune.beats, tune.beats[-1] + 0.5)
    tracked = np.asarray(eng.beats)
    for g in figs:
        if g.start_beat < len(tracked):
            assert np.min(np.abs(true_beats - tracked[g.start_beat])) < 0.07, g
        assert (g.start_beat - eng.start_beat) % 4 == 0
    r = eng.ref_beat
    assert (eng.beat_in_bar[r] - 1 + eng.start_beat - r) % 4 == 0
    # the dance clock is on the beat: at the true beats (after the dance starts) it reads a
    # whole beat (within 0.15 beat)
    t_frames = np.array([f.time for f in frames])
    clock = np.array([f.beat for f in frames])
    start_t = next(f.time for f in danced)
    for tb in true_beats[(true_beats > start_t + 1.0) & (true_beats < dur - 1.0)]:
        c = np.interp(tb, t_frames, clock)
        assert abs(c - np.round(c)) < 0.15, (tb, c)
    # a new figure event on each figure start, a beat event per beat
    starts = [f for f in frames if f.new_figure]
    assert len(starts) == len({(f.figure, round(f.beat)) for f in starts})
    assert sum(f.new_beat for f in danced) >= 0.9 * (danced[-1].beat - danced[0].beat)


@pytest.mark.parametrize("block", [512, 1000, 4096])
def test_block_by_block_equals_the_whole_signal(model, tune, whole, block):
    _, ref = whole
    eng = LiveEngine(model, fps=30, style="C", read_ahead=0.0)
    out = []
    for i in range(0, len(tune.y), block):
        out += eng.process_online(tune.y[i:i + block])
    out += eng.finish()
    _same(out, ref)


def test_read_ahead_and_auto_style(model, tune):
    """With read-ahead the output trails the analysis by it; without --style the classifier
    picks one of the model's styles from the first seconds and the dance follows."""
    eng = LiveEngine(model, fps=20, read_ahead=2.0, style_seconds=6.0)
    y = tune.y
    out = eng.process_online(y[: 10 * SR])
    assert abs(out[-1].time - (10.0 - 2.0)) <= 0.05
    out += eng.process_online(y[10 * SR:]) + eng.finish()
    assert eng.style in model.style.styles_
    if model.style_labels(eng.style) and model.dance is not None:
        assert any(f.figure for f in out)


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


def test_dance_clock_follows_a_tempo_step(model):
    """110 → 132 BPM halfway: from two bars after the step the dance clock reads a whole beat
    at every beat of the tune again (within 0.15 beat), and the dance goes on."""
    bpm = np.concatenate([np.full(40, 110.0), np.full(40, 132.0)])
    tune = make_tune(bpm=bpm, meter=4, bars=20, sr=SR, seed=6)
    eng = LiveEngine(model, fps=30, style="C")
    frames = eng.process(tune.y)
    t = np.array([f.time for f in frames])
    clock = np.array([f.beat for f in frames])
    after = tune.beats[(tune.beats > tune.beats[48]) & (tune.beats < t[-1] - 1.0)]
    assert len(after) > 20
    for tb in after:
        c = np.interp(tb, t, clock)
        assert abs(c - np.round(c)) < 0.15, (tb, c)
    late = [f for f in frames if f.time > tune.beats[48]]
    assert all(f.figure for f in late) and np.isclose(np.median([f.bpm for f in late]), 132, atol=5)
