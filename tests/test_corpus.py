"""load_corpus on a manifest corpus, the cache, the CLI, and on the real ChoreoNet corpus."""

from __future__ import annotations

import json
import time
import warnings

import numpy as np
import pytest
from _synth import synth_angles, synth_markers, synth_skeleton

from livedance.cli import main
from livedance.corpus import load_corpus
from livedance.data.c3d import write_c3d
from livedance.errors import LivedanceError
from livedance.motion.bvh import read_bvh, write_bvh


def _make_manifest_corpus(tmp_path, fmt="json"):
    root = tmp_path / "mycorpus"
    (root / "mocap").mkdir(parents=True)
    (root / "beats").mkdir()
    sk = synth_skeleton()
    a = synth_angles(sk, n=160)
    write_bvh(root / "mocap" / "basic.bvh", sk, a[:80], 80.0)
    labels, xyz = synth_markers(sk, a)
    write_c3d(root / "mocap" / "session.c3d", labels, xyz, 80.0)
    beats = 0.5 + 0.5 * np.arange(40)
    (root / "beats" / "song.beats").write_text(
        "".join(f"{t:.3f}\t{i % 4 + 1}\n" for i, t in enumerate(beats)))
    man = {
        "livedance_corpus": 1,
        "performances": [{
            "id": "song", "style": "salsa", "beats": "beats/song.beats", "start_time": 1.4,
            "figures": [{"label": "salsa-basic", "beats": 8, "take": "basic-1"},
                        {"label": "HOLD", "beats": 2},
                        {"label": "salsa-turn", "beats": 4}],
        }],
        "takes": [
            {"label": "salsa-basic", "take": "basic-1", "file": "mocap/basic.bvh", "beats": 8},
            {"label": "salsa-turn", "take": "turn-1", "file": "mocap/session.c3d",
             "frames": [40, 120], "beats": 4},
        ],
    }
    if fmt == "json":
        (root / "corpus.json").write_text(json.dumps(man))
    else:
        (root / "corpus.toml").write_text(_toml(man))
    return root, sk, a


def _toml(man: dict) -> str:
    p = man["performances"][0]
    out = ["livedance_corpus = 1", "", "[[performances]]"]
    for k in ("id", "style", "beats"):
        out.append(f'{k} = "{p[k]}"')
    out.append(f"start_time = {p['start_time']}")
    for f in p["figures"]:
        out.append("[[performances.figures]]")
        out.append(f'label = "{f["label"]}"')
        out.append(f"beats = {f['beats']}")
    for t in man["takes"]:
        out.append("[[takes]]")
        for k, v in t.items():
            out.append(f"{k} = {json.dumps(v)}")
    return "\n".join(out) + "\n"


@pytest.mark.parametrize("fmt", ["json", "toml"])
def test_manifest_corpus(tmp_path, fmt):
    root, sk, a = _make_manifest_corpus(tmp_path, fmt)
    c = load_corpus(root, progress=False, cache_path=tmp_path / "cache")
    assert [p.id for p in c.performances] == ["song"]
    p = c.performances[0]
    assert p.fit["start_beat"] == 2 and p.meter == 4
    assert [(f.label, f.start_beat, f.n_beats) for f in p.figures] == [
        ("salsa-basic", 2, 8), ("HOLD", 10, 2), ("salsa-turn", 12, 4)]
    assert sorted(c.takes) == ["salsa-basic", "salsa-turn"]
    basic = c.takes["salsa-basic"][0]
    assert basic.angles.shape == (80, 60) and basic.fps == 80.0
    turn = c.takes["salsa-turn"][0]
    assert turn.frames == (40, 120) and turn.n_beats == 4 and len(turn.angles) == 80
    assert c.skeleton.n_dof == 60
    assert basic.fk_rms is None                      # a BVH take has no solve to measure
    assert turn.fk_rms is not None and 0 <= turn.fk_rms < 0.01   # the C3D take's solve, m


