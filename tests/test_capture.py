"""The capture method (thesis §3.1) on small synthetic scenes the tests draw with OpenCV."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from _capture_scene import COLOURS, labels_for, render, ring_rig, trajectories

from livedance.capture.colour import detect, learn_colours
from livedance.capture.kalman import KalmanBank
from livedance.capture.labels import LabelSet
from livedance.capture.tracker import LOST, PREDICTED, TRACKED, MarkerTracker, reproject
from livedance.capture.triangulate import Rig, dlt, triangulate

COLS = [COLOURS["red"], COLOURS["green"], COLOURS["blue"]]
NAMES = ["a", "b", "c"]


def _normalised(calib, X):
    uv = reproject(calib, X[None])[0]
    return np.stack([cam.normalise(uv[v][None])[0] for v, cam in enumerate(calib)]), uv


def test_triangulation_from_three_distorted_views_is_exact_without_noise_and_mm_with_it():
    calib = ring_rig(3)
    rig = Rig.from_calibration(calib)
    rng = np.random.default_rng(1)
    errs = []
    for _ in range(50):
        X = np.array([0, 0, 1.0]) + rng.uniform(-0.5, 0.5, 3)
        xn, _ = _normalised(calib, X)
        assert np.linalg.norm(triangulate(rig, xn).X - X) < 1e-6
        uv = reproject(calib, X[None])[0] + rng.normal(0, 0.2, (3, 2))
        xn = np.stack([cam.normalise(uv[v][None])[0] for v, cam in enumerate(calib)])
        tr = triangulate(rig, xn)
        assert tr.used.all() and tr.residual_px < 1.0
        errs.append(np.linalg.norm(tr.X - X))
    assert np.sqrt(np.mean(np.square(errs))) < 0.004    # 0.2 px at 3 m, f = 260 px


def test_an_outlier_view_is_dropped_and_the_point_stays_accurate():
    calib = ring_rig(4)
    rig = Rig.from_calibration(calib)
    X = np.array([0.1, -0.2, 1.1])
    xn, uv = _normalised(calib, X)
    uv_bad = uv.copy()
    uv_bad[2] += (25.0, -18.0)                         # a wrong blob in view 2
    xb = np.stack([cam.normalise(uv_bad[v][None])[0] for v, cam in enumerate(calib)])
    naive = dlt(rig.P, xb)
    assert np.linalg.norm(naive - X) > 0.02            # all views together are pulled off
    tr = triangulate(rig, xb, max_residual_px=3.0)
    assert tr.used.tolist() == [True, True, False, True]
    assert np.linalg.norm(tr.X - X) < 1e-6


def test_two_views_that_disagree_place_no_point():
    calib = ring_rig(3)
    rig = Rig.from_calibration(calib)
    X = np.array([0.0, 0.0, 1.0])
    xn, uv = _normalised(calib, X)
    uv[1] += (0.0, 30.0)
    xb = np.stack([cam.normalise(uv[v][None])[0] for v, cam in enumerate(calib)])
    xb[2] = np.nan
    tr = triangulate(rig, xb)
    assert not np.isfinite(tr.X).any() and not tr.used.any()


def test_triangulating_many_markers_at_once_equals_one_by_one():
    from livedance.capture.triangulate import triangulate_many

    calib = ring_rig(4)
    rig = Rig.from_calibration(calib)
    rng = np.random.default_rng(5)
    X = np.array([0, 0, 1.0]) + rng.uniform(-0.5, 0.5, (12, 3))
    uv = reproject(calib, X) + rng.normal(0, 0.3, (12, 4, 2))
    uv[3, 1] += (20.0, 5.0)                            # an outlier view
    uv[5, :3] = np.nan                                 # seen once: not placed
    uv[7, [0, 2]] = np.nan                             # two views
    xn = np.stack([[cam.normalise(uv[m, v][None])[0] if np.isfinite(uv[m, v]).all()
                    else (np.nan, np.nan) for v, cam in enumerate(calib)] for m in range(12)])
    Xb, used, res = triangulate_many(rig, xn)
    for m in range(12):
        one = triangulate(rig, xn[m])
        assert np.allclose(Xb[m], one.X, atol=1e-7, equal_nan=True)
        assert (used[m] == one.used).all()
        assert np.isclose(res[m], one.residual_px, equal_nan=True, atol=1e-6)
    assert not used[3, 1] and np.isnan(Xb[5]).all() and used[7].sum() == 2


def test_the_kalman_filter_follows_a_constant_velocity_and_carries_it_through_a_gap():
    kf = KalmanBank(1, 1 / 30, accel_std=5.0, meas_std=0.002)
    v = np.array([0.6, -0.3, 0.1])
    kf.start([0], np.zeros((1, 3)))
    for k in range(1, 31):
        kf.predict()
        kf.update([0], (v * k / 30)[None])
    assert np.allclose(kf.velocity[0], v, atol=0.03)
    for _ in range(31, 41):                            # ten frames without a measurement
        pred, sd = kf.predict()
    assert np.linalg.norm(pred[0] - v * 40 / 30) < 0.01
    assert sd[0] > 0.002                               # the uncertainty grew


def test_a_measurement_trusted_less_moves_the_kalman_track_less():
    moved = []
    for std in (None, 0.009):
        kf = KalmanBank(2, 1 / 30, accel_std=5.0, meas_std=0.003)
        kf.start([0, 1], np.zeros((2, 3)))
        kf.predict()
        kf.update([0, 1], np.full((2, 3), 0.01), None if std is None else np.array([0.003, std]))
        moved.append(kf.position[:, 0])
    assert moved[0][0] == moved[0][1] == moved[1][0]    # default: meas_std for both
    assert 0 < moved[1][1] < moved[1][0]

def test_the_colour_gaussian_finds_its_marker_and_not_a_differently_coloured_one():
    calib = ring_rig(3)
    X = trajectories(1, 3)[0]
    imgs = render(calib, X, COLS, noise=2.0)
    uv = reproject(calib, X)
    model = learn_colours(imgs, uv)
    assert model.learnt_.all()
    for m in range(3):
        c = np.round(uv[m, 0]).astype(int)
        win = (c[0] - 12, c[1] - 12, c[0] + 13, c[1] + 13)
        d = detect(imgs[0], win, model.mean_[m, 0], model.icov_[m, 0])
        assert d.count >= 4 and np.linalg.norm(d.xy - uv[m, 0]) < 0.5
        other = (m + 1) % 3
        d = detect(imgs[0], win, model.mean_[other, 0], model.icov_[other, 0])
        assert d.count < 4 or np.linalg.norm(d.xy - uv[m, 0]) > 3  # not this blob


def test_luma_normalised_chroma_gives_a_shaded_ball_one_colour():
    from livedance.capture.colour import to_crcb

    lit = np.array([[[40, 40, 220]]], np.uint8)                  # BGR red, and in shadow:
    dark = (lit * 0.45).astype(np.uint8)
    plain = np.linalg.norm(to_crcb(lit) - to_crcb(dark))
    norm = np.linalg.norm(to_crcb(lit, 32.0) - to_crcb(dark, 32.0))
    assert plain > 20 and norm < 0.2 * plain
    grey = np.full((1, 1, 3), 12, np.uint8)                        # dark grey stays grey
    assert np.allclose(to_crcb(grey, 32.0), 128, atol=1)


def test_a_similar_coloured_blob_in_the_window_does_not_drag_the_marker():
    calib = ring_rig(3)
    X = np.array([[0.0, 0.0, 1.0]])
    imgs = render(calib, X, [COLOURS["red"]])
    uv = reproject(calib, X)
    model = learn_colours(imgs, uv)
    img = imgs[0].copy()
    c = uv[0, 0]
    cv2.circle(img, (int(c[0] + 9), int(c[1] + 2)), 2, COLOURS["red"], -1)   # a second red dot
    win = (int(c[0]) - 15, int(c[1]) - 15, int(c[0]) + 16, int(c[1]) + 16)
    d = detect(img, win, model.mean_[0, 0], model.icov_[0, 0], predicted=c, merge_radius=3.5)
    assert np.linalg.norm(d.xy - c) < 0.5
    assert d.total > d.count                                                 # it was seen
    plain = detect(img, win, model.mean_[0, 0], model.icov_[0, 0], merge_radius=1e9)
    assert np.linalg.norm(plain.xy - c) > 1.0         # the thesis' plain mean is dragged



def test_a_touching_blob_of_the_marker_colour_drags_the_disc_centre_less():
    calib = ring_rig(3)
    X = np.array([[0.0, 0.0, 1.0]])
    imgs = render(calib, X, [COLOURS["red"]], radius=0.06)
    uv = reproject(calib, X)
    model = learn_colours(imgs, uv)
    c = uv[0, 0]
    r = calib[0].focal * 0.06 / calib[0].to_camera(X)[0, 2]           # 5 px
    win = (int(c[0]) - 25, int(c[1]) - 25, int(c[0]) + 26, int(c[1]) + 26)
    drag = []
    for length in (6, 10, 14):
        img = imgs[0].copy()
        # a red strap touching the marker: one connected blob with it
        cv2.rectangle(img, (int(c[0] + r - 1), int(c[1] - 1)),
                      (int(c[0] + r + length), int(c[1] + 1)), COLOURS["red"], -1)
        whole = detect(img, win, model.mean_[0, 0], model.icov_[0, 0], predicted=c)
        disc = detect(img, win, model.mean_[0, 0], model.icov_[0, 0], predicted=c,
                      disc_radius=1.5 * r + 1.0)
        assert disc.count < whole.count
        drag.append((np.linalg.norm(whole.xy - c), np.linalg.norm(disc.xy - c)))
    whole, disc = np.array(drag).T
    assert whole[-1] > 3.0 and np.all(np.diff(whole) > 0)   # the blob's mean follows the strap
    assert disc.max() < 1.5                                  # the disc's stays on the marker


def _track(calib, X, noise=2.0, hide=None, tracker_kw=None, labels=None):
    frames = [render(calib, X[k], COLS[:X.shape[1]], noise=noise,
                     hide=hide(k) if hide else None, rng=np.random.default_rng(k))
              for k in range(len(X))]
    lab = labels or labels_for(calib, X[0], NAMES[:X.shape[1]])
    tr = MarkerTracker(calib, lab, 30.0, **(tracker_kw or {}))
    return tr, frames, tr.process(frames)


def test_markers_are_tracked_in_3d_within_a_few_millimetres():
    calib = ring_rig(3)
    X = trajectories(60, 3)
    _, _, res = _track(calib, X)
    assert (res.state == TRACKED).all()
    err = np.linalg.norm(res.xyz - X, axis=-1)
    assert np.sqrt(np.mean(err ** 2)) < 0.006
    assert np.nanmedian(res.residual_px) < 0.5


def test_a_marker_hidden_in_all_but_one_view_for_five_frames_is_carried_by_the_prediction():
    calib = ring_rig(3)
    X = trajectories(50, 3)
    _, _, res = _track(calib, X, hide=lambda k: {1: {0, 2}} if 20 <= k < 25 else None)
    s = res.state[:, 1]
    assert (s[20:25] == PREDICTED).all() and (s[:20] == TRACKED).all()
    assert (s[25:] == TRACKED).all()
    err = np.linalg.norm(res.xyz[20:25, 1] - X[20:25, 1], axis=-1)
    assert err.max() < 0.06              # a curving path, predicted straight and slowing: cm
    assert (res.state[:, [0, 2]] == TRACKED).all()


def test_a_gap_longer_than_the_bound_is_lost_and_the_marker_comes_back_when_seen():
    calib = ring_rig(3)
    X = trajectories(70, 3)
    _, _, res = _track(calib, X, hide=lambda k: {2: {0, 1, 2}} if 10 <= k < 40 else None,
                       tracker_kw={"max_gap": 0.2, "max_window": 64})
    s = res.state[:, 2]
    bound = int(0.2 * 30)
    assert (s[10:10 + bound] == PREDICTED).all()
    assert (s[10 + bound:40] == LOST).all()
    assert np.isnan(res.xyz[10 + bound:40, 2]).all()
    back = np.nonzero(s[40:] == TRACKED)[0]
    assert len(back) and back[0] <= 3             # found again within a few frames
    assert s[40] == LOST                          # a lost marker's first sighting is not taken
    run = max(b - a for a, b, st in res.gaps(2))
    assert run == 30 + back[0]                    # ... until the next frame confirms it
    assert res.summary()[2]["longest_predicted_s"] == pytest.approx(bound / 30)


def test_frame_by_frame_tracking_equals_the_whole_take():
    calib = ring_rig(3)
    X = trajectories(40, 3)
    tr, frames, whole = _track(calib, X, hide=lambda k: {0: {1}} if 5 <= k < 15 else None)
    tr.reset()
    online = [tr.process_online(f) for f in frames]
    res = tr.finish()
    for key in ("xyz", "state", "n_views", "residual_px", "obs", "counts", "used", "windows",
                "predicted", "measured", "flagged"):
        a, b = getattr(whole, key), getattr(res, key)
        assert np.array_equal(a, b, equal_nan=True), key
        assert np.array_equal(np.stack([getattr(o, key) for o in online]), a, equal_nan=True)


def test_a_correction_restarts_a_marker_that_was_lost_far_from_where_it_went():
    calib = ring_rig(3)
    X = trajectories(60, 3)
    X[25:, 0] += np.array([0.5, 0.3, 0.0])       # jumps away while hidden

    def hide(k):
        return {0: {0, 1, 2}} if 10 <= k < 25 else None

    kw = {"max_gap": 0.1, "max_window": 20}
    _, frames, res = _track(calib, X, hide=hide, tracker_kw=kw)
    assert (res.state[30:, 0] == LOST).all()     # its windows wait where it was
    lab = labels_for(calib, X[0], NAMES)
    fix = reproject(calib, X[30, :1])[0]
    lab2 = lab.with_correction(LabelSet(30, {"a": fix}))
    tr = MarkerTracker(calib, lab2, 30.0, **kw)
    res2 = tr.process(frames)
    assert (res2.state[30:, 0] == TRACKED).all()
    assert np.linalg.norm(res2.xyz[30:, 0] - X[30:, 0], axis=-1).max() < 0.01
    assert np.array_equal(res2.state[:30], res.state[:30])
