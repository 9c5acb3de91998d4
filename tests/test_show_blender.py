"""A streamed BVH take imports in Blender (Debian's blender, headless): bone count, frame count
and a joint's height.  Debian's Blender 3.4 BVH importer opens files with mode 'rU', which
Python 3.11 removed: the script wraps ``open`` for it."""

from __future__ import annotations

import json
import shutil
import subprocess
import textwrap

import numpy as np
import pytest

from livedance.frames import MotionSource
from livedance.motion.skeleton import canonical_skeleton
from livedance.motion.synthesize import Motion
from livedance.sinks.bvhstream import BvhRecorder
from livedance.sinks.player import Player, WallClock

SCRIPT = textwrap.dedent("""
    import builtins, json, sys
    import bpy

    _open = builtins.open
    def _open_rU(file, mode="r", *a, **k):  # Blender 3.4's importer asks for 'rU'
        return _open(file, mode.replace("U", ""), *a, **k)
    builtins.open = _open_rU

    bvh, out, joint = sys.argv[sys.argv.index("--") + 1:]
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.import_anim.bvh(filepath=bvh, global_scale=1.0, frame_start=1,
                            use_fps_scale=False, update_scene_fps=True, update_scene_duration=True,
                            rotate_mode="NATIVE", axis_forward="-Z", axis_up="Y")
    arm = next(o for o in bpy.context.scene.objects if o.type == "ARMATURE")
    act = arm.animation_data.action
    f0, f1 = (int(round(x)) for x in act.frame_range)
    scene = bpy.context.scene
    heights = {}
    for f in (f0, (f0 + f1) // 2, f1):
        scene.frame_set(f)
        pb = arm.pose.bones[joint]
        heights[f] = (arm.matrix_world @ pb.head).z
    json.dump({"bones": len(arm.data.bones), "names": [b.name for b in arm.data.bones],
               "frame_start": f0, "frame_end": f1, "fps": scene.render.fps,
               "heights": heights}, open(out, "w"))
""")


@pytest.mark.slow
def test_a_streamed_bvh_take_imports_in_blender_with_its_bones_frames_and_heights(tmp_path):
    blender = shutil.which("blender")
    if blender is None:
        pytest.skip("blender not installed (apt-get install blender)")
    sk = canonical_skeleton()
    n, fps = 90, 30.0
    t = np.arange(n) / fps
    a = sk.zero_pose(n)
    a[:, 1] += 0.15 * np.sin(2 * np.pi * 0.5 * t)  # the hips bob up and down
    a[:, 3:] += 0.3 * np.sin(2 * np.pi * 0.7 * t[:, None] + np.arange(sk.n_dof - 3))
    m = Motion(a, fps, 0.0, np.array(["C-1"] * n), t / 0.5, np.array([]))
    src = MotionSource(m, sk, np.arange(0.0, 4.0, 0.5), np.arange(8) % 4 + 1, "C", 4)
    take = tmp_path / "take.bvh"
    Player(src, [BvhRecorder(take, sk, fps)], WallClock(0.0)).run()
    (tmp_path / "check.py").write_text(SCRIPT)
    out = tmp_path / "blender.json"
    joint = "Head"
    r = subprocess.run([blender, "-b", "--factory-startup", "--python", str(tmp_path / "check.py"),
                        "--", str(take), str(out), joint], capture_output=True, text=True,
                       timeout=300)
    assert out.exists(), (r.stdout[-2000:], r.stderr[-2000:])
    got = json.loads(out.read_text())
    # a bone per joint with channels (an end site only gives its parent's tail)
    joints = [sk.names[j] for j in sk.rot_joints]
    assert got["bones"] == len(joints) == 19 and set(got["names"]) == set(joints)
    assert got["frame_end"] - got["frame_start"] + 1 == n
    assert got["fps"] == int(fps)
    # the joint's height (Blender's Z = BVH's Y) equals livedance's forward kinematics
    pos = sk.fk(a)
    j = sk.names.index(joint)
    for f, z in got["heights"].items():
        assert z == pytest.approx(pos[int(f) - got["frame_start"], j, 1], abs=2e-3), f
