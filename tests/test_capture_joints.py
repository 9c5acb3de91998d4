"""The 17-marker joint set reaches the skeleton: solved from real capture, and read from a
manifest take with ``"markers": "joints"``."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

from livedance.capture.markers import JOINT_SET
from livedance.corpus import load_corpus
from livedance.corpus.joints import joint_markers_from_plug_in_gait, solve_joint_markers
from livedance.data.c3d import MarkerData, read_c3d, write_c3d
from livedance.errors import LivedanceError
from livedance.motion.mocap import solve

pytestmark = pytest.mark.shared


@pytest.fixture(scope="module")
def capture(shared_data):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = read_c3d(shared_data / "choreonet" / "raw_c3d" / "16.c3d")
    return MarkerData(m.labels, m.xyz[1000:1800], m.fps, m.source, m.subject)


def test_the_joint_set_solves_to_the_skeleton_close_to_the_plug_in_gait_solve(capture):
    pig = solve(capture)
    jm = joint_markers_from_plug_in_gait(capture)
    assert jm.labels == list(JOINT_SET) and jm.xyz.shape == (800, 17, 3)
    js = solve_joint_markers(jm)
    assert js.angles.shape == pig.angles.shape and np.isfinite(js.angles).all()
    assert js.rms_error < 0.02                       # FK reproduces its own joint centres
    fk_j, fk_p = js.skeleton.fk(js.angles), pig.skeleton.fk(pig.angles)
    d = np.linalg.norm(fk_j - fk_p, axis=-1)
    names = js.skeleton.names
    for j in ("Hips", "LeftLeg", "RightLeg", "LeftFoot", "RightFoot", "LeftForeArm", "Neck"):
        assert np.median(d[:, names.index(j)]) < 0.03, j
    assert np.median(d) < 0.03


def test_a_manifest_take_with_the_joint_set_is_loaded_as_a_corpus(capture, tmp_path):
    jm = joint_markers_from_plug_in_gait(capture)
    xyz = jm.xyz[::8].copy()
    xyz[20:24, 3] = np.nan                                  # a short gap, as capture leaves
    write_c3d(tmp_path / "take.c3d", jm.labels, xyz, 10.0)
    doc = {"livedance_corpus": 1, "takes": [
        {"label": "R-1", "take": "R-1-9", "file": "take.c3d", "markers": "joints", "beats": 8}]}
    (tmp_path / "corpus.json").write_text(json.dumps(doc))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        c = load_corpus(tmp_path, progress=False)
    take = c.takes["R-1"][0]
    assert take.angles.shape == (100, c.skeleton.n_dof) and take.fps == 10.0
    assert np.isfinite(take.angles).all()
    assert take.fk_rms is not None and take.fk_rms < 0.02   # corpus info reports it
    doc["takes"][0]["markers"] = "vicon"
    (tmp_path / "corpus.json").write_text(json.dumps(doc))
    with pytest.raises(LivedanceError, match="'markers' must be"):
        load_corpus(tmp_path, progress=False)
    doc["takes"][0].pop("markers")                          # the Plug-in-Gait solver refuses it
    (tmp_path / "corpus.json").write_text(json.dumps(doc))
    with pytest.raises(LivedanceError, match="missing required marker"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            load_corpus(tmp_path, progress=False, use_cache=False)
