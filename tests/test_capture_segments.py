"""The capture tracker's consistency checks: a marker must keep its distance to the markers on
its body segment, so a blob of its paint elsewhere is not taken for it; a colour learnt at a
label that is the label's surroundings is not used."""

from __future__ import annotations

import numpy as np
from _capture_scene import COLOURS, labels_for, render, ring_rig

from livedance.capture.colour import learn_colours
from livedance.capture.io import read_report_csv, write_report_csv
from livedance.capture.segments import SegmentCheck
from livedance.capture.tracker import LOST, PREDICTED, TRACKED, MarkerTracker

NAMES = ["elbow", "wrist", "knee", "ankle"]
SEGMENTS = [("elbow", "wrist", 0.04), ("knee", "ankle", 0.03)]


def test_a_displaced_marker_is_blamed_and_not_its_neighbours():
    names = ["sho", "elb", "wri"]
    seg = SegmentCheck(names, [("sho", "elb", 0.05), ("elb", "wri", 0.04), ("x", "sho", 0.1)])
    assert len(seg) == 2                          # a pair naming an unknown marker is skipped
    X = np.array([[0.0, 0.0, 1.5], [0.0, 0.0, 1.2], [0.25, 0.0, 1.2]])
    for _ in range(3):
        seg.learn(X, np.ones(3, bool))
    assert np.allclose(seg.length, [0.3, 0.25])
    ok = np.ones(3, bool)
    assert not seg.blame(X, ok).any()
    Y = X.copy()
    Y[2] += [0.0, 0.2, 0.0]                       # the wrist on something else
    assert seg.blame(Y, ok).tolist() == [False, False, True]
    Y = X.copy()
    Y[1] += [0.0, 0.3, 0.0]                       # the elbow breaks both its pairs
    assert seg.blame(Y, ok).tolist() == [False, True, False]
    Z = X.copy()
    Z[2] = np.nan                                 # unknown markers are not checked
    assert not seg.blame(Z, ok & np.isfinite(Z[:, 0])).any()
    # between two ends with the same support, the one further from its prediction is blamed
    two = SegmentCheck(["a", "b"], [("a", "b", 0.03)])
    two.learn(X[1:], np.ones(2, bool))
    W = X[1:].copy()
    W[0] += [0.0, 0.2, 0.0]
    assert two.blame(W, np.ones(2, bool), np.array([1.0, 0.0])).tolist() == [True, False]
    assert two.blame(W, np.ones(2, bool), np.array([0.0, 1.0])).tolist() == [False, True]


def _scene(n=75):
    """An arm (elbow, wrist) and a leg (knee, ankle) moving slowly, and a stray ball of the
    wrist's paint (not a marker: another dancer's, a prop) flying past where the wrist hid."""
    t = np.arange(n) / 30.0
    elbow = np.stack([0.1 * np.cos(0.8 * t), 0.1 * np.sin(0.8 * t), 1.1 + 0.02 * t], 1)
    a = 0.6 * t
    wrist = elbow + 0.25 * np.stack([np.cos(a), np.sin(a), np.zeros(n)], 1)
    knee = np.stack([-0.1 + 0.05 * t, -0.2 + 0.0 * t, 0.5 + 0.0 * t], 1)
    ankle = knee + np.array([0.0, 0.03, -0.38])
    hide_from = 6
    # the stray ball rises past the wrist's last seen place, 13 cm further out from the elbow
    # (so never a forearm's length from it), at 1 m/s, level with it at frame 22
    out = (wrist[hide_from] - elbow[hide_from]) / 0.25
    p0 = wrist[hide_from] + 0.13 * out
    stray = p0 + np.array([0.0, 0.0, 1.0]) * ((np.arange(n) - 22) / 30.0)[:, None]
    X = np.stack([elbow, wrist, knee, ankle, stray], 1)
    return X, hide_from


def _run(segments, tmp_path=None):
    calib = ring_rig(3)
    X, h0 = _scene()
    cols = [COLOURS["red"], COLOURS["magenta"], COLOURS["green"], COLOURS["cyan"],
            COLOURS["magenta"]]

    def hide(k):
        return {1: {0, 1, 2}} if h0 <= k < 45 else None

    frames = [render(calib, X[k], cols, noise=2.0, hide=hide(k), rng=np.random.default_rng(k))
              for k in range(len(X))]
    lab = labels_for(calib, X[0, :4], NAMES)
    tr = MarkerTracker(calib, lab, 30.0, max_gap=0.1, max_window=64, segments=segments)
    return X, tr.process(frames)