def test_manifest_errors(tmp_path):
    root, _, _ = _make_manifest_corpus(tmp_path)
    m = root / "corpus.json"
    m.write_text("{oops")
    with pytest.raises(LivedanceError, match="not valid JSON"):
        load_corpus(root, progress=False)
    m.write_text(json.dumps({"livedance_corpus": 2, "takes": []}))
    with pytest.raises(LivedanceError, match="must be 1"):
        load_corpus(m, progress=False)
    m.write_text(json.dumps({"livedance_corpus": 1, "takes": [
        {"label": "x", "file": "mocap/basic.bvh", "frames": [0, 999]}]}))
    with pytest.raises(LivedanceError, match=r"outside basic.bvh"):
        load_corpus(m, progress=False)
    m.write_text(json.dumps({"livedance_corpus": 1, "takes": [
        {"label": "x", "file": "mocap/none.bvh"}]}))
    with pytest.raises(LivedanceError, match="no such file"):
        load_corpus(m, progress=False)
    with pytest.raises(LivedanceError, match="not a corpus"):
        load_corpus(tmp_path / "mycorpus" / "mocap", progress=False)


def test_cache_roundtrip(tmp_path):
    root, _, _ = _make_manifest_corpus(tmp_path)
    cache = tmp_path / "cache"
    c1 = load_corpus(root, progress=False, cache_path=cache)
    files = list(cache.glob("solved-*.npz"))
    assert len(files) == 1
    with open(files[0], "rb") as fh:   # no pickled objects inside
        assert b"pickle" not in fh.read()
    c2 = load_corpus(root, progress=False, cache_path=cache)
    assert np.array_equal(c1.takes["salsa-turn"][0].angles, c2.takes["salsa-turn"][0].angles)
    files[0].write_bytes(b"corrupt")      # a corrupt entry is recomputed, not an error
    c3 = load_corpus(root, progress=False, cache_path=cache)
    assert np.allclose(c3.takes["salsa-turn"][0].angles, c1.takes["salsa-turn"][0].angles)


def test_cli_info_and_export(tmp_path, capsys, monkeypatch):
    root, sk, _ = _make_manifest_corpus(tmp_path)
    monkeypatch.setenv("LIVEDANCE_CACHE", str(tmp_path / "cache"))
    assert main(["corpus", "info", str(root), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["styles"]["salsa"]["pieces"] == 1
    assert info["labels"]["salsa-turn"]["takes"] == 1
    assert main(["corpus", "info", str(root)]) == 0
    assert "salsa" in capsys.readouterr().out
    out = tmp_path / "turn.bvh"
    assert main(["corpus", "export-bvh", str(root), "turn-1", "-o", str(out)]) == 0
    b = read_bvh(out)
    assert len(b.angles) == 80 and b.fps == pytest.approx(80.0)
    assert main(["corpus", "export-bvh", str(root), "turn-1", "-o", str(out)]) == 2
    assert "already exists" in capsys.readouterr().err
    assert main(["corpus", "export-bvh", str(root), "nope", "-o", str(tmp_path / "x.bvh")]) == 2
    assert "no take or figure 'nope'" in capsys.readouterr().err


@pytest.mark.shared
def test_real_corpus(shared_data, tmp_path_factory):
    cache = tmp_path_factory.mktemp("ldcache")
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        c = load_corpus(shared_data / "choreonet", progress=False, cache_path=cache)
    cold = time.perf_counter() - t0
    assert cold < 60
    styles = {p.style for p in c.performances}
    assert styles == {"C", "R", "T", "W"}
    takes = c.all_takes()
    # every cha-cha, rumba and tango figure take is in the capture; waltz only the poses
    by_style = {}
    for t in takes:
        by_style.setdefault(t.label[0], []).append(t)
    assert {s: len(v) for s, v in by_style.items()}.keys() == {"C", "R", "T", "W"}
    assert all(t.label.startswith("W-0") for t in by_style["W"])
    fk = np.sqrt(np.average([t.fk_rms ** 2 for t in takes], weights=[len(t.angles)
                                                                        for t in takes]))
    assert fk < 0.015
    for t in takes:
        assert t.angles.shape[1] == c.skeleton.n_dof and np.isfinite(t.angles).all()
        assert np.abs(np.diff(t.angles[:, 3:], axis=0)).max() < np.pi, t.take
    # every figure used by a cha-cha/rumba/tango piece has at least one take
    used = {f.label for p in c.performances if p.style in "CRT" for f in p.figures
            if f.label != "HOLD"}
    assert used <= set(c.takes)
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        c2 = load_corpus(shared_data / "choreonet", progress=False, cache_path=cache)
    assert time.perf_counter() - t0 < cold
    assert len(c2.all_takes()) == len(takes)
