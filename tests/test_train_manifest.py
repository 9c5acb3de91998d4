"""A researcher's own corpus (manifest + audio + BVH takes) trains a model that dances."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import soundfile as sf

from livedance.audio.synth import make_tune
from livedance.motion.bvh import write_bvh
from livedance.motion.skeleton import canonical_skeleton


def _take(sk, n_beats, fps=80.0, tempo=110.0, phase=0.0, amp=0.3):
    n = int(n_beats * 60.0 / tempo * fps)
    ph = np.arange(n) / (n - 1) * n_beats
    a = np.zeros((n, sk.n_dof))
    a[:, 1] = sk.hip_height()
    rot = list(sk.rot_joints)
    for name, k in (("LeftLeg", 0), ("RightLeg", 0), ("LeftForeArm", 2)):
        c = 3 + 3 * rot.index(sk.index(name)) + k
        a[:, c] = amp * (1 - np.cos(2 * np.pi * ph + phase))
    return a


def test_train_on_a_manifest_corpus_and_choreograph(tmp_path):
    root = tmp_path / "mycorpus"
    for d in ("music", "beats", "mocap"):
        (root / d).mkdir(parents=True)
    sk = canonical_skeleton()
    write_bvh(root / "mocap" / "a.bvh", sk, _take(sk, 4), 80.0)
    write_bvh(root / "mocap" / "b.bvh", sk, _take(sk, 4, phase=np.pi, amp=0.5), 80.0)
    perfs = []
    for i, (style, bpm, meter) in enumerate([("X", 100, 4), ("X", 104, 4), ("Y", 150, 3),
                                             ("Y", 146, 3)]):
        tune = make_tune(bpm=bpm, meter=meter, bars=12, sr=22050, seed=i)
        sf.write(root / "music" / f"s{i}.wav", tune.y, tune.sr)
        (root / "beats" / f"s{i}.beats").write_text("".join(
            f"{t:.3f}\t{b}\n" for t, b in zip(tune.beats, tune.beat_in_bar)))
        n = meter * 12
        labels = [f"{style}-a", f"{style}-b"] if style == "X" else [f"{style}-c", f"{style}-d"]
        figs = [{"label": labels[k % 2], "beats": 4 if style == "X" else 6}
                for k in range(n // (4 if style == "X" else 6))]
        perfs.append({"id": f"s{i}", "style": style, "audio": f"music/s{i}.wav",
                      "beats": f"beats/s{i}.beats", "start_beat": 0, "figures": figs})
    man = {"livedance_corpus": 1, "performances": perfs,
           "takes": [{"label": "X-a", "take": "a-1", "file": "mocap/a.bvh", "beats": 4},
                     {"label": "X-b", "take": "b-1", "file": "mocap/b.bvh", "beats": 4}]}
    (root / "corpus.json").write_text(json.dumps(man))
    env = dict(os.environ, LIVEDANCE_CACHE="off")
    model = tmp_path / "mine.ldm"
    r = subprocess.run([sys.executable, "-m", "livedance", "train", str(root), "-o",
                        str(model)], capture_output=True, text=True, env=env, timeout=600)
    assert r.returncode == 0, r.stderr
    assert model.exists() and "with motion models" in r.stdout
    r = subprocess.run([sys.executable, "-m", "livedance", "choreograph",
                        str(root / "music" / "s0.wav"), "--model", str(model), "--style", "X"],
                       capture_output=True, text=True, env=env, timeout=600)
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["figures"] and {f["label"] for f in doc["figures"]} <= {"X-a", "X-b", "HOLD"}
