"""Motion synthesis on the beat grid: frame counts, beats on beats, bounded travel, seeds."""

from __future__ import annotations

import numpy as np
import pytest

from livedance.evaluate.motion_metrics import kinematic_beats
from livedance.motion.features import to_model
from livedance.motion.skeleton import canonical_skeleton
from livedance.motion.synthesize import (
    FRAMES_PER_BEAT,
    FigureMotion,
    MotionGenerator,
    dance_features,
    figure_frames,
    relative_root,
)

SK = canonical_skeleton()


def _bounce_take(n_beats=4, fps=80.0, tempo=100.0, travel=(0.0, 0.0), turn=0.0):
    """A take that bends the knees once per beat (still on every beat) and travels."""
    n = int(round(n_beats * 60.0 / tempo * fps))
    ph = np.arange(n) / (n - 1) * n_beats  # beats
    a = np.zeros((n, SK.n_dof))
    a[:, 1] = SK.hip_height() - 0.03 * (1 - np.cos(2 * np.pi * ph))
    a[:, 0] = travel[0] * ph / n_beats
    a[:, 2] = travel[1] * ph / n_beats
    a[:, 3] = turn * ph / n_beats
    k = 3 + 3 * list(SK.rot_joints).index(SK.index("LeftLeg"))
    a[:, k] = 0.3 * (1 - np.cos(2 * np.pi * ph))  # knee flexion
    k = 3 + 3 * list(SK.rot_joints).index(SK.index("RightLeg"))
    a[:, k] = 0.3 * (1 - np.cos(2 * np.pi * ph))
    return a


def _model(label, take, n_beats):
    fr = figure_frames(take, n_beats, SK)
    f = dance_features(fr)
    P = 4
    st = np.repeat(np.arange(P), len(f) // P + 1)[: len(f)]
    means = np.stack([f[st == s].mean(0) for s in range(P)])
    cov = np.stack([np.diag(f[st == s].var(0) + 1e-6) for s in range(P)])
    A = np.eye(P) * 0.9 + np.eye(P, k=1) * 0.1
    A[-1, -1] = 1.0
    return FigureMotion(label, n_beats, A, means, cov, fr)


@pytest.fixture(scope="module")
def models():
    return {"A": _model("A", _bounce_take(4, travel=(0.0, 0.6)), 4),
            "B": _model("B", _bounce_take(2, travel=(0.3, 0.0), turn=0.5), 2)}


def test_relative_root_and_figure_frames():
    a = _bounce_take(4, travel=(0.5, 0.2), turn=0.4)
    a[:, 0] += 3.0
    a[:, 3] += 1.0
    x = relative_root(to_model(a, SK))
    assert np.allclose(x[0, [0, 2, 3]], 0)
    fr = figure_frames(a, 4, SK)
    assert fr.shape == (4 * FRAMES_PER_BEAT, SK.n_dof)


@pytest.mark.parametrize("method", ["mlpg", "thesis"])
def test_frames_and_beats_land_on_the_music(models, method):
    # tempo ramps from 100 to 140 BPM: beats land on beats all the same
    ibi = 60.0 / np.linspace(100, 140, 40)
    beats = 1.0 + np.concatenate([[0], np.cumsum(ibi[:-1])])
    figs = [("A", 0, 4), ("B", 4, 2), ("A", 6, 4), ("B", 10, 2), ("A", 12, 4)]
    gen = MotionGenerator(SK, models, fps=60.0, method=method, variation=0.0, foot_lock=False)
    m = gen.generate(figs, beats)
    span = beats[16] - beats[0]
    assert abs(len(m.angles) - span * 60.0) <= 1
    assert m.t0 == pytest.approx(beats[0])
    assert np.isfinite(m.angles).all()
    pos = SK.fk(m.angles)
    kb = kinematic_beats(pos, 60.0, smooth=2.0) + m.t0
    inner = beats[1:16]
    d = np.abs(inner[:, None] - kb[None, :]).min(axis=1)
    assert np.median(d) < 0.03, d  # the knee bounce is still on the beats (≤ 2 frames)
    assert list(m.labels[:3]) == ["A"] * 3 and len(m.boundaries) == 4


def test_variation_is_seeded_and_zero_is_deterministic(models):
    beats = np.arange(0, 20, 0.5)
    figs = [("A", 0, 4), ("B", 4, 2), ("A", 6, 4)]
    a = MotionGenerator(SK, models, variation=0.0, seed=1).generate(figs, beats).angles
    b = MotionGenerator(SK, models, variation=0.0, seed=2).generate(figs, beats).angles
    np.testing.assert_allclose(a, b)
    c = MotionGenerator(SK, models, variation=1.0, seed=1).generate(figs, beats).angles
    d = MotionGenerator(SK, models, variation=1.0, seed=1).generate(figs, beats).angles
    e = MotionGenerator(SK, models, variation=1.0, seed=3).generate(figs, beats).angles
    np.testing.assert_array_equal(c, d)
    assert not np.allclose(c, e) and not np.allclose(a, c)


def test_root_stays_on_the_floor_over_a_long_song(models):
    beats = np.arange(0, 400, 0.5)  # 800 beats of a figure that travels 0.6 m each time
    figs = [("A", 4 * i, 4) for i in range(199)]
    m = MotionGenerator(SK, models, variation=0.0, floor_radius=1.5).generate(figs, beats)
    r = np.hypot(m.angles[:, 0], m.angles[:, 2])
    assert r.max() < 2.0 * 1.5 * 1.1  # without steering it would be 199 × 0.6 m = 119 m away
    pos = SK.fk(m.angles)
    lowest = pos[:, :, 1].min(axis=1)
    assert np.percentile(lowest, 5) == pytest.approx(0.03, abs=0.01)  # feet on the floor


def test_hold_and_unknown_figures_stand_still(models):
    beats = np.arange(0, 10, 0.5)
    m = MotionGenerator(SK, models, variation=0.0, foot_lock=False).generate(
        [("A", 0, 4), ("HOLD", 4, 4), ("B", 8, 2)], beats)
    hold = (m.beat > 4.6) & (m.beat < 7.4)
    assert np.abs(np.diff(m.angles[hold], axis=0)).max() < 1e-3


def test_bad_choreography(models):
    gen = MotionGenerator(SK, models)
    with pytest.raises(ValueError, match="contiguous"):
        gen.generate([("A", 0, 4), ("B", 6, 2)], np.arange(0, 10, 0.5))
    with pytest.raises(ValueError, match="empty"):
        gen.generate([], np.arange(0, 10, 0.5))
