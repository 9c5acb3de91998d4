"""Learning models and choreography synthesis on synthetic performances (small, fast)."""

from __future__ import annotations

import json
import zipfile

import numpy as np
import pytest

from livedance.errors import LivedanceError
from livedance.learn.beatsource import halve
from livedance.learn.choreo import ChoreographyModel
from livedance.learn.dance import DanceFigureModels, mean_trajectory
from livedance.learn.decode import SCENARIOS, boundaries
from livedance.learn.exchange import ExchangeableFigures, dtw_scores, spectral_clusters
from livedance.learn.hmm import (
    LeftToRightHMM,
    span_logliks,
    stack_models,
    stacked_frame_loglik,
)
from livedance.learn.model import train_model
from livedance.learn.modelfile import load_model, save_model
from livedance.learn.song import SongAnalysis, with_style
from livedance.learn.synthetic import synthetic_songs


def _seqs(rng, n=5, d=4, states=3):
    return [np.concatenate([rng.normal(3 * k, 1, (int(rng.integers(15, 30)), d))
                            for k in range(states)]) for _ in range(n)]


@pytest.mark.parametrize("emission", ["gaussian", "gmm"])
def test_hmm_topology_score_matches_hmmlearn(emission):
    rng = np.random.default_rng(0)
    seqs = _seqs(rng)
    m = LeftToRightHMM(3, emission=emission, n_mix=2, skip=True, n_iter=5).fit(seqs)
    A = m.transmat_
    assert np.allclose(np.tril(A, -1), 0) and np.allclose(np.triu(A, 3), 0)  # left-to-right
    assert m.startprob_[0] == pytest.approx(1.0)
    ref = m._hmmlearn_model().score(seqs[0])
    assert m.score(seqs[0]) == pytest.approx(ref, rel=1e-9)
    # the state means follow the segments of the data (uniform-segmentation init + EM)
    mu = m.means_[:, 0, 0] if emission == "gaussian" else (m.weights_ * m.means_[:, :, 0]).sum(1)
    assert np.all(np.diff(mu) > 1.5)
    again = LeftToRightHMM.from_arrays(m.to_arrays())
    assert again.score(seqs[1]) == pytest.approx(m.score(seqs[1]))


def test_span_logliks_equal_single_scores():
    rng = np.random.default_rng(1)
    seqs = _seqs(rng)
    ms = [LeftToRightHMM(3, "gmm", n_mix=1, skip=True, n_iter=2).fit(seqs),
          LeftToRightHMM(2, "gmm", n_mix=2, n_iter=2).fit(seqs)]
    X = seqs[0]
    logA, logpi, last = stack_models(ms)
    sp = span_logliks(stacked_frame_loglik(ms, X), logA, logpi, last, np.array([0, 7]), len(X))
    for k, m in enumerate(ms):
        assert sp[0, k, len(X) - 1] == pytest.approx(m.score_end(X))
        assert sp[1, k, 19] == pytest.approx(m.score_end(X[7:27]))
    assert np.isneginf(sp[1, 0, len(X) - 1])  # runs past the end


def test_min_covar_keeps_degenerate_data_proper():
    X = np.zeros((40, 3))  # constant features: variances would collapse
    m = LeftToRightHMM(2, "gmm", n_mix=2, min_covar=1e-2).fit([X, X])
    assert np.all(m.covars_ >= 1e-2 - 1e-12) and np.isfinite(m.score(X))


def test_choreography_model_bigram_and_durations():
    seqs = [[("C-1", 4), ("C-2", 8), ("C-1", 4), ("C-2", 8)], [("C-1", 4), ("C-2", 8)],
            [("W-1", 3), ("W-2", 6)]]
    c = ChoreographyModel(alpha=0.1).fit(seqs, ["C", "C", "W"])
    i1, i2, w1 = c.index(["C-1", "C-2", "W-1"])
    T = np.exp(c.log_trans_)
    assert np.allclose(T.sum(axis=1), 1.0)
    assert T[i1, i2] > 0.9 and T[i1, w1] < 1e-6  # the other style is (almost) impossible
    pi_c = np.exp(c.log_init_[c.index(c.style_labels("C"))])
    assert np.exp(c.log_init_[i1]) / pi_c.sum() > 0.9
    d = list(c.durations_)
    assert np.exp(c.log_dur_[i2, d.index(8)]) > 0.5
    assert np.isneginf(c.log_dur_[i1, d.index(3)])  # 3 beats never seen in this style


def test_dtw_and_spectral_clusters_find_two_melodies():
    rng = np.random.default_rng(2)
    a, b = rng.normal(0, 1, (10, 12)), rng.normal(0, 1, (10, 12))
    mats = np.stack([(a if k % 2 else b) + 0.1 * rng.normal(size=(10, 12)) for k in range(12)])
    S = dtw_scores(mats)
    assert np.allclose(S, S.T) and np.allclose(np.diag(S), 0)
    lab, k, sil = spectral_clusters(S, 5)
    assert k == 2 and sil > 0.5
    assert len(set(lab[::2])) == 1 and len(set(lab[1::2])) == 1 and lab[0] != lab[1]


