"""Streaming motion: the beat grid figure by figure, the causal foot planter."""

from __future__ import annotations

import numpy as np
import pytest
from test_synthesize import SK, _bounce_take, _model

from livedance.evaluate.motion_metrics import foot_skating_ratio
from livedance.motion.features import from_model
from livedance.motion.stream import FootPlanter, MotionStream
from livedance.motion.synthesize import FRAMES_PER_BEAT, MotionGenerator
from livedance.stream import check_streaming

FIGS = [("A", 2, 4), ("B", 6, 2), ("HOLD", 8, 2), ("A", 10, 4), ("B", 14, 2), ("A", 16, 4)]


@pytest.fixture(scope="module")
def models():
    return {"A": _model("A", _bounce_take(4, travel=(0.0, 0.6)), 4),
            "B": _model("B", _bounce_take(2, travel=(0.3, 0.0), turn=0.5), 2)}


def _joint_grid(gen, figs):
    spans = gen._spans(figs)
    rng = np.random.default_rng(gen.seed)
    comp = gen._compose(spans, rng)
    f = gen._grid_mlpg if gen.method == "mlpg" else gen._grid_thesis
    return f(spans, comp, rng)


@pytest.mark.parametrize("variation", [0.0, 1.0])
def test_thesis_stream_equals_the_joint_generator(models, variation):
    gen = MotionGenerator(SK, models, method="thesis", variation=variation, seed=5)
    assert np.array_equal(MotionStream(gen).process(FIGS), _joint_grid(gen, FIGS))


@pytest.mark.parametrize("variation", [0.0, 1.0])
def test_mlpg_stream_is_close_to_the_joint_solve(models, variation):
    """A one-beat lag and one pinned beat of history reproduce the whole-choreography MLPG
    (< 1e-3 model units: m or rad)."""
    gen = MotionGenerator(SK, models, method="mlpg", variation=variation, seed=5)
    st = MotionStream(gen).process(FIGS)
    joint = _joint_grid(gen, FIGS)
    assert st.shape == joint.shape
    assert np.abs(st - joint).max() < 1e-3


@pytest.mark.parametrize("method", ["mlpg", "thesis"])
def test_figures_pushed_in_any_groups_give_the_whole_choreographys_grid(models, method):
    gen = MotionGenerator(SK, models, method=method, variation=1.0, seed=5)
    assert all(check_streaming(lambda: MotionStream(gen), FIGS, (1, 2, 4)).values())


def test_push_makes_all_but_the_tail_final(models):
    gen = MotionGenerator(SK, models, method="mlpg", variation=1.0, seed=1)
    ms = MotionStream(gen, tail_beats=1.0)
    assert len(ms.push("A", 2, 4)) == 3 * FRAMES_PER_BEAT and ms.ready_beat == 5
    out = ms.push("B", 6, 2)
    assert len(out) == 2 * FRAMES_PER_BEAT and ms.ready_beat == 7
    assert len(ms.finish()) == FRAMES_PER_BEAT and ms.ready_beat == 8
    with pytest.raises(ValueError, match="finished"):
        ms.push("A", 8, 4)
    ms = MotionStream(gen)
    ms.push("A", 2, 4)
    with pytest.raises(ValueError, match="contiguous"):
        ms.push("A", 9, 4)
    ms.push("B", 6, 2)
    ms.finish()
    ang, lift, labels = ms.frames(np.array([2.0, 5.99, 6.5, 7.9]))
    assert ang.shape == (4, SK.n_dof) and list(labels) == ["A", "A", "B", "B"]
    grid_pose = from_model(ms.grid_[:1], SK)
    assert np.allclose(ang[0], grid_pose[0], atol=5e-3) and np.isfinite(lift).all()


def test_foot_planter_blocks_equal_whole_and_it_plants(models):
    gen = MotionGenerator(SK, models, method="mlpg", variation=1.0, seed=2, foot_lock=False)
    ms = MotionStream(gen)
    ms.process(FIGS)
    fps = 60.0
    beat = 2 + np.arange(int(18 * 0.5 * fps)) / fps / 0.5  # 120 BPM
    ang, lift, _ = ms.frames(beat)
    fp = FootPlanter(SK, fps)
    whole = fp.process(ang, lift)
    fp.reset()
    rng = np.random.default_rng(0)
    parts, i = [], 0
    while i < len(ang):
        n = int(rng.integers(1, 40))
        parts.append(fp.process_online(ang[i:i + n], lift[i:i + n]))
        i += n
    assert np.allclose(np.concatenate(parts), whole, atol=1e-12)
    # the one-pole filter is closed-form on blocks of <= 16 frames, lfilter on longer ones
    res = check_streaming(lambda: FootPlanter(SK, fps), (ang, lift), (1, 16, 17, 1000),
                          equal=lambda a, b: np.allclose(a, b, atol=1e-12))
    assert all(res.values()), res
    feet = [SK.index(n) for n in ("LeftToe", "RightToe", "LeftFoot", "RightFoot")]
    lifted = ang.copy()
    lifted[:, 1] += lift
    raw = foot_skating_ratio(SK.fk(lifted), fps, feet)
    planted = foot_skating_ratio(SK.fk(whole), fps, feet)
    assert planted < 0.5 * raw, (planted, raw)
    assert SK.fk(whole)[:, feet, 1].min() > 0.0


def test_continue_from_starts_where_the_last_stream_left_the_floor(models):
    """A new stream (a new dance) starts its first figure at the old one's floor position
    and heading, not at the centre."""
    gen = MotionGenerator(SK, models, method="mlpg", variation=0.0, seed=1, floor_radius=0)
    old = MotionStream(gen)
    old.process([("A", 0, 4), ("B", 4, 2), ("A", 6, 4)])
    new = MotionStream(gen)
    new.continue_from(old)
    new.push("B", 10, 2)
    new.finish()
    fresh = MotionStream(gen).process([("B", 10, 2)])
    end_old = from_model(old.grid_[-1:], SK)[0]
    start_new = from_model(new.grid_[:1], SK)[0]
    assert np.hypot(*(end_old[[0, 2]] - start_new[[0, 2]])) < 0.05  # m
    assert abs(end_old[3] - start_new[3]) < 0.05  # heading, rad
    assert np.hypot(*from_model(fresh[:1], SK)[0][[0, 2]]) < 0.05  # a fresh one: the centre
    with pytest.raises(ValueError, match="without figures"):
        new.continue_from(old)


def test_continue_at_starts_where_the_old_stream_has_the_dancer_at_that_beat(models):
    """A new dance that cuts the old one short (a change of style) starts at the old one's
    floor position and heading at the cut, not at the end of its decided figures."""
    gen = MotionGenerator(SK, models, method="mlpg", variation=0.0, seed=1, floor_radius=0)
    old = MotionStream(gen)
    old.process([("A", 0, 4), ("B", 4, 2), ("A", 6, 4)])
    at = old.frames(np.array([6.0]))[0][0]
    new = MotionStream(gen)
    new.continue_at(old, 6.0)
    new.push("B", 6, 2)
    new.finish()
    start_new = from_model(new.grid_[:1], SK)[0]
    end_old = from_model(old.grid_[-1:], SK)[0]
    assert np.hypot(*(at[[0, 2]] - start_new[[0, 2]])) < 0.05  # m
    assert abs(at[3] - start_new[3]) < 0.05  # heading, rad
    assert np.hypot(*(end_old[[0, 2]] - at[[0, 2]])) > 0.1  # (the end is elsewhere)
    with pytest.raises(ValueError, match="without figures"):
        new.continue_at(old, 6.0)
