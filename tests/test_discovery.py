"""Unsupervised pattern discovery and co-occurrence analysis (thesis ch. 4)."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from livedance.data.corpus import Corpus, FigureSpan, FigureTake, Performance
from livedance.learn import discovery as dsc
from livedance.motion.skeleton import canonical_skeleton
from livedance.stream import check_streaming


def planted(n_frames: int, n_patterns: int = 3, d: int = 4, seed: int = 0):
    """A stream of ``n_patterns`` recurring patterns (each a mean plus a ramp, 12–30 frames
    long, random order) and its true frame labels."""
    rng = np.random.default_rng(seed)
    means = np.random.default_rng(99).normal(0, 3, (n_patterns, d))
    X, lab = [], []
    while sum(len(x) for x in X) < n_frames:
        m = int(rng.integers(n_patterns))
        n = int(rng.integers(12, 30))
        X.append(means[m] + np.linspace(0, 2, n)[:, None] + rng.normal(0, 0.5, (n, d)))
        lab += [m] * n
    return np.concatenate(X), np.array(lab)


@pytest.fixture(scope="module")
def streams():
    return [planted(700, seed=s) for s in range(3)]


@pytest.fixture(scope="module")
def model(streams):
    return dsc.ParallelHMM(3, 6).fit([x for x, _ in streams])


def test_parallel_hmm_finds_the_planted_patterns(model, streams):
    X, truth = planted(900, seed=7)  # a stream it was not trained on
    seg = model.segment(X)
    ag = dsc.label_agreement([seg.labels], [truth], [seg.segments])
    assert ag["nmi"] > 0.9 and ag["purity"] > 0.95
    assert ag["nmi_chance"] < 0.2  # the same segments with shuffled labels
    # segments tile the stream, each at least N frames (left-to-right, no skips)
    s = seg.segments
    assert s[0, 0] == 0 and s[-1, 1] == len(X) and np.all(s[1:, 0] == s[:-1, 1])
    assert np.all(s[:, 1] - s[:, 0] >= model.n_states)
    assert np.array_equal(np.repeat(s[:, 2], s[:, 1] - s[:, 0]), seg.labels)
    # training raised the per-frame log-likelihood
    assert model.history_[-1] > model.history_[0]


def test_alpha_and_beta(model, streams):
    X, _ = streams[0]
    alpha = model.score(X)
    assert np.isfinite(alpha)
    assert model.separation(X) > 0  # each segment's own branch beats the second best
    one = dsc.ParallelHMM(1, 6).fit([x for x, _ in streams])
    assert one.separation(X) == 0.0
    assert one.score(X) < alpha  # one pattern explains three worse


def test_select_branches_picks_the_planted_number(streams):
    sel = dsc.select_branches([x for x, _ in streams], range(2, 7), n_states=6)
    assert list(sel.candidates) == [2, 3, 4, 5, 6]
    assert np.all(np.diff(sel.alpha) > -0.05)  # alpha grows with M (within EM noise)
    assert sel.best == 3
    assert sel.model.n_branches == 3


def test_crossing_of_normalised_curves():
    assert dsc.crossing(np.array([0, 1, 2, 3.0]), np.array([3, 2.5, 0.5, 0])) == 2
    assert dsc.crossing(np.array([0, 5, 6, 7.0]), np.array([9, 8, 1, 0])) == 1


def test_online_segmenter_equals_the_whole_stream(model):
    X, _ = planted(800, seed=11)
    whole = model.segment(X)
    # a stage: the segments streamed in blocks of any size, then finish()'s, are the whole's
    same = check_streaming(model.segmenter, X, (1, 17, 64, 1000))
    assert all(same.values()), same
    seg = model.segmenter()
    assert np.array_equal(seg.process(X), whole.segments)
    for block in (1, 17, 64, 1000):
        seg.reset()
        got = [seg.process_online(X[i:i + block]) for i in range(0, len(X), block)]
        held = seg.finish()
        fin = seg.result()
        assert np.array_equal(fin.labels, whole.labels)
        assert np.array_equal(fin.states, whole.states)
        assert np.array_equal(fin.segments, whole.segments)
        assert fin.loglik == pytest.approx(whole.loglik, rel=1e-9)
        streamed = np.concatenate(got)
        assert len(streamed) >= len(whole.segments) - 2  # all but the last ones before the end
        assert np.array_equal(np.concatenate([streamed, held]), whole.segments)
    # reset starts afresh
    again = seg.segment(X)
    assert np.array_equal(again.labels, whole.labels)
    seg.reset()
    with pytest.raises(RuntimeError, match="finish"):
        seg.result()


def test_online_segmenter_commits_early(model):
    """Segments come out while the stream goes on, not only at the end."""
    X, _ = planted(1500, seed=3)
    seg = model.segmenter()
    first = None
    for i in range(0, len(X), 50):
        if len(seg.process_online(X[i:i + 50])) and first is None:
            first = i + 50
    assert first is not None and first < 300


def test_cooccurrence_and_mutual_information():
    a = np.array([0, 0, 1, 1, 2, 2])
    b = np.array([1, 1, 0, 0, 0, 1])
    C = dsc.cooccurrence(a, b)
    assert C.tolist() == [[0, 2], [2, 0], [1, 1]]
    assert dsc.row_percentages(C)[2].tolist() == [50.0, 50.0]
    assert dsc.mutual_information(np.eye(4) * 10) == pytest.approx(2.0)
    assert dsc.mutual_information(np.ones((3, 3))) == pytest.approx(0.0)
    with pytest.raises(ValueError):
        dsc.cooccurrence(a, b[:-1])


def test_shift_test_separates_dependence_from_chance():
    rng = np.random.default_rng(0)
    runs = [np.repeat(rng.integers(0, 4, 80), rng.integers(10, 30, 80)) for _ in range(3)]
    same = [np.where(rng.random(len(r)) < 0.9, r, rng.integers(0, 4, len(r))) for r in runs]
    other = [np.repeat(rng.integers(0, 4, 80), rng.integers(10, 30, 80))[: len(r)]
             for r in runs]
    dep = dsc.shift_test(runs, same, n_shifts=100)
    ind = dsc.shift_test(runs, [np.resize(o, len(r)) for o, r in zip(other, runs, strict=True)],
                         n_shifts=100)
    assert dep["p"] < 0.02 and dep["z"] > 10
    assert ind["p"] > 0.05


def _tiny_corpus():
    sk = canonical_skeleton()
    rng = np.random.default_rng(0)
    takes = {}
    for k, amp in ((1, 0.6), (2, -0.6)):
        n = 160  # 2 s at 80 Hz for 4 beats
        a = sk.zero_pose(n)
        j = 3 + 3 * list(sk.rot_joints).index(sk.index("LeftArm"))
        a[:, j] = amp * np.sin(np.linspace(0, 2 * np.pi, n)) + 0.01 * rng.standard_normal(n)
        takes[f"C-{k}"] = [FigureTake(f"C-{k}", f"C-{k}-1", a, 80.0, 4)]
    beats = 1.0 + 0.5 * np.arange(40)
    figs = [FigureSpan("C-1", 0, 4, "C-1-1"), FigureSpan("HOLD", 4, 4, None),
            FigureSpan("C-2", 8, 4, "C-2-1"), FigureSpan("C-1", 12, 4, "C-1-1")]
    perf = Performance("C-9", "C", None, beats, (np.arange(40) % 4) + 1, figs)
    return Corpus([perf], takes, skeleton=sk), perf


def test_piece_streams_lay_the_takes_on_the_beats():
    corpus, perf = _tiny_corpus()
    mfcc = np.tile(np.arange(39.0), (1200, 1))
    mfcc[:, 0] = np.arange(1200) / 100.0  # column 0 = time in s
    ps = dsc.piece_streams(corpus, perf, mfcc, 100.0, fps=25.0)
    assert ps is not None
    assert len(ps.times) == 200  # 16 beats of 0.5 s at 25 fps
    assert ps.times[0] == pytest.approx(1.0)
    assert ps.motion.shape == (200, 9 * len(corpus.skeleton.names))
    assert set(ps.parts) == set(dsc.BODY_PARTS)
    assert ps.parts["left_arm"].shape[1] == 9 * 4
    assert list(ps.figures[[0, 60, 110, 160]]) == ["C-1", "HOLD", "C-2", "C-1"]
    # the MFCC frames are averaged over each output frame (time column ~ frame time)
    assert np.allclose(ps.music[:, 0], ps.times + 0.015, atol=0.01)
    hold = ps.parts["left_arm"][55:95, :12]
    assert np.ptp(hold, axis=0).max() < 1e-9  # HOLD keeps the pose
    moving = ps.parts["left_arm"][105:145, :12]
    assert np.ptp(moving, axis=0).max() > 0.05
    # a figure naming no take is danced with its label's first take
    perf.figures[2].take = None
    again = dsc.piece_streams(corpus, perf, mfcc, 100.0, fps=25.0)
    assert np.allclose(again.motion, ps.motion)
    # a take the corpus does not have: no streams
    perf.figures[0].take = "C-7-1"
    perf.figures[0].label = "C-7"
    corpus.takes["C-7"] = []
    assert dsc.piece_streams(corpus, perf, mfcc, 100.0) is None


def test_discover_cli_bad_input(tmp_path):
    r = subprocess.run([sys.executable, "-m", "livedance", "discover", str(tmp_path / "nope")],
                       capture_output=True, text=True)
    assert r.returncode == 2
    assert r.stderr.strip().count("\n") == 0 and "not a directory" in r.stderr
    r = subprocess.run([sys.executable, "-m", "livedance", "discover", str(tmp_path),
                        "--branches", "9-2"], capture_output=True, text=True)
    assert r.returncode == 2 and "--branches" in r.stderr


def test_discover_cli_on_the_shared_corpus(shared_data, tmp_path):
    out = tmp_path / "t.json"
    r = subprocess.run([sys.executable, "-m", "livedance", "discover",
                        str(shared_data / "choreonet"), "--style", "T", "--branches", "2-4",
                        "--shifts", "40", "--json", str(out), "--plots", str(tmp_path / "p")],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "co-occurrence music x motion" in r.stdout
    res = json.loads(out.read_text())["T"]
    assert res["pieces"] == ["T-2", "T-7"]
    mot = res["streams"]["motion"]
    assert mot["branches"] in (2, 3, 4)
    # the discovered motion patterns say more about the expert's figures than chance
    assert mot["figures"]["nmi"] > 2 * mot["figures"]["nmi_chance"]
    assert (tmp_path / "p" / "T_fitness.png").stat().st_size > 1000
    r = subprocess.run([sys.executable, "-m", "livedance", "discover",
                        str(shared_data / "choreonet"), "--style", "W"],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "no danced piece" in r.stderr


def test_from_alignment_is_the_segmental_m_step():
    from livedance.learn.hmm import LeftToRightHMM

    rng = np.random.default_rng(0)
    parts = [rng.normal(m, 0.5, (n, 2)) for m, n in ((0.0, 40), (5.0, 20))]
    h = LeftToRightHMM.from_alignment(parts, 10, emission="gmm", n_mix=1, min_covar=1e-3)
    assert np.allclose(h.means_[:, 0], [p.mean(0) for p in parts])
    assert np.allclose(np.diag(h.transmat_)[0], 1 - 10 / 40)  # ten visits of 40 frames
    assert np.isfinite(h.score(np.concatenate(parts)))
    with pytest.raises(ValueError):
        LeftToRightHMM.from_alignment([parts[0], parts[0][:0]], 1, emission="gmm")
