"""Figures without capture get motion derived from the capture there is, one step per beat,
and every motion model says where its motion came from."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import zipfile
from dataclasses import replace

import numpy as np
import pytest
import soundfile as sf

from livedance.audio.synth import make_tune
from livedance.cli.corpus import capture_line, summarise
from livedance.corpus import load_corpus
from livedance.data.corpus import FigureTake
from livedance.errors import LivedanceError
from livedance.learn.derive import (
    CapturedTake,
    foot_pairs,
    infer_first_feet,
    motion_training_data,
    source_text,
    step_windows,
    warp_window,
)
from livedance.learn.model import train_model
from livedance.learn.modelfile import (
    archive_checksum,
    load_model,
    save_model,
)
from livedance.learn.online import OnlineChoreographer
from livedance.learn.synthetic import synthetic_songs
from livedance.motion.bvh import write_bvh
from livedance.motion.skeleton import canonical_skeleton
from livedance.motion.steps import grid_steps, step_timing, transfers_of_signal, weight_transfers
from livedance.motion.synthesize import FRAMES_PER_BEAT, MotionGenerator, figure_frames


def stepping_take(sk, n_beats: int, steps, fps: float = 80.0, tempo: float = 120.0,
                  sway: float = 0.08) -> np.ndarray:
    """Pose frames of a dancer whose weight moves from foot to foot at ``steps`` (beats): the
    pelvis sways between two planted feet (hip abduction keeps each foot in place), passing
    the middle on every step, while drifting forward."""
    n = int(round(n_beats * 60.0 / tempo * fps))
    beat = np.arange(n) / (n - 1) * n_beats
    steps = np.asarray(steps, float)
    k = np.arange(len(steps), dtype=float)
    phi = np.interp(beat, steps, k)
    lo, hi = beat < steps[0], beat > steps[-1]
    phi[lo] = (beat[lo] - steps[0]) / (steps[1] - steps[0])
    phi[hi] = k[-1] + (beat[hi] - steps[-1]) / (steps[-1] - steps[-2])
    p = sway * np.sin(np.pi * phi)
    a = np.zeros((n, sk.n_dof))
    a[:, 0], a[:, 1], a[:, 2] = p, sk.hip_height(), 0.1 * beat
    rot = list(sk.rot_joints)
    leg = abs(sk.offsets[sk.index("LeftLeg")][1]) + abs(sk.offsets[sk.index("LeftFoot")][1])
    for name in ("LeftUpLeg", "RightUpLeg"):
        j = sk.index(name)
        a[:, 3 + 3 * rot.index(j) + sk.orders[j].index("Z")] = np.arcsin(-p / leg)
    return a


QQS = [0.5, 1.5, 2.5, 4.5, 5.5, 6.5]  # quick, quick, slow twice (a rumba box's rhythm)
EVEN = [0.5 + k for k in range(8)]


def donor_takes(sk) -> dict[str, list[FigureTake]]:
    """Captured 4/4 figures of the synthetic style C: C-1 (4 beats, steps quick, quick, slow)
    and C-2 (8 beats, a step on every beat), two takes each."""
    out = {}
    for k in range(1, 3):
        n = 4 * (1 + (k - 1) % 2)  # the lengths synthetic_songs gives C-1..C-4
        steps = [s for s in (QQS if k % 2 else EVEN) if s < n]
        out[f"C-{k}"] = [FigureTake(f"C-{k}", f"C-{k}-{i}", stepping_take(sk, n, steps,
                                                                         sway=0.08 + 0.01 * i),
                                    80.0, n) for i in (1, 2)]
    return out


def test_weight_transfers_are_the_zero_crossings_past_the_hysteresis():
    t = np.arange(200)
    s = 0.1 * np.sin(2 * np.pi * t / 50.0 + 1.0)  # crosses zero every 25 frames
    times, feet = transfers_of_signal(s)
    want = np.arange(1, 9) * 25.0 - 1.0 * 50 / (2 * np.pi)
    np.testing.assert_allclose(times, want[want < 199], atol=0.05)
    assert "".join(feet) == "LRLRLRLR"[:len(times)]
    # starting between the feet, the first support is a step too
    times, feet = transfers_of_signal(-0.1 * np.sin(2 * np.pi * t / 50.0))
    np.testing.assert_allclose(times[:3], [0.0, 25.0, 50.0], atol=0.05)
    assert "".join(feet).startswith("LRL")
    # a wiggle that never passes the hysteresis is no step
    w = 0.02 * np.sin(2 * np.pi * t / 10.0)
    assert len(transfers_of_signal(w)[0]) == 0


def test_a_swaying_dancer_steps_where_the_pelvis_passes_between_the_feet():
    sk = canonical_skeleton()
    a = stepping_take(sk, 8, QQS)
    pos = sk.fk(a)
    foot = pos[:, sk.index("LeftFoot"), 0]
    assert np.ptp(foot) < 1e-6  # planted
    t, feet = weight_transfers(pos, sk, smooth=4)
    np.testing.assert_allclose(t / (len(a) - 1) * 8, QQS + [7.5], atol=0.05)
    assert "".join(feet) == "LRLRLRL"
    beats, _ = grid_steps(figure_frames(a, 8, sk), sk)
    np.testing.assert_allclose(beats, QQS + [7.5], atol=0.06)


def test_a_window_of_three_quick_quick_slow_steps_is_warped_onto_three_even_beats():
    sk = canonical_skeleton()
    a = stepping_take(sk, 8, QQS)
    g = figure_frames(a, 8, sk)
    st, ft = grid_steps(g, sk)
    tk = CapturedTake("C-1", "C-1-1", 8, g, 0.5, st, ft)
    wins = step_windows(tk, 3, 0.5)
    assert wins and min(w.score for w in wins) > 0  # QQS needs re-timing
    w = wins[0]
    np.testing.assert_allclose(w.times, [0.5, 1.5, 2.5, 4.5], atol=0.06)
    np.testing.assert_allclose(w.ratios, [1, 1, 2], atol=0.15)
    x = warp_window(g, w.times)
    assert x.shape == (3 * FRAMES_PER_BEAT, sk.n_dof)
    np.testing.assert_allclose(x[0, [0, 2, 3]], 0.0, atol=1e-9)  # root relative to its start
    got, _ = grid_steps(x, sk)
    np.testing.assert_allclose(got, [0.0, 1.0, 2.0], atol=0.08)
    # too slow a donor for the target tempo is refused
    assert step_windows(tk, 3, 0.1) == []


def test_starting_feet_come_from_the_choreographies_pairs():
    rng = np.random.default_rng(0)
    labs = [f"W-{k}" for k in range(1, 9)]
    n = {lab: 6 if lab in ("W-1", "W-5") else 3 for lab in labs}
    truth = {lab: int(rng.integers(2)) for lab in labs}
    seqs = []
    for _ in range(12):
        cur, seq = labs[int(rng.integers(8))], []
        for _ in range(20):
            seq.append((cur, n[cur]))
            foot = truth[cur] ^ (n[cur] % 2)
            same = [lab for lab in labs if truth[lab] == foot]
            cur = same[int(rng.integers(len(same)))] if rng.random() > 0.1 else \
                labs[int(rng.integers(8))]
        seqs.append(seq)
    pairs = foot_pairs(seqs, set(labs))
    bits, agree = infer_first_feet(pairs)
    flip = bits["W-1"] ^ truth["W-1"]
    assert all(bits[lab] ^ flip == truth[lab] for lab in labs)
    consistent = sum(truth[b] == truth[a] ^ f for a, b, f in pairs)
    assert agree >= consistent > 0.8 * len(pairs)


@pytest.fixture(scope="module")
def derived():
    """A model of synthetic songs in 4/4 (C, captured: :func:`donor_takes`) and 3/4 (W, no
    capture): ``(model, sources, derivation report)``."""
    sk = canonical_skeleton()
    songs = synthetic_songs(n_songs=2, n_figures=2, figures_per_song=8, seed=3)
    feats, trajs, fpb, sources, report = motion_training_data(
        donor_takes(sk), sk, {}, [s.perf for s in songs])
    model = train_model(songs, {"hd_components": 4}, dance_features=feats,
                        dance_trajectories=trajs, dance_sources=sources)
    model.info["skeleton"] = sk.to_dict()
    return model, sources, report


def test_figures_without_capture_are_derived_and_say_from_which_takes(derived):
    model, sources, report = derived
    assert report["not_derived"] == []
    assert {k for k, v in sources.items() if v["kind"] == "derived"} == {"W-1", "W-2"}
    assert model.motion_source("C-2") == "captured: C-2-1, C-2-2"
    assert model.motion_kind("C-2") == "captured"
    for lab in ("W-1", "W-2"):
        src = sources[lab]
        text = model.motion_source(lab)
        assert model.motion_kind(lab) == "derived"
        assert text.startswith(f"derived from {src['from']} take") and src["from"][0] == "C"
        assert all(t in text for t in src["takes"]) and "(from 4 beats per bar)" in text
        assert model.motions()[lab].n_beats == src["n_beats"] == (3 if lab == "W-1" else 6)
    assert model.motion_source("HOLD").startswith("none") and model.motion_kind("W-HOLD") == \
        "none"
    assert set(model.style_labels("W")) <= set(model.motions())
    # a derived figure is danced at its own length only; a captured one keeps C's smoothing
    durs = list(model.choreo.durations_)
    for lab, n in (("W-1", 3), ("W-2", 6)):
        row = model.choreo.log_dur_[model.choreo.index([lab])[0]]
        assert np.isfinite(row).sum() == 1 and row[durs.index(n)] == 0.0
    assert np.isfinite(model.choreo.log_dur_[model.choreo.index(["C-1"])[0]]).sum() == 2
    # every derived figure from its own window of steps
    wins = [(t, tuple(b)) for v in sources.values() if v["kind"] == "derived"
            for t, b in zip(v["takes"], v["donor_beats"])]
    assert len(wins) == len(set(wins))
    assert source_text(sources["W-2"]) == sources["W-2"]["text"]


def test_the_sources_live_in_the_model_file_under_its_checksum(derived, tmp_path):
    model, sources, _ = derived
    path = tmp_path / "m.ldm"
    save_model(model, path)
    again = load_model(path)
    assert again.motion_sources() == model.motion_sources()
    assert again.motion_source("W-2") == model.motion_source("W-2")
    # rewrite the sources member with another donor: the checksum no longer matches
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    forged = json.loads(arrays["hd.sources"].tobytes().decode())
    forged["W-2"]["text"] = "captured: W-2-1"
    arrays["hd.sources"] = np.frombuffer(json.dumps(forged).encode(), dtype=np.uint8)
    bad = tmp_path / "forged.ldm"
    with open(bad, "wb") as fh:
        np.savez_compressed(fh, **arrays)
    assert zipfile.is_zipfile(bad)
    with pytest.raises(LivedanceError, match="checksum"):
        load_model(bad)


@pytest.mark.parametrize("edit,needle", [
    (lambda s: ["W-2"], "hd.sources: must be an object"),
    (lambda s: {**s, "W-99": {"kind": "derived"}}, "hd.sources.W-99: not a label"),
    (lambda s: {**s, "W-2": {**s["W-2"], "kind": "dreamt"}}, "hd.sources.W-2: must be a record"),
    (lambda s: {**s, "W-2": {**s["W-2"], "text": 3}}, "hd.sources.W-2.text: must be a string"),
])
def test_hand_edited_sources_under_a_recomputed_checksum_are_refused(derived, tmp_path, edit,
                                                                     needle):
    model, _, _ = derived
    path = tmp_path / "m.ldm"
    save_model(model, path)
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    meta = json.loads(arrays.pop("__meta__").tobytes().decode())
    sources = json.loads(arrays["hd.sources"].tobytes().decode())
    arrays["hd.sources"] = np.frombuffer(json.dumps(edit(sources)).encode(), dtype=np.uint8)
    meta["checksum"] = archive_checksum(arrays, meta)
    blob = np.frombuffer(json.dumps(meta, sort_keys=True).encode(), dtype=np.uint8)
    with open(path, "wb") as fh:
        np.savez_compressed(fh, __meta__=blob, **arrays)
    with pytest.raises(LivedanceError, match=r"inconsistent model file \(" + needle):
        load_model(path)


def test_a_derived_waltz_figure_steps_on_every_beat_of_three_four_music(derived):
    model, sources, _ = derived
    motions = model.motions()
    beats = 0.4 + 0.65 * np.arange(40)  # 92 BPM, 3/4
    # W-2 (6 beats, six steps) hands the next W-2 the foot it starts on: feet follow on
    assert sources["W-2"]["n_beats"] == 6
    figs = [("W-2", 6 * k, 6) for k in range(5)]
    m = MotionGenerator(model.skeleton(), motions, variation=0.0).generate(figs, beats)
    sk = model.skeleton()
    t, _ = weight_transfers(sk.fk(m.angles), sk, smooth=2.0)
    danced = beats[(beats >= m.t0 - 1e-9) & (beats <= m.t0 + len(m.angles) / m.fps)]
    timing = step_timing(m.t0 + t / m.fps, danced, near=0.25)
    assert 0.85 <= timing["steps_per_beat"] <= 1.05
    assert timing["offset_median"] < 0.05 and timing["beats_with_step"] > 0.9
    assert all(f[1] % 3 == 0 for f in figs)  # figures start on bar lines


def _manifest(root, sk, waltz_take: bool) -> None:
    for d in ("music", "beats", "mocap"):
        (root / d).mkdir(parents=True, exist_ok=True)
    write_bvh(root / "mocap" / "x1.bvh", sk, stepping_take(sk, 8, QQS), 80.0)
    write_bvh(root / "mocap" / "x2.bvh", sk, stepping_take(sk, 8, EVEN[:7], sway=0.1), 80.0)
    takes = [{"label": "X-a", "take": "xa-1", "file": "mocap/x1.bvh", "beats": 8},
             {"label": "X-b", "take": "xb-1", "file": "mocap/x2.bvh", "beats": 8}]
    if waltz_take:  # a real waltz capture of one figure: three steps a bar
        write_bvh(root / "mocap" / "w.bvh", sk, stepping_take(sk, 3, [0.0, 1.0, 2.0],
                                                              tempo=140.0), 80.0)
        takes.append({"label": "W-c", "take": "wc-1", "file": "mocap/w.bvh", "beats": 3})
    perfs = []
    for i, (style, bpm, meter, labels, nb) in enumerate(
            [("X", 100, 4, ["X-a", "X-b"], 8), ("X", 104, 4, ["X-a", "X-b"], 8),
             ("W", 140, 3, ["W-c", "W-d"], 3), ("W", 136, 3, ["W-c", "W-d", "W-c"], 3)]):
        tune = make_tune(bpm=bpm, meter=meter, bars=8, sr=22050, seed=i)
        sf.write(root / "music" / f"s{i}.wav", tune.y, tune.sr)
        (root / "beats" / f"s{i}.beats").write_text("".join(
            f"{t:.3f}\t{b}\n" for t, b in zip(tune.beats, tune.beat_in_bar)))
        figs = [{"label": labels[k % len(labels)], "beats": nb}
                for k in range(meter * 8 // nb)]
        perfs.append({"id": f"s{i}", "style": style, "audio": f"music/s{i}.wav",
                      "beats": f"beats/s{i}.beats", "start_beat": 0, "figures": figs})
    (root / "corpus.json").write_text(json.dumps({"livedance_corpus": 1, "performances": perfs,
                                                  "takes": takes}))


def test_a_manifest_with_waltz_capture_trains_captured_waltz_figures_without_code_change(
        tmp_path):
    sk = canonical_skeleton()
    # without waltz capture both waltz figures are derived from the 4/4 figures
    bare = tmp_path / "bare"
    _manifest(bare, sk, waltz_take=False)
    c = load_corpus(bare, progress=False)
    *_, sources, _ = motion_training_data(c.takes, c.skeleton, c.subjects, c.performances)
    assert sources["W-c"]["kind"] == sources["W-d"]["kind"] == "derived"
    assert sources["W-c"]["from"].startswith("X-")
    # the same corpus with a waltz take, through `livedance train`: W-c is captured
    root = tmp_path / "withwaltz"
    _manifest(root, sk, waltz_take=True)
    env = dict(os.environ, LIVEDANCE_CACHE="off")
    out = tmp_path / "m.ldm"
    r = subprocess.run([sys.executable, "-m", "livedance", "train", str(root), "-o", str(out)],
                       capture_output=True, text=True, env=env, timeout=600)
    assert r.returncode == 0, r.stderr
    assert "1 of them derived" in r.stdout
    model = load_model(out)
    assert model.motion_source("W-c") == "captured: wc-1"
    assert model.motion_kind("W-d") == "derived"
    assert model.motion_source("W-d").startswith("derived from W-c take wc-1")  # own style
    # and `corpus info` says so
    info = summarise(load_corpus(root, progress=False))
    assert info["styles"]["W"]["capture"] == "partial"
    assert info["styles"]["W"]["derived_at_training"] == ["W-d"]
    assert capture_line("waltz", info["styles"]["W"]).startswith(
        "waltz: own capture of 1 of 2 figures (W-c); 1 derived at training")
    assert info["styles"]["X"]["capture"] == "own"


@pytest.mark.shared
def test_the_shipped_model_dances_every_waltz_figure_and_names_its_capture(shared_data, model):
    motions = model.motions()
    labels = model.style_labels("W")
    assert len(labels) >= 20 and set(labels) <= set(motions)
    assert model.motion_source("W-0") == "captured: W-0-1, W-0-2"
    derived = [lab for lab in labels if model.motion_kind(lab) == "derived"]
    assert len(derived) == len(labels) - 1
    for lab in derived:
        assert model.motion_source(lab).startswith("derived from ")
        assert motions[lab].n_beats in (3, 6)
    for st in ("C", "R", "T"):
        assert all(model.motion_kind(lab) == "captured" for lab in model.style_labels(st)
                   if not lab.endswith("-HOLD"))


def test_live_choreography_dances_a_start_pose_only_as_the_first_figure():
    """With a live lookahead the unheard window is scored by the prior alone, which prefers one
    long pose to several figures: the pose (``W-0``) opens the dance and does not come back."""
    songs = synthetic_songs(n_songs=4, styles=("W",), n_figures=4, figures_per_song=12, seed=2)
    for s in songs:  # the 6-beat figure W-4 becomes a start pose W-0, opening every piece
        s.perf.figures = [replace(f, label="W-0" if f.label == "W-4" else f.label)
                          for f in s.perf.figures]
    model = train_model(songs[:3])
    test = songs[3]
    p = test.perf
    free = OnlineChoreographer(model, "W", lookahead=-3, pose_first_only=False).process(
        test.X, p.beats, p.beat_in_bar)
    assert [s.label for s in free[1:]].count("W-0") >= 2  # the prior's pose cycle
    live = OnlineChoreographer(model, "W", lookahead=-3).process(test.X, p.beats,
                                                                p.beat_in_bar)
    assert "W-0" not in [s.label for s in live[1:]]
    # the whole-song form is still exactly the offline best path
    whole = OnlineChoreographer(model, "W", lookahead=None).process(test.X, p.beats,
                                                                   p.beat_in_bar)
    offline = model.choreograph(test.X, p.beats, p.beat_in_bar, "W")
    assert [(s.label, s.start_beat) for s in whole] == [(s.label, s.start_beat)
                                                        for s in offline]