def test_exchangeable_groups_follow_shared_melodies():
    rng = np.random.default_rng(3)
    a, b = rng.normal(0, 1, (10, 12)), rng.normal(0, 1, (10, 12))
    # figures are danced on melody a, X-3 on melody b
    labs = ["X-1", "X-3", "X-2", "X-3"] * 4
    mats = [(a if lab != "X-3" else b) + 0.1 * rng.normal(size=(10, 12)) for lab in labs]
    x = ExchangeableFigures(min_lift=1.2).fit([(mats, labs)])
    assert x.exchangeable("X-1", "X-2") and not x.exchangeable("X-1", "X-3")
    assert set(x.group("X-3")) == {"X-3"}


def test_dance_figure_states_from_saturation_and_generation():
    rng = np.random.default_rng(4)
    # 4 clearly different postures per take: the log-likelihood saturates at 4 states
    takes = [np.concatenate([rng.normal(5 * k, 0.3, (20, 3)) for k in range(4)])
             for _ in range(3)]
    h = DanceFigureModels(candidates=(2, 3, 4, 6, 8), saturation=0.95).fit({"C-1": takes})
    assert h.n_states_[0] == 4
    curve = h.curves_[0]
    assert curve[2] > curve[1] > curve[0]
    mt = mean_trajectory([np.linspace(0, 1, 10)[:, None], np.linspace(0, 1, 30)[:, None]])
    assert mt.shape == (20, 1) and np.allclose(mt[:, 0], np.linspace(0, 1, 20))


def test_models_learn_figures_and_style_from_music(trained):
    model, test = trained
    for s in test:
        p = s.perf
        st, conf = model.classify(s.mfcc)
        assert st == p.style and conf > 0.8
        ref = [(f.label, f.start_beat, f.n_beats) for f in p.figures]
        end = p.figures[-1].end_beat
        got = {}
        for sc in SCENARIOS:
            segs = model.choreograph(s.X, p.beats, p.beat_in_bar, st, sc, seed=1, start=0,
                                     end=end)
            # contiguous, on the lattice, covering the span
            assert segs[0].start_beat == 0 and segs[-1].end_beat == end
            assert all(a.end_beat == b.start_beat for a, b in zip(segs, segs[1:], strict=False))
            assert all(2 <= g.n_beats <= 16 for g in segs)
            assert all(g.start_beat % p.meter == 0 for g in segs)
            hyp = [(g.label, g.start_beat, g.n_beats) for g in segs]
            got[sc] = sum(h in ref for h in hyp) / len(ref)
        assert got["best"] == 1.0 and got["acoustic"] > 0.9
        assert got["transition"] < 0.7  # ignores the music


def test_scenarios_are_seeded(trained):
    model, test = trained
    p = test[0].perf
    for sc in ("likely", "exchangeable", "transition"):
        a = model.choreograph(test[0].X, p.beats, p.beat_in_bar, p.style, sc, seed=5)
        b = model.choreograph(test[0].X, p.beats, p.beat_in_bar, p.style, sc, seed=5)
        assert a == b
    walks = {tuple(g.label for g in model.choreograph(test[0].X, p.beats, p.beat_in_bar,
                                                      p.style, "transition", seed=k))
             for k in range(4)}
    assert len(walks) > 1


def test_boundaries_offsets():
    nodes = boundaries(4, 3, 20, {0, 2})
    assert list(nodes) == [3, 5, 7, 9, 11, 13, 15, 17, 19, 20]


