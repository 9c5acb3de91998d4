"""Skeleton, marker solver, features and C3D reading: synthetic always, real capture if shared."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from _synth import synth_angles, synth_markers, synth_skeleton

from livedance.data.c3d import MarkerData, MocapWarning, read_c3d, write_c3d
from livedance.errors import LivedanceError
from livedance.motion.features import (
    delta,
    displacement_features,
    euler_features,
    from_model,
    joint_displacements,
    to_model,
)
from livedance.motion.mocap import REQUIRED, solve
from livedance.motion.rotations import (
    continuous_euler,
    euler_matrices,
    euler_to_matrix,
    matrix_to_6d,
    matrix_to_expmap,
    sixd_to_matrix,
)
from livedance.motion.skeleton import Skeleton, canonical_skeleton


@pytest.fixture(scope="module")
def synth():
    sk = synth_skeleton()
    a = synth_angles(sk)
    labels, xyz = synth_markers(sk, a)
    return sk, a, labels, xyz


def test_skeleton_structure():
    sk = canonical_skeleton()
    assert sk.n_joints == 24 and len(sk.rot_joints) == 19 and sk.n_dof == 60
    assert len(sk.channel_names()) == sk.n_dof
    assert all(sk.parents[j] < j for j in range(1, sk.n_joints))
    assert 1.5 < sk.height() < 1.9
    pos = sk.fk(sk.zero_pose(3))
    assert pos.shape == (3, 24, 3)
    assert pos[0, :, 1].min() == pytest.approx(0.0, abs=1e-9)   # feet on the floor
    assert pos[0, sk.index("HeadTop"), 1] > pos[0, sk.index("Hips"), 1]
    assert pos[0, sk.index("LeftHand"), 0] > 0 > pos[0, sk.index("RightHand"), 0]  # left is +X
    m = sk.mirror_index()
    assert sk.names[m[sk.index("LeftArm")]] == "RightArm" and m[0] == 0
    with pytest.raises(ValueError):
        sk.fk(np.zeros((2, 10)))


def test_continuous_euler_full_turns():
    # a root spinning 3 turns about Y plus wobble: the Euler channel must follow without 2pi jumps
    n = 400
    t = np.linspace(0, 1, n)
    yaw = 6 * np.pi * t
    e = np.stack([yaw, 0.3 * np.sin(9 * t), 0.2 * np.cos(7 * t)], axis=1)
    m = euler_to_matrix(e, "YXZ")
    back = continuous_euler(m, "YXZ")
    assert np.abs(np.diff(back, axis=0)).max() < 0.1
    assert np.allclose(back, e, atol=1e-9)
    # through gimbal lock: middle angle sweeping past 90 degrees stays continuous
    e2 = np.stack([0.2 * t, np.linspace(0.5, 2.6, n), 0.1 * t], axis=1)
    b2 = continuous_euler(euler_to_matrix(e2, "XZY"), "XZY")
    assert np.abs(np.diff(b2, axis=0)).max() < 0.2
    assert np.allclose(euler_to_matrix(b2, "XZY"), euler_to_matrix(e2, "XZY"), atol=1e-9)


def test_euler_matrices_equal_one_order_at_a_time():
    # every order mixed, any leading shape: the same matrices as euler_to_matrix per joint
    rng = np.random.default_rng(7)
    orders = ["XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX", "XZY", "yxz"]
    for shape in [(), (1,), (2,), (5, 3)]:
        a = rng.uniform(-4, 4, shape + (len(orders), 3))
        ref = np.stack([euler_to_matrix(a[..., k, :], o) for k, o in enumerate(orders)], -3)
        got = euler_matrices(a, orders)
        assert got.shape == shape + (len(orders), 3, 3)
        assert np.array_equal(got, ref)
    with pytest.raises(ValueError):
        euler_matrices(np.zeros((2, 3, 3)), ["XYZ", "XZY"])


def _fk_joint_by_joint(sk, a, joints):
    """World positions of ``joints``, one joint at a time (the straightforward form)."""
    kof = {int(j): k for k, j in enumerate(sk.rot_joints)}
    world, pos = {}, {}
    for j in range(sk.n_joints):
        p = int(sk.parents[j])
        R = euler_to_matrix(a[:, 3 + 3 * kof[j]:6 + 3 * kof[j]], sk.orders[j]) \
            if j in kof else None
        if p < 0:
            world[j], pos[j] = R, a[:, :3]
            continue
        pos[j] = pos[p] + world[p] @ sk.offsets[j]
        world[j] = world[p] @ R if R is not None else world[p]
    return np.stack([pos[j] for j in joints], axis=1)


def test_fk_joints_equal_fk_and_the_joint_by_joint_form():
    rng = np.random.default_rng(3)
    sk = canonical_skeleton()
    # a chain with a joint that does not rotate but has a child, and branches of uneven depth
    odd = Skeleton(["r", "a", "b", "c", "d", "e"], np.array([-1, 0, 1, 2, 0, 4]),
                   rng.normal(0, 0.3, (6, 3)), ["ZXY", "XZY", "", "YZX", "XYZ", ""])
    for skel, sets in [(sk, [[3, 4, 7, 8], [4], [17, 3, 22], list(range(24))]),
                       (odd, [[3], [2, 5], [5, 3, 1]])]:
        for n in (1, 2, 9):
            a = rng.uniform(-2, 2, (n, skel.n_dof))
            full = skel.fk(a)
            for js in sets:
                got = skel.fk_joints(a, js)
                assert got.shape == (n, len(js), 3)
                assert np.array_equal(got, _fk_joint_by_joint(skel, a, js))
                assert np.allclose(got, full[:, js], atol=1e-12)


def test_rotation_representations():
    rng = np.random.default_rng(1)
    m = euler_to_matrix(rng.uniform(-1, 1, (50, 3)), "ZXY")
    assert np.allclose(sixd_to_matrix(matrix_to_6d(m)), m, atol=1e-12)
    r = matrix_to_expmap(m, axis=None)
    assert np.all(np.linalg.norm(r, axis=-1) <= np.pi + 1e-9)


def test_solver_on_synthetic_markers(synth):
    sk, a, labels, xyz = synth
    s = solve(MarkerData(labels, xyz, 80.0))
    assert s.rms_error < 0.002                       # FK reproduces the joint centres
    truth = sk.fk(a)
    assert np.abs(s.targets - truth).max() < 0.005  # and the joint centres are the true ones
    assert np.abs(np.diff(s.angles[:, 3:], axis=0)).max() < 0.1  # continuous, 1.5 root turns
    ch = sk.channel_names()
    for c in ("LeftForeArm.Xrotation", "RightForeArm.Xrotation", "LeftLeg.Xrotation",
              "RightLeg.Xrotation", "Hips.Yrotation", "LeftHand.Xrotation"):
        k = ch.index(c)
        assert np.abs(s.angles[:, k] - a[:, k]).max() < 0.03, c
    assert s.angles[-1, ch.index("Hips.Yrotation")] == pytest.approx(3 * np.pi, abs=1e-6)
    lens = s.skeleton.bone_lengths()
    assert np.allclose(lens[sk.index("LeftForeArm")], 0.29, atol=0.002)


def test_solver_fills_missing_fin(synth):
    sk, a, labels, xyz = synth
    keep = [i for i, lab in enumerate(labels) if lab != "RFIN"]
    m = MarkerData([labels[i] for i in keep], xyz[:, keep], 80.0)
    with pytest.warns(MocapWarning, match="RFIN missing"):
        s = solve(m)
    assert np.isfinite(s.angles).all()


def test_solver_missing_required_marker(synth):
    sk, a, labels, xyz = synth
    keep = [i for i, lab in enumerate(labels) if lab != "LKNE"]
    with pytest.raises(LivedanceError, match="LKNE"):
        solve(MarkerData([labels[i] for i in keep], xyz[:, keep], 80.0))


def test_c3d_roundtrip_gaps_and_errors(synth, tmp_path):
    sk, a, labels, xyz = synth
    f = tmp_path / "take.c3d"
    x = xyz.copy()
    x[40:46, labels.index("LWRA")] = np.nan          # a gap: repaired with a warning
    pre = ["subj:" + lab for lab in labels]
    write_c3d(f, pre, x, 80.0)
    with pytest.warns(MocapWarning, match=r"LWRA \(6 frames\)"):
        m = read_c3d(f, required=REQUIRED)
    assert m.labels == labels and m.subject == "subj" and m.fps == 80.0
    assert np.abs(m.xyz - xyz).max() < 0.005           # mm storage, interpolated gap
    s = solve(m)
    assert s.rms_error < 0.003
    # a marker with no data at all is dropped; required -> error naming it
    y = xyz.copy()
    y[:, labels.index("LKNE")] = np.nan
    g = tmp_path / "noknee.c3d"
    write_c3d(g, labels, y, 80.0)
    with pytest.raises(LivedanceError, match="LKNE"):
        read_c3d(g, required=REQUIRED)
    # garbage, truncated, empty
    bad = tmp_path / "junk.c3d"
    bad.write_bytes(b"\x00\x01not a c3d file" * 50)
    with pytest.raises(LivedanceError, match="not a readable C3D"):
        read_c3d(bad)
    tr = tmp_path / "trunc.c3d"
    tr.write_bytes(f.read_bytes()[: len(f.read_bytes()) // 2])
    with pytest.raises(LivedanceError, match="truncated|not a readable"):
        read_c3d(tr)
    (tmp_path / "empty.c3d").write_bytes(b"")
    with pytest.raises(LivedanceError, match="empty"):
        read_c3d(tmp_path / "empty.c3d")


def test_spike_removed(synth, tmp_path):
    sk, a, labels, xyz = synth
    x = xyz.copy()
    x[100, labels.index("RTOE")] += [0.0, 0.2, 0.0]
    f = tmp_path / "spike.c3d"
    write_c3d(f, labels, x, 80.0)
    with pytest.warns(MocapWarning, match="spike.*RTOE"):
        m = read_c3d(f)
    assert np.abs(m.get("RTOE")[100] - xyz[100, labels.index("RTOE")]).max() < 0.003


def test_features(synth):
    sk, a, labels, xyz = synth
    lin = np.outer(np.arange(10.0), [1.0, -2.0])
    assert np.allclose(delta(lin)[1:-1], [1.0, -2.0])
    pos = sk.fk(a)
    f = joint_displacements(pos, sk.names)
    assert f.shape == (len(a), 72) and np.allclose(f[0], 0)
    # invariant to a global rigid motion applied to every frame
    rot = euler_to_matrix(np.array([0.3, 1.0, -0.2]), "XYZ")
    moved = pos @ rot.T + np.array([1.0, 0.0, -2.0])
    assert np.allclose(joint_displacements(moved, sk.names), f @ np.kron(np.eye(24), rot.T),
                       atol=1e-9)
    # a body that only translates and turns has no displacement
    still = sk.fk(np.tile(a[:1], (20, 1)))
    spin = np.stack([still[i] @ euler_to_matrix(np.array([0, 0.1 * i, 0]), "XYZ").T
                     for i in range(20)])
    assert np.abs(joint_displacements(spin, sk.names)).max() < 1e-9
    assert displacement_features(pos, sk.names).shape == (len(a), 216)
    assert euler_features(a).shape == (len(a), 120)
    x = to_model(a, sk)
    assert x.shape == a.shape and np.abs(np.diff(x, axis=0)).max() < 0.1
    assert np.allclose(sk.fk(from_model(x, sk)), pos, atol=1e-9)


@pytest.mark.shared
def test_real_capture_fk_and_continuity(shared_data):
    """Three captures (one per dancer and style family) to keep the test short; the whole
    corpus is measured by bench/fk_error.py."""
    raw = shared_data / "choreonet" / "raw_c3d"
    sq = se = 0.0
    n = 0
    for name in ("14.c3d", "ll_qq_02_2.c3d", "22.c3d"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            m = read_c3d(raw / name)
            s = solve(m)
        assert len(m.labels) in (40, 41)
        se += np.sum(s.error ** 2)
        n += s.error.size
        steps = np.abs(np.diff(s.angles[:, 3:], axis=0))
        assert steps.max() < np.pi, name                     # no 2pi jumps
        assert np.percentile(steps, 99.9) < 0.3, name        # continuous at 80 Hz
        assert 1.5 < s.skeleton.height() < 1.85
        sq = max(sq, s.rms_error)
    assert np.sqrt(se / n) < 0.015