def test_a_lost_marker_is_not_taken_back_on_a_ball_of_its_paint_that_breaks_its_segment():
    X, without = _run(())
    err = np.linalg.norm(without.xyz[:, 1] - X[:, 1], axis=-1)
    wrong = (without.state[:, 1] == TRACKED) & (err > 0.1)
    assert wrong[15:55].all()            # without the check: the wrist follows the stray ball

    X, res = _run(SEGMENTS)
    s = res.state[:, 1]
    err = np.linalg.norm(res.xyz[:, 1] - X[:, 1], axis=-1)
    assert ((s != TRACKED) | (err < 0.02)).all()     # never tracked anywhere but on the wrist
    assert res.flagged[:45, 1].any()                 # the stray ball was seen and set aside
    assert (s[10:45] == LOST).all()
    back = np.nonzero(s[45:] == TRACKED)[0]
    assert len(back) and back[0] <= 3                # and the wrist comes back when it shows
    assert (s[50:] == TRACKED).all()
    assert not res.flagged[:, [0, 2, 3]].any()       # its neighbour and the leg untouched
    assert (res.state[:, [0, 2, 3]] == TRACKED).all()
    summ = {r["marker"]: r for r in res.summary()}
    assert summ["wrist"]["flagged"] == int(res.flagged[:, 1].sum()) > 0
    assert summ["elbow"]["flagged"] == 0


def test_flagged_frames_are_in_the_report(tmp_path):
    _, res = _run(SEGMENTS)
    p = write_report_csv(tmp_path / "take.report.csv", res)
    back = read_report_csv(p)
    assert np.array_equal(back["flagged"], res.flagged)
    assert back["flagged"].any()


def test_a_colour_learnt_off_the_marker_is_not_used_in_that_view():
    calib = ring_rig(3)
    X = np.array([[0.0, 0.0, 1.0], [0.3, 0.2, 1.1]])
    cols = [COLOURS["magenta"], COLOURS["green"]]
    imgs = render(calib, X, cols)
    uv = np.stack([[cam.project(X[m][None])[0] for cam in calib] for m in range(2)])
    uv[0, 1] += [9.0, 0.0]                       # a click beside the small ball in view 1
    kept = learn_colours(imgs, uv, max_surround=1.0)
    assert kept.learnt_[0].all()
    assert np.linalg.norm(kept.mean_[0, 1] - 128.0) < 5      # it learnt the grey background
    checked = learn_colours(imgs, uv, max_surround=0.15)
    assert checked.learnt_[0].tolist() == [True, False, True]
    assert checked.learnt_[1].all()
    assert np.allclose(checked.mean_[0, 1], checked.mean_[0, [0, 2]].mean(axis=0))
    assert np.linalg.norm(checked.mean_[0, 1] - checked.mean_[0, 0]) < 5
    # every view's label off its ball: the least bad one is kept, the others take its colour
    uv[0, :] += [9.0, 0.0]
    worst = learn_colours(imgs, uv, max_surround=0.15)
    assert worst.learnt_[0].sum() == 1


def test_a_hidden_marker_is_carried_at_its_segment_length_from_a_seen_neighbour():
    calib = ring_rig(3)
    n = 40
    t = np.arange(n) / 30.0
    elbow = np.stack([0.1 * np.cos(t), 0.1 * np.sin(t), 1.1 + 0.0 * t], 1)
    a = 7.0 * t                                  # a fast swing: 1.75 m/s at the wrist
    wrist = elbow + 0.25 * np.stack([np.cos(a), np.sin(a), np.zeros(n)], 1)
    knee = np.stack([-0.1 + 0.05 * t, -0.2 + 0.0 * t, 0.5 + 0.0 * t], 1)
    ankle = knee + np.array([0.0, 0.03, -0.38])
    X = np.stack([elbow, wrist, knee, ankle], 1)
    cols = [COLOURS["red"], COLOURS["magenta"], COLOURS["green"], COLOURS["cyan"]]
    frames = [render(calib, X[k], cols, noise=2.0, hide={1: {0, 1, 2}} if k >= 10 else None,
                     rng=np.random.default_rng(k)) for k in range(n)]
    lab = labels_for(calib, X[0], NAMES)
    out = {}
    for pull in (False, True):
        tr = MarkerTracker(calib, lab, 30.0, max_gap=0.5, segments=SEGMENTS, segment_pull=pull)
        res = tr.process(frames)
        assert (res.state[10:25, 1] == PREDICTED).all()
        forearm = np.linalg.norm(res.xyz[10:25, 1] - res.xyz[10:25, 0], axis=-1)
        out[pull] = (forearm, np.linalg.norm(res.xyz[10:25, 1] - X[10:25, 1], axis=-1))
    assert np.abs(out[False][0] - 0.25).max() > 0.1          # straight on, off the arm
    assert np.abs(out[True][0] - 0.25).max() < 0.05           # on the arm
    assert out[True][1].mean() < 0.9 * out[False][1].mean()   # and nearer the wrist
