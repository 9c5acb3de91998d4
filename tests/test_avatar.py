"""Avatar renderer: headless images where the projection says, determinism, window mode."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
from conftest import run_in_display

from livedance.errors import LivedanceError
from livedance.sinks import testfigure as tf

avatar = pytest.importorskip("livedance.sinks.render")
ROOT = Path(__file__).resolve().parents[1]


def _renderer(size=(320, 240), **kw):
    try:
        return avatar.AvatarRenderer(tf.PARENTS, tf.NAMES, size=size, **kw)
    except LivedanceError as exc:  # no EGL/Mesa on this machine
        pytest.skip(str(exc))


@pytest.fixture(scope="module")
def rnd():
    r = _renderer()
    yield r
    r.release()


def _srgb(c):
    return np.round(np.sqrt(np.asarray(c) ** 2) * 255)


def test_classify_joint_names():
    cats, sides = avatar.classify_joints(tf.NAMES, tf.PARENTS)
    d = dict(zip(tf.NAMES, zip(cats, sides, strict=False), strict=False))
    assert d["l_knee"] == ("knee", 1) and d["r_knee"] == ("knee", -1)
    assert d["head"][0] == "head" and d["head_end"][0] == "head_end"
    assert d["l_hand"][0] == "hand_end" and d["r_wrist"] == ("wrist", -1)
    assert d["hips"] == ("pelvis", 0)
    cmu = ["Hips", "LeftUpLeg", "LeftLeg", "LeftFoot", "LeftToeBase", "Spine", "Neck", "Head",
           "LeftShoulder", "LeftArm", "LeftForeArm", "LeftHand", "RightUpLeg"]
    par = [-1, 0, 1, 2, 3, 0, 5, 6, 5, 8, 9, 10, 0]
    c2, s2 = avatar.classify_joints(cmu, par)
    assert c2[1:5] == ["hip", "knee", "ankle", "toe"] and s2[1] == 1 and s2[12] == -1
    assert c2[8:12] == ["clavicle", "shoulder", "elbow", "wrist"]


def test_capsule_mesh_is_closed_and_outward():
    v, idx = avatar.capsule_mesh(12, 4)
    tri = v[idx.reshape(-1, 3), :3]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    centre = tri.mean(1)
    band = np.ptp(v[idx.reshape(-1, 3), 3], axis=1) > 0  # the cylinder: flat in the unit mesh
    assert band.sum() == 2 * 12
    assert np.all(np.einsum("ij,ij->i", n, centre)[~band] > 0)  # counter-clockwise from outside
    # stretched into a capsule (ends 2 apart), the band faces outwards too
    tri_s = tri + v[idx.reshape(-1, 3), 3][..., None] * np.array([0, 2.0, 0])
    n_s = np.cross(tri_s[:, 1] - tri_s[:, 0], tri_s[:, 2] - tri_s[:, 0])
    c_s = tri_s.mean(1) - [0, 1.0, 0]
    assert np.all(np.einsum("ij,ij->i", n_s, c_s) > 0)


def test_render_shape_and_figure_where_projected(rnd):
    P = tf.pose(0.3)
    img = rnd.render(P, dt=0.0).copy()
    assert img.shape == (240, 320, 3) and img.dtype == np.uint8
    # head above the feet in the image, both inside the frame
    head = rnd.project(P[[tf.NAMES.index("head_end")]])[0]
    feet = rnd.project(P[[tf.NAMES.index("l_ankle"), tf.NAMES.index("r_ankle")]])
    assert head[1] < feet[:, 1].min() - 60
    assert 0 < head[0] < 320 and 0 < head[1] < 240 and np.all(feet[:, 1] < 240)
    # the shirt (saturated blue) is on the chest, between head and feet, and nowhere far off
    c = img.astype(int)
    blue = (c[..., 2] - c[..., 0] > 60) & (c[..., 2] > 120)
    ys, xs = np.nonzero(blue)
    assert blue.sum() > 150
    chest = rnd.project(P[[tf.NAMES.index("chest")]])[0]
    assert abs(np.median(xs) - chest[0]) < 25 and abs(np.median(ys) - chest[1]) < 25
    # skin colour around the projected head centre
    hc = rnd.project(P[[tf.NAMES.index("head")]] + [[0, 0.1, 0]])[0].astype(int)
    patch = c[hc[1] - 3:hc[1] + 4, hc[0] - 3:hc[0] + 4].reshape(-1, 3).mean(0)
    assert patch[0] > patch[2] + 25 and patch[0] > 150  # warm skin, not sky or floor
    # the floor (light neutral checker) fills the bottom rows, the sky the top
    bottom = c[-20:].reshape(-1, 3)
    assert np.mean(np.abs(bottom[:, 0] - bottom[:, 2])) < 40 and bottom.mean() > 120
    top = c[:10].reshape(-1, 3).mean(0)
    assert top[2] >= top[0]  # bluish-grey sky


def test_deterministic_and_pose_dependent():
    r1, r2 = _renderer(), _renderer()
    try:
        a = [r1.render(tf.pose(t), dt=1 / 60).copy() for t in (0.0, 0.02, 0.04)]
        b = [r2.render(tf.pose(t), dt=1 / 60).copy() for t in (0.0, 0.02, 0.04)]
        for x, y in zip(a, b, strict=False):
            np.testing.assert_array_equal(x, y)
        r1.reset()
        other = r1.render(tf.pose(0.6), dt=0.0)
        diff = np.abs(other.astype(int) - a[0].astype(int)).sum(-1) > 30
        assert diff.sum() > 500
    finally:
        r1.release()
        r2.release()


def test_caption_changes_corner_only(rnd):
    P = tf.pose(0.1)
    rnd.reset()
    plain = rnd.render(P, dt=0.0).copy()
    rnd.reset()
    cap = rnd.render(P, caption="figure 2  beat 3", dt=0.0).copy()
    d = np.abs(cap.astype(int) - plain.astype(int)).sum(-1) > 0
    ys, xs = np.nonzero(d)
    assert d.sum() > 100 and ys.max() < 240 * 0.3 and xs.max() < 320 * 0.8


def test_unnamed_skeleton_and_antialiasing_modes():
    for style in (avatar.AvatarStyle(aa="none"), avatar.AvatarStyle(aa="ssaa"),
                  avatar.AvatarStyle(aa="msaa", samples=2), avatar.AvatarStyle(aa="msaa")):
        try:
            r = avatar.AvatarRenderer(tf.PARENTS, None, size=(160, 120), style=style)
        except LivedanceError as exc:
            pytest.skip(str(exc))
        img = r.render(tf.pose(0.2))
        # without names: uniform capsules in skin colour, still a figure on a floor
        c = img.astype(int)
        skin = (c[..., 0] - c[..., 2] > 40) & (c[..., 0] > 150)
        assert skin.sum() > 40
        r.release()


def test_bad_inputs(rnd):
    with pytest.raises(LivedanceError, match="expected"):
        rnd.render(np.zeros((3, 3)))
    with pytest.raises(LivedanceError, match="NaN"):
        rnd.render(np.full((len(tf.PARENTS), 3), np.nan))
    with pytest.raises(LivedanceError, match="names"):
        avatar.AvatarRenderer(tf.PARENTS, ["a"], size=(64, 64))
    with pytest.raises(LivedanceError, match="root"):
        avatar.AvatarRenderer([0, 0], size=(64, 64))
    with pytest.raises(LivedanceError, match="metres"):
        r = _renderer(size=(64, 64))
        try:
            r.render(tf.pose(0.0) * 1000.0)   # millimetres
        finally:
            r.release()


def test_save_png_atomic_and_refuses_overwrite(rnd, tmp_path):
    rnd.render(tf.pose(0.0))
    out = rnd.save_png(tmp_path / "f.png")
    assert out.stat().st_size > 1000
    with pytest.raises(LivedanceError, match="exists"):
        rnd.save_png(tmp_path / "f.png")
    with pytest.raises(LivedanceError, match="does not exist"):
        rnd.save_png(tmp_path / "nope" / "f.png")


def test_render_sequence_follows_the_dancer():
    r = _renderer(size=(160, 120))
    try:
        P = tf.poses(30, fps=30.0)
        P[:, :, 0] += np.linspace(0, 3, 30)[:, None]  # walk 3 m to the side
        targets = []
        for _ in r.render_sequence(P, fps=30.0):
            targets.append(r.camera.target.copy())
        xs = np.array(targets)[:, 0]
        assert np.all(np.diff(xs) > -1e-9) and 0.5 < xs[-1] < 3.0  # smooth, lagging
    finally:
        r.release()


_WINDOW_SCRIPT = r"""
import json, os, sys
import numpy as np
import pygame
from livedance.sinks import render as avatar, testfigure as tf
out = sys.argv[1]
win = avatar.AvatarWindow(tf.PARENTS, tf.NAMES, size=(320, 240), capture_dir=out)
win.run(lambda t: tf.pose(t), fps=60, max_frames=5)
pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_c, mod=0, unicode="c",
                                     scancode=0))
