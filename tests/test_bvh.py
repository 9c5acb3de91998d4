"""BVH export/import: round trip, hierarchy/axes/frame rate, malformed files."""

from __future__ import annotations

import numpy as np
import pytest
from _synth import synth_angles, synth_skeleton

from livedance.errors import LivedanceError
from livedance.motion.bvh import bvh_text, read_bvh, write_bvh


def test_roundtrip(tmp_path):
    sk = synth_skeleton()
    a = synth_angles(sk, n=120)
    f = tmp_path / "take.bvh"
    write_bvh(f, sk, a, 80.0)
    b = read_bvh(f, like=sk)
    assert b.fps == pytest.approx(80.0)
    assert b.skeleton.names == sk.names
    assert list(b.skeleton.parents) == list(sk.parents) and b.skeleton.orders == sk.orders
    assert np.abs(b.skeleton.offsets - sk.offsets).max() < 1e-6
    assert np.abs(b.angles[:, 3:] - a[:, 3:]).max() < 1e-4       # rad
    assert np.abs(b.angles[:, :3] - a[:, :3]).max() < 1e-6       # m
    assert np.abs(b.skeleton.fk(b.angles) - sk.fk(a)).max() < 1e-4
    # centimetres for MotionBuilder: same motion once read back in cm
    g = tmp_path / "take_cm.bvh"
    write_bvh(g, sk, a, 80.0, units="cm")
    c = read_bvh(g, units="cm", like=sk)
    assert np.abs(c.skeleton.fk(c.angles) - sk.fk(a)).max() < 1e-4
    # without `like`, end sites get generic names
    assert read_bvh(f).skeleton.names[4] == "LeftFoot_End"


def test_text_layout():
    sk = synth_skeleton()
    a = sk.zero_pose(2)
    txt = bvh_text(sk, a, 25.0)
    lines = txt.splitlines()
    assert lines[0] == "HIERARCHY" and lines[1] == "ROOT Hips"
    assert "CHANNELS 6 Xposition Yposition Zposition Yrotation Xrotation Zrotation" in txt
    assert txt.count("End Site") == 5 and txt.count("JOINT") == 18
    assert "Frames: 2" in txt and "Frame Time: 0.04000000" in txt
    # Y up: the root stands at hip height
    first = [float(v) for v in lines[-2].split()]
    assert first[1] > 0.8 and len(first) == sk.n_dof
    with pytest.raises(ValueError):
        bvh_text(sk, np.full((1, sk.n_dof), np.nan), 25.0)


GOOD = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Chest
  {
    OFFSET 0 1 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 1 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.033333
0 1 0 10 0 0 0 0 0
0 1 0 20 0 0 0 45 0
"""


def test_read_foreign_order(tmp_path):
    f = tmp_path / "a.bvh"
    f.write_text(GOOD)
    b = read_bvh(f)
    assert b.skeleton.names == ["Hips", "Chest", "Chest_End"]
    assert b.skeleton.orders == ["ZXY", "ZXY", ""]
    assert b.fps == pytest.approx(30.0, rel=1e-4)
    assert np.allclose(np.degrees(b.angles[1, 3:6]), [20, 0, 0])
    assert np.allclose(np.degrees(b.angles[1, 6:9]), [0, 45, 0])
    pos = b.skeleton.fk(b.angles)
    # 45 degrees about the chest's X axis tips the end site towards +Z... rotated by the root's Z
    assert pos.shape == (2, 3, 3) and np.isclose(pos[0, 2, 1] - pos[0, 0, 1], 2 * np.cos(
        np.radians(10)))


@pytest.mark.parametrize("mutate, message", [
    (lambda s: s.replace("HIERARCHY\n", ""), "no HIERARCHY"),
    (lambda s: s.replace("  }\n}\nMOTION", "  }\nMOTION"), "missing '}'"),
    (lambda s: s.replace("CHANNELS 3 Zrotation", "CHANNELS 4 Zrotation"), "says 4"),
    (lambda s: s.replace("0 1 0 20 0 0 0 45 0\n", ""), "truncated"),
    (lambda s: s.replace("0 1 0 20 0 0 0 45 0", "0 1 0 20 0 0 0 x 0"), "non-numeric"),
    (lambda s: s.replace("0 1 0 20 0 0 0 45 0", "0 1 0 20 0 0 0 nan 0"), "NaN"),
    (lambda s: s.replace("0 1 0 20 0 0 0 45 0", "0 1 0 20 0 0 0 45"), "9 values"),
    (lambda s: s.replace("CHANNELS 3 Zrotation Xrotation Yrotation",
                         "CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"),
     "position channels"),
    (lambda s: s.replace("OFFSET 0 1 0\n    CHANNELS", "OFFSET 0 1\n    CHANNELS"), "OFFSET"),
    (lambda s: s.split("MOTION")[0], "no MOTION"),
    (lambda s: s.replace("Frame Time: 0.033333", "Frame Time: 0"), "not positive"),
])
def test_malformed(tmp_path, mutate, message):
    f = tmp_path / "bad.bvh"
    f.write_text(mutate(GOOD))
    with pytest.raises(LivedanceError, match=message) as e:
        read_bvh(f)
    assert str(f) in str(e.value) and "\n" not in str(e.value)


def test_write_is_atomic_and_checked(tmp_path):
    sk = synth_skeleton()
    f = tmp_path / "keep.bvh"
    f.write_text("precious")
    with pytest.raises(ValueError):
        write_bvh(f, sk, np.zeros((3, 5)), 80.0)
    assert f.read_text() == "precious"
