"""Camera calibration files and ``capture calibrate`` on synthetic checkerboard images."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from _capture_scene import board_view, look_at_camera, ring_rig, rotation

from livedance.capture.calib import (
    Board,
    Calibration,
    calibrate_views,
    read_calibration,
    write_calibration,
)
from livedance.capture.video import write_bgr_video
from livedance.errors import LivedanceError

COLS, ROWS, SQUARE = 8, 5, 0.055


@pytest.mark.parametrize("ext", [".yaml", ".json"])
def test_a_calibration_written_as_yaml_or_json_reads_back_identically(tmp_path, ext):
    calib = ring_rig(3)
    calib.cameras[1].rms_px = 0.25
    p = write_calibration(tmp_path / f"cams{ext}", calib)
    back = read_calibration(p)
    assert back.up == "+z" and [c.name for c in back] == [c.name for c in calib]
    for a, b in zip(calib, back):
        assert a.image_size == b.image_size
        for key in ("K", "R", "t"):
            assert np.allclose(getattr(a, key), getattr(b, key), atol=1e-9), key
        assert np.allclose(a.dist, b.dist)
    assert back[1].rms_px == pytest.approx(0.25)
    X = np.array([[0.2, -0.1, 1.3]])
    assert np.allclose(calib[2].project(X), back[2].project(X), atol=1e-6)


def test_opencv_sample_names_and_a_rotation_matrix_are_accepted(tmp_path):
    cam = ring_rig(2)[0]
    doc = {"up": "+y", "cameras": [{"camera_matrix": cam.K.tolist(),
                                    "distortion_coefficients": cam.dist.tolist(),
                                    "R": cam.R.tolist(), "T": cam.t.tolist(),
                                    "image_width": 320, "image_height": 240}]}
    (tmp_path / "c.json").write_text(json.dumps(doc))
    c = read_calibration(tmp_path / "c.json")
    assert c.up == "+y" and np.allclose(c[0].R, cam.R) and c[0].image_size == (320, 240)
    assert np.allclose(c.to_yup, np.eye(3))


@pytest.mark.parametrize("text, needle", [
    ("{not json", "not valid JSON"),
    ('{"cameras": []}', "no 'cameras'"),
    ('{"cameras": [{"K": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "tvec": [0, 0, 0]}]}', "rvec"),
    ('{"cameras": [{"K": [1, 2], "rvec": [0, 0, 0], "tvec": [0, 0, 0]}]}', "'K'"),
    ('{"up": "north", "cameras": [{"K": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "rvec": [0, 0, 0],'
     ' "tvec": [0, 0, 0], "image_size": [4, 4]}]}', "'up'"),
])
def test_a_malformed_calibration_is_one_error_naming_the_file(tmp_path, text, needle):
    (tmp_path / "bad.json").write_text(text)
    with pytest.raises(LivedanceError) as e:
        read_calibration(tmp_path / "bad.json")
    assert "bad.json" in str(e.value) and needle in str(e.value)
    (tmp_path / "bad.yaml").write_text("cameras: [ {K: 1\n")
    with pytest.raises(LivedanceError, match="bad.yaml"):
        read_calibration(tmp_path / "bad.yaml")


def _board_scene(n_per_camera=8, seed=3):
    """Three cameras around a board: frame 0 lies face up at the origin (the world frame); then
    the board is held close to each camera in turn, tilted, towards the corners of its view.
    Returns (truth Calibration, per-frame per-camera images, board pose at frame 0)."""
    cams = []
    for i in range(3):
        a = 2 * np.pi * i / 3 + 0.4
        eye = (1.5 * np.cos(a), 1.5 * np.sin(a), 1.1)
        cams.append(look_at_camera(f"cam{i}", eye, (0, 0, 0.15), (640, 480), 520.0))
    calib = Calibration(cams, "+z")
    rng = np.random.default_rng(seed)
    flat = rotation([1, 0, 0], np.pi)                 # board Z (into it) points down
    centre = np.array([COLS * SQUARE / 2, ROWS * SQUARE / 2, 0.0])
    poses = [(flat, -flat @ centre)]
    for k in range(n_per_camera):
        for cam in cams:
            d = rng.uniform(0.75, 1.1)
            sx, sy = (k % 3 - 1) * 0.5, ((k // 3) % 2 - 0.5) * 0.6
            c = np.array([sx * d * 0.45, sy * d * 0.45, d])
            R_cb = (rotation([1, 0, 0], rng.uniform(-0.6, 0.6))
                    @ rotation([0, 1, 0], rng.uniform(-0.6, 0.6))
                    @ rotation([0, 0, 1], rng.uniform(-0.3, 0.3)))
            t_cb = c - R_cb @ centre
            poses.append((cam.R.T @ R_cb, cam.R.T @ (t_cb - cam.t)))
    images = [[board_view(c, R, t, COLS, ROWS, SQUARE) for c in cams] for R, t in poses]
    return calib, images, poses[0]


def _detections(images):
    import cv2

    board = Board("checkerboard", COLS, ROWS, SQUARE)
    det = [{} for _ in images[0]]
    for k, row in enumerate(images):
        for v, img in enumerate(row):
            if img is not None:
                d = board.detect(cv2.cvtColor(img, cv2.COLOR_BGR2GRAY))
                if d is not None:
                    det[v][k] = d
    return det


def _check_against_truth(calib, truth, pose0, max_px=2.0, max_centre_m=0.02):
    """Focal lengths within 2.5 %, camera centres within ``max_centre_m`` and points of the
    capture volume projected within ``max_px`` of where the true cameras put them."""
    R_wb, t_wb = pose0
    rng = np.random.default_rng(0)
    Xw = rng.uniform([-0.6, -0.6, 0.0], [0.6, 0.6, 1.2], (200, 3))   # true world, Z up
    Xb = (Xw - t_wb) @ R_wb                                           # the same in the board frame
    for c, tc in zip(calib, truth):
        assert np.allclose(c.K[[0, 1], [0, 1]], tc.K[[0, 1], [0, 1]], rtol=0.025), (c.K, tc.K)
        assert np.linalg.norm(R_wb @ c.centre + t_wb - tc.centre) < max_centre_m
        uv, uv_true = c.project(Xb), tc.project(Xw)
        ok = np.all((uv_true > 0) & (uv_true < (640, 480)), axis=1)
        assert np.percentile(np.linalg.norm(uv - uv_true, axis=1)[ok], 95) < max_px


def test_cameras_calibrated_from_synthetic_checkerboard_views_match_the_truth():
    truth, images, pose0 = _board_scene()
    det = _detections(images)
    assert all(0 in d and len(d) >= 4 for d in det)
    calib, rep = calibrate_views(det, [c.image_size for c in truth], up="-z")
    assert rep.origin_frame == 0 and calib.up == "-z"
    assert max(rep.intrinsic_rms_px) < 0.5 and max(rep.extrinsic_rms_px) < 0.5
    _check_against_truth(calib, truth, pose0)
    # the world is the board lying face up: its -Z is the truth's +Z (up)
    assert np.allclose(pose0[0] @ np.array([0, 0, -1.0]), [0, 0, 1], atol=1e-9)


def test_a_checkerboard_that_looks_the_same_turned_round_is_refused():
    with pytest.raises(LivedanceError, match="half"):
        Board("checkerboard", 7, 5, 0.03)


def test_calibration_without_a_common_board_frame_is_an_error():
    truth, images, _ = _board_scene(3)
    det = _detections(images)
    det[0].pop(0)
    det[1] = {k: v for k, v in det[1].items() if k not in det[0]}
    with pytest.raises(LivedanceError, match="no frame in which every camera"):
        calibrate_views(det, [c.image_size for c in truth], where=["a.mp4", "b.mp4", "c.mp4"])


def test_capture_calibrate_cli_writes_a_calibration_from_board_videos(tmp_path):
    truth, images, pose0 = _board_scene(4)
    paths = []
    for v in range(3):
        frames = [row[v] if row[v] is not None else np.full((480, 640, 3), 128, np.uint8)
                  for row in images]
        p = tmp_path / f"board{v}.mp4"
        write_bgr_video(p, frames, fps=10, crf=8)
        paths.append(str(p))
    out = tmp_path / "cams.yaml"
    cmd = [sys.executable, "-m", "livedance", "capture", "calibrate", *paths, "--cols", str(COLS),
           "--rows", str(ROWS), "--square", str(SQUARE * 1000), "--every", "1", "-o", str(out)]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "reprojection error" in r.stdout
    calib = read_calibration(out)
    _check_against_truth(calib, truth, pose0, max_px=3.0, max_centre_m=0.03)
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and "already exists" in r.stderr


def test_a_charuco_board_is_found_and_its_corners_numbered():
    import cv2

    board = Board("charuco", 6, 4, 0.05, 0.036, "DICT_4X4_50")
    img = board.charuco().generateImage((6 * 90 + 40, 4 * 90 + 40), marginSize=20)
    cam = look_at_camera("c", (0.1, -0.3, -0.9), (0.15, 0.1, 0.0), (640, 480), 600.0)
    # the board image's pixels -> board metres: 90 px per 0.05 m square, after the margin
    s, o = 0.05 / 90, 20 - 0.5
    A = np.array([[s, 0, -o * s], [0, s, -o * s], [0, 0, 1]])
    H = cam.K @ np.column_stack([cam.R[:, 0], cam.R[:, 1], cam.t]) @ A
    view = cv2.warpPerspective(img, H, (640, 480), borderValue=255)
    found = board.detect(view)
    assert found is not None
    obj, pts = found
    assert len(obj) >= 10
    proj = cam.project(obj.astype(float))
    assert np.median(np.linalg.norm(proj - pts, axis=1)) < 0.5