az = win.renderer.camera.azimuth
pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_LEFT, mod=0, unicode="",
                                     scancode=0))
win.poll()
print(json.dumps({"captured": [str(p) for p in win.captured], "shown": win.shown,
                  "fps": win.fps, "orbit": win.renderer.camera.azimuth - az}))
win.close()
"""


def test_window_opens_and_captures(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(ROOT), PYGAME_HIDE_SUPPORT_PROMPT="1")
    res = run_in_display(_WINDOW_SCRIPT, [str(tmp_path)], env)
    assert res.returncode == 0, res.stderr
    info = json.loads(res.stdout.strip().splitlines()[-1])
    assert info["shown"] == 5 and info["orbit"] == -10
    assert len(info["captured"]) == 1
    import cv2

    img = cv2.imread(info["captured"][0])
    assert img.shape == (240, 320, 3)
    c = img[..., ::-1].astype(int)
    blue = (c[..., 2] - c[..., 0] > 60) & (c[..., 2] > 120)
    assert blue.sum() > 100  # the figure's shirt is on screen, the right way up:
    ys = np.nonzero(blue)[0]
    assert ys.mean() < 240 * 0.75


def test_antialiasing_modes_agree_away_from_edges():
    """The MSAA/SSAA figure box lands exactly where the plain render puts the figure."""
    imgs = {}
    for aa in ("none", "edge", "msaa", "ssaa"):
        r = _renderer(size=(320, 240), style=avatar.AvatarStyle(aa=aa))
        imgs[aa] = r.render(tf.pose(0.5), dt=0.0).astype(int)
        r.release()
    for aa in ("edge", "msaa", "ssaa"):
        d = np.abs(imgs[aa] - imgs["none"]).max(-1)
        assert (d > 40).mean() < 0.01, aa   # only silhouette pixels differ
        assert (d > 0).sum() > 20, aa       # ... and they do


def test_camera_starts_in_front_of_the_dancer_whatever_its_heading():
    P = tf.pose(0.0)
    c, s_ = np.cos(np.pi / 2), np.sin(np.pi / 2)
    R = np.array([[c, 0, s_], [0, 1, 0], [-s_, 0, c]])    # the dancer now faces +X
    shirts = []
    for pose in (P, P @ R.T):
        r = _renderer()
        img = r.render(pose, dt=0.0).astype(int)
        blue = (img[..., 2] - img[..., 0] > 60) & (img[..., 2] > 120)
        ys, xs = np.nonzero(blue)
        shirts.append((blue.sum(), xs.mean(), ys.mean()))
        r.release()
    (n0, x0, y0), (n1, x1, y1) = shirts
    assert abs(n1 - n0) < 0.1 * n0 and abs(x1 - x0) < 3 and abs(y1 - y0) < 3