def test_model_file_roundtrip_and_validation(trained, tmp_path):
    model, test = trained
    path = tmp_path / "m.ldm"
    size = save_model(model, path)
    assert size == path.stat().st_size
    with zipfile.ZipFile(path) as z:
        assert all(n.endswith(".npy") for n in z.namelist())
        meta = json.loads(np.load(z.open("__meta__.npy"), allow_pickle=False).tobytes())
    assert meta["format"] == "livedance-model" and meta["version"] == 2
    again = load_model(path)
    p = test[0].perf
    for sc in ("best", "exchangeable"):
        a = model.choreograph(test[0].X, p.beats, p.beat_in_bar, p.style, sc, seed=2)
        b = again.choreograph(test[0].X, p.beats, p.beat_in_bar, p.style, sc, seed=2)
        assert a == b
    # truncated
    bad = tmp_path / "trunc.ldm"
    bad.write_bytes(path.read_bytes()[: size // 2])
    with pytest.raises(LivedanceError, match="trunc.ldm"):
        load_model(bad)
    # wrong file
    wrong = tmp_path / "wrong.ldm"
    wrong.write_bytes(b"hello, not a model")
    with pytest.raises(LivedanceError, match="not a livedance model"):
        load_model(wrong)
    # tampered: one array changed, archive otherwise valid
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["c.log_init"] = arrays["c.log_init"] + 0.1
    tam = tmp_path / "tampered.ldm"
    with open(tam, "wb") as fh:
        np.savez(fh, **arrays)
    with pytest.raises(LivedanceError, match="checksum"):
        load_model(tam)
    # other npz
    other = tmp_path / "other.ldm"
    with open(other, "wb") as fh:
        np.savez(fh, a=np.zeros(3))
    with pytest.raises(LivedanceError, match="no metadata"):
        load_model(other)


def test_motion_models_survive_the_model_file(tmp_path):
    """H^d trained on grid features maps back to generator figures, also after save/load."""
    from livedance.motion.skeleton import canonical_skeleton
    from livedance.motion.synthesize import FRAMES_PER_BEAT, MotionGenerator, dance_features

    rng = np.random.default_rng(5)
    sk = canonical_skeleton()
    songs = synthetic_songs(n_songs=2, figures_per_song=6, seed=3)
    trajs, feats = {}, {}
    n = 4 * FRAMES_PER_BEAT
    for k, lab in enumerate(["C-1", "C-2"]):
        for _ in range(3):
            x = np.zeros((n, sk.n_dof))
            x[:, 1] = sk.hip_height() + 0.02 * np.sin(np.linspace(0, 8 * np.pi, n))
            x[:, 10] = (k + 1) * 0.3 * np.sin(np.linspace(0, 4 * np.pi, n))
            x += 0.001 * rng.normal(size=x.shape)
            trajs.setdefault(lab, []).append(x)
            feats.setdefault(lab, []).append(dance_features(x))
    model = train_model(songs, {"hd_components": 3}, dance_features=feats,
                        dance_trajectories=trajs)
    model.info["skeleton"] = sk.to_dict()
    save_model(model, tmp_path / "hd.ldm")
    again = load_model(tmp_path / "hd.ldm")
    mo, ma = model.motions(), again.motions()
    assert set(mo) == {"C-1", "C-2"} and mo["C-1"].n_beats == 4
    for lab in mo:
        np.testing.assert_allclose(ma[lab].means, mo[lab].means)
        np.testing.assert_allclose(ma[lab].mean_traj, mo[lab].mean_traj)
    beats = np.arange(0, 10, 0.5)
    out = MotionGenerator(again.skeleton(), ma, variation=0.0).generate(
        [("C-1", 0, 4), ("C-2", 4, 4)], beats)
    assert out.angles.shape == (240, sk.n_dof) and np.isfinite(out.angles).all()


def test_trigram_token_passing_equals_viterbi_on_a_bigram(trained):
    model, test = trained
    p = test[0].perf
    lat = model.lattice(test[0].X, p.beats, p.beat_in_bar, p.style, 0, p.figures[-1].end_beat)
    N = lat.n_labels
    tri = np.full((N + 1, N + 1, N), -np.inf)
    tri[:, :N] = lat.log_trans[None]  # P(k | h, i) = a(i, k): a bigram written as a trigram
    tri[N, :N] = lat.log_trans
    tri[N, N] = lat.log_init
    assert lat.viterbi_trigram(tri) == lat.viterbi()


def test_trigram_model_decodes(trained):
    _, test = trained
    songs = synthetic_songs(n_songs=5, n_figures=4, figures_per_song=12, seed=0)
    model = train_model([s for s in songs if not s.perf.id.endswith("4")], {"ngram_order": 3})
    s = test[0]
    p = s.perf
    segs = model.choreograph(s.X, p.beats, p.beat_in_bar, p.style, "best", start=0,
                             end=p.figures[-1].end_beat)
    ref = [(f.label, f.start_beat, f.n_beats) for f in p.figures]
    assert [(g.label, g.start_beat, g.n_beats) for g in segs] == ref


def test_span_end_off_the_grid_still_decodes(trained):
    """The song may end between grid nodes: the path stops at the last reachable node."""
    model, test = trained
    p = test[0].perf
    end = p.figures[-1].end_beat
    for sc in SCENARIOS:
        segs = model.choreograph(test[0].X, p.beats, p.beat_in_bar, p.style, sc, seed=0,
                                 start=0, end=end + 1)
        assert segs and segs[-1].end_beat == end


def test_given_segmentation_decodes_labels_only(trained):
    model, test = trained
    s = test[0]
    p = s.perf
    seg = np.array([f.start_beat for f in p.figures] + [p.figures[-1].end_beat])
    lat = model.lattice(s.X, p.beats, p.beat_in_bar, p.style, 0, int(seg[-1]), segments=seg)
    for sc in SCENARIOS:
        out = lat.decode(sc, np.random.default_rng(0), model.groups(lat.labels))
        assert [g.start_beat for g in out] == list(seg[:-1])
    best = lat.decode("best", np.random.default_rng(0))
    assert [g.label for g in best] == [f.label for f in p.figures]


def test_music_only_songs_train_the_style_classifier_alone():
    """A piece of known style whose choreography does not fit its music (ChoreoNet's T-5)
    still teaches the style classifier; it is classified in cross-validation but not
    choreographed or scored."""
    from dataclasses import replace

    from livedance.learn.evaluation import cross_validate

    songs = synthetic_songs(n_songs=4, styles=("C", "W", "T"), n_figures=3,
                            figures_per_song=8, seed=2)
    songs = [s if s.perf.style != "T" else replace(s, perf=replace(s.perf, figures=[]))
             for s in songs]
    train = [s for s in songs if not s.perf.id.endswith("3")]
    model = train_model(train)
    assert model.style.styles_ == ["C", "T", "W"]
    assert model.style_labels("T") == [] and model.style_labels("C")
    assert model.info["style_only_songs"] == ["T0", "T1", "T2"]
    held = next(s for s in songs if s.perf.id == "T3")
    assert model.classify(held.mfcc)[0] == "T"
    res = cross_validate(songs, folds=2, scenarios=("best",))
    assert res["n_songs"] == 8 and res["n_style_songs"] == 12
    assert res["style"]["styles"] == ["C", "T", "W"]
    assert sum(map(sum, res["style"]["confusion"])) == 12
    scored = [r for r in res["per_song"] if not r.get("style_only")]
    assert len(scored) == 8 and res["scenarios"]["best"]["measures"] == sum(
        r["measures"] for r in scored)


def test_style_confidence_is_low_for_unfamiliar_sound(trained, tmp_path):
    """A window unlike any training music (a constant far-off MFCC vector, as a steady tone
    gives) gets a low confidence and familiarity; held-out music keeps a high one; the floor
    survives the model file."""
    model, test = trained
    s = test[0]
    assert model.style.familiarity(s.mfcc) > 0.8
    odd = np.tile(model.style.mean_ + 25 * model.style.scale_, (len(s.mfcc), 1)).astype(np.float32)
    st, conf, _ = model.style.predict(odd)
    assert model.style.familiarity(odd) < 0.1 and conf < 0.1
    save_model(model, tmp_path / "m.ldm")
    back = load_model(tmp_path / "m.ldm")
    assert back.style.floor_ == pytest.approx(model.style.floor_)
    assert back.style.predict(odd)[1] == pytest.approx(conf)


def test_rhythm_weight_can_be_set_per_call(trained):
    """``predict(…, rhythm_weight=w)`` adds ``w`` × the tempo-and-meter scores to the MFCC
    scores (0: MFCC only), whatever the weight fitted."""
    model, test = trained
    s = test[0]
    p = s.perf
    clf = model.style
    _, _, mfcc_only = clf.predict(s.mfcc)
    rh = clf.rhythm_scores(p.beats, p.beat_in_bar)
    assert np.any(rh != 0)
    for w in (0.0, 1.0, 2.5):
        _, _, tot = clf.predict(s.mfcc, p.beats, p.beat_in_bar, rhythm_weight=w)
        np.testing.assert_allclose(tot, mfcc_only + w * rh, atol=1e-9)
    assert model.classify(s.mfcc, p.beats, p.beat_in_bar, 2.5)[0] == \
        clf.styles_[int(np.argmax(mfcc_only + 2.5 * rh))]


def test_a_song_tracked_at_double_its_styles_tempo_is_danced_on_every_other_beat(model):
    """Offline as live (docs/live.md, "The tempo octave"): a rumba on beats tracked at 150
    BPM is danced on every other one, the set heard more strongly; a cha-cha on all."""
    t = 0.4 * np.arange(40)
    bib = np.arange(40) % 4 + 1
    strength = np.where(np.arange(40) % 2 == 1, 0.9, 0.2)  # the odd beats are the music's
    song = SongAnalysis("x.wav", np.zeros(22050 * 17, np.float32), 22050, t, bib, "", 0.0, {},
                        bib, t, strength)
    r = with_style(song, model, "R")
    assert np.allclose(r.beats, t[1::2]) and len(r.beat_in_bar) == len(r.beats)
    assert set(r.beat_in_bar) <= {1, 2, 3, 4}
    c = with_style(r, model, "C")  # from the tracked beats again, not the halved ones
    assert np.allclose(c.beats, t)
    # without strengths: the set of the tracker's first downbeat
    b, bb = halve(t, np.roll(bib, 1), None)
    assert np.allclose(b, t[1::2]) and list(bb[:4]) == [1, 2, 1, 2]
