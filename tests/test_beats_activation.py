"""The learned causal beat/downbeat activation: behaviour, streaming, training, weight files."""

from __future__ import annotations

import json

import numpy as np
import pytest

from livedance.audio.activation import BeatActivation, beat_targets, default_weights_path
from livedance.audio.beats import OfflineBeatTracker, OnlineBeatTracker
from livedance.audio.onset import OnsetFeatures
from livedance.audio.synth import click_track, make_tune
from livedance.errors import LivedanceError
from livedance.stream import check_streaming


@pytest.fixture(scope="module")
def shipped() -> BeatActivation:
    return BeatActivation.load()


def onsets(y: np.ndarray, sr: int) -> np.ndarray:
    return OnsetFeatures(sr, harm_window=20, bands=True).process(y)


def local_peaks(a: np.ndarray, thresh: float) -> np.ndarray:
    return np.nonzero((a > np.roll(a, 1)) & (a >= np.roll(a, -1)) & (a > thresh))[0]


@pytest.mark.parametrize("bpm,meter", [(72, 3), (120, 4), (170, 4)])
def test_activation_peaks_on_clicks(shipped, bpm, meter):
    t = click_track(bpm, meter, duration=14.0, sr=22050)
    P = shipped.predict(onsets(t.y, t.sr))
    act = P.sum(axis=1)
    fps = shipped.fps_
    beat_f = np.round(t.beats * fps).astype(int)
    on = np.zeros(len(act), bool)  # within 2 frames (40 ms) of a click
    for d in (-2, -1, 0, 1, 2):
        on[np.clip(beat_f + d, 0, len(act) - 1)] = True
    # nearly every beat has a strong peak within a frame, and nothing strong lies elsewhere
    peak_near = [act[max(f - 1, 0):f + 2].max() for f in beat_f[2:]]
    assert np.mean(np.asarray(peak_near) > 0.3) > 0.9
    assert act[~on].max() < 0.5 * np.median(peak_near)
    pk = local_peaks(act, 0.3)
    assert np.all(on[pk])


def test_activation_peaks_on_tune_beats(shipped):
    t = make_tune(110, 4, bars=10, sr=44100, seed=11)
    act = shipped.predict(onsets(t.y, t.sr)).sum(axis=1)
    beat_f = np.round(t.beats * shipped.fps_).astype(int)
    near = np.array([act[f - 1:f + 2].max() for f in beat_f[1:]])
    # an eighth-note hi-hat sits halfway between beats: the beat frames must stand out
    mid = np.round((t.beats[1:-1] + np.diff(t.beats)[1:] / 2) * shipped.fps_).astype(int)
    between = np.array([act[f - 1:f + 2].max() for f in mid])
    assert np.median(near) > 3 * np.median(between)


@pytest.mark.parametrize("sr", [22050, 44100])
def test_online_equals_offline_for_block_sizes(shipped, sr):
    t = make_tune(128, 3, bars=8, sr=sr, seed=5)
    F = onsets(t.y, sr)
    whole = shipped.predict(F)
    for bs in (100, 512, 2048, 10000):
        of = OnsetFeatures(sr, harm_window=20, bands=True)
        shipped.reset()
        got = [shipped.process_online(of.process_online(t.y[i:i + bs]))
               for i in range(0, len(t.y), bs)]
        got.append(shipped.process_online(of.finish()))
        np.testing.assert_allclose(np.concatenate(got), whole, atol=1e-5)
    assert whole.shape == (len(whole), 2) and np.all((whole >= 0) & (whole <= 1))

    def close(a, b):  # batches of another size: equal to float32 rounding
        return a.shape == b.shape and np.allclose(a, b, rtol=0.0, atol=1e-5)

    # the activation is a stage: frames streamed in blocks give the whole stream's output,
    # which is predict()'s
    same = check_streaming(BeatActivation.load, F, (1, 7, 64, 512), close)
    assert all(same.values()), same
    assert close(BeatActivation.load().process(F), whole)
    shipped.reset()  # the tracker's per-row path gives the same probabilities
    rows = [r for i in range(0, len(F), 3) for r in shipped.process_rows(F[i:i + 3])]
    np.testing.assert_allclose(np.array(rows), whole, atol=1e-5)


def test_causal_future_does_not_change_the_past(shipped):
    t = make_tune(100, 4, bars=6, sr=22050, seed=2)
    F = onsets(t.y, t.sr)
    a = shipped.predict(F)
    G = F.copy()
    G[300:] = np.random.default_rng(0).random(G[300:].shape)  # change the future only
    np.testing.assert_array_equal(shipped.predict(G)[:300], a[:300])


def test_trackers_use_the_learned_activation_by_default():
    t = click_track(100, 4, duration=12.0, sr=22050)
    on, off = OnlineBeatTracker(t.sr), OfflineBeatTracker(t.sr)
    assert on.act_ is not None and on.act_.causal
    assert off.act_ is not None and not off.act_.causal  # the offline one looks ahead
    with pytest.raises(ValueError, match="causal"):
        OnlineBeatTracker(t.sr, activation=default_weights_path(offline=True))
    # the look-ahead model sees the future: predict() only
    with pytest.raises(ValueError, match="looks ahead"):
        off.act_.features(onsets(t.y, t.sr)[:10])
    cues = OnlineBeatTracker(t.sr, activation=None)
    assert cues.act_ is None and cues.track(t.y).beats.size > 10
    r = off.process(t.y)
    assert r.onset.shape[1] == 3  # the result keeps the three onset cues
    assert abs(r.tempo - 100) < 3


def test_targets_and_fit_score_save_load(tmp_path):
    fps = 50.0
    T = beat_targets(100, fps, np.array([0.2, 1.0]), np.array([1, 2]))
    np.testing.assert_allclose(T.sum(axis=1), 1.0)
    assert T[10, 2] == 1.0 and T[50, 1] == 1.0 and T[9, 2] == 0.5 and T[30, 0] == 1.0
    tracks = [click_track(bpm, m, duration=8.0, sr=22050) for bpm, m in
              ((90, 3), (120, 4), (150, 4), (100, 3))]
    F = [onsets(t.y, t.sr) for t in tracks]
    B = [(t.beats, t.beat_in_bar) for t in tracks]
    m = BeatActivation(lags=(0, 1, 2), hidden=(8,), epochs=40, batch_size=64, seed=1)
    m.fit(F[:3], B[:3], validation=(F[3:], B[3:]))
    # better than the best constant predictor (the class frequencies) on the unseen track
    Tv = beat_targets(len(F[3]), fps, *B[3])
    prior = np.concatenate([beat_targets(len(f), fps, *b) for f, b in zip(F[:3], B[:3])])
    prior = prior.mean(axis=0)
    const = float((Tv * np.log(prior)).sum(axis=1).mean())
    assert m.score(F[3:], B[3:]) > const
    p = tmp_path / "w.npz"
    m.save(p)
    m2 = BeatActivation.load(p)
    np.testing.assert_array_equal(m2.predict(F[3]), m.predict(F[3]))


def _rewrite(src, dst, **change):
    with np.load(src, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    for k, v in change.items():
        if v is None:
            arrays.pop(k)
        else:
            arrays[k] = v
    np.savez(dst, **arrays)


def test_bad_weight_files_give_one_line_errors(tmp_path):
    src = default_weights_path()
    with np.load(src, allow_pickle=False) as z:
        meta = json.loads(str(z["meta"]))
        W0 = z["W0"]
    cases = {}
    (tmp_path / "garbage.npz").write_bytes(b"this is not a weight file")
    cases["garbage.npz"] = "not a beat activation weight file"
    cases["missing.npz"] = "no such file"
    _rewrite(src, tmp_path / "shape.npz", W0=W0[:-1])
    cases["shape.npz"] = "layer 0 has shape"
    nan = W0.copy()
    nan[0, 0] = np.nan
    _rewrite(src, tmp_path / "nan.npz", W0=nan)
    cases["nan.npz"] = "non-finite"
    _rewrite(src, tmp_path / "nolayer.npz", W1=None)
    cases["nolayer.npz"] = "missing"
    _rewrite(src, tmp_path / "tag.npz", meta=np.array(json.dumps({**meta, "format": "x"})))
    cases["tag.npz"] = "wrong format tag"
    _rewrite(src, tmp_path / "ver.npz", meta=np.array(json.dumps({**meta, "version": 99})))
    cases["ver.npz"] = "unsupported version"
    obj = np.array([{"a": 1}], dtype=object)
    np.savez(tmp_path / "pickled.npz", meta=obj)
    cases["pickled.npz"] = "not a beat activation weight file"
    for name, what in cases.items():
        with pytest.raises(LivedanceError) as e:
            BeatActivation.load(tmp_path / name)
        msg = str(e.value)
        assert "\n" not in msg and name in msg and what in msg, msg
    with pytest.raises(LivedanceError):
        OnlineBeatTracker(22050, activation=tmp_path / "garbage.npz")


def test_shipped_weights_are_small_and_packaged():
    p = default_weights_path()
    q = default_weights_path(offline=True)
    b = default_weights_path(bar=True)
    assert p.is_file() and q.is_file() and b.is_file()
    assert p.stat().st_size + q.stat().st_size + b.stat().st_size < 2_000_000
    from pathlib import Path

    import tomllib

    pp = Path(__file__).resolve().parents[1] / "pyproject.toml"
    if pp.exists():
        data = tomllib.loads(pp.read_text())["tool"]["setuptools"]["package-data"]["livedance"]
        assert "audio/models/*.npz" in data


def test_delayed_targets_and_version_1_files(tmp_path):
    T = beat_targets(50, 50.0, np.array([0.2]), np.array([1]))
    m = BeatActivation(target_delay=5)
    Td = m._targets(50, 50.0, np.array([0.2]), np.array([1]))
    np.testing.assert_array_equal(Td[5:], T[:-5])  # row t is the target of frame t - 5
    assert np.all(Td[:5, 0] == 1.0)
    # version 1 files (before target_delay) still load, with no delay
    src = default_weights_path()
    with np.load(src, allow_pickle=False) as z:
        meta = json.loads(str(z["meta"]))
    meta.pop("target_delay", None)
    _rewrite(src, tmp_path / "v1.npz", meta=np.array(json.dumps({**meta, "version": 1})))
    assert BeatActivation.load(tmp_path / "v1.npz").target_delay == 0


def test_bar_activation_shares_the_beat_models_features(shipped):
    bar = BeatActivation.load(default_weights_path(bar=True))
    assert bar.causal and bar.target_delay > 0 and bar.shares_base(shipped)
    t = make_tune(120, 4, bars=6, sr=22050, seed=2)
    F = onsets(t.y, t.sr)
    own = bar.predict(F)
    beat = BeatActivation.load()
    beat.keep_history(max(bar.lags))
    got = []
    cuts = list(range(0, 30, 3)) + list(range(30, len(F) + 1))  # 3 frames, then one by one
    for i, j in zip(cuts[:-1], cuts[1:]):
        beat.process_rows(F[i:j])
        got += bar.process_rows_from(beat, j - i)
    np.testing.assert_allclose(np.array(got), own, atol=1e-5)
    # the online tracker uses it by default (the offline one looks ahead already)
    on, off = OnlineBeatTracker(22050), OfflineBeatTracker(22050)
    assert on.bact_ is not None and on.act_obs_.bar_shared and off.bact_ is None
    with pytest.raises(ValueError, match="target_delay"):
        OnlineBeatTracker(22050, bar_activation=default_weights_path())  # no delay


def test_tune_bar_lines_lock_sooner_with_the_bar_activation():
    # make_tune: kick on beats 1 and 3 (softer on 3), chords change on the bar line; without
    # the delayed bar-line evidence the online tracker kept the bar line on beat 3 for bars
    firsts = {}
    for bar in ("auto", None):
        firsts[bar] = []
        for bpm, bars, sr, seed in ((120, 14, 22050, 3), (150, 9, 22050, 4),
                                    (132, 12, 44100, 6), (100, 10, 22050, 7)):
            t = make_tune(bpm, 4, bars=bars, sr=sr, seed=seed)
            r = OnlineBeatTracker(sr, bar_activation=bar).track(t.y)
            r_b = r.beats[r.beats < t.beats[-1] + 0.035]
            near = np.abs(r_b[:, None] - t.beats[None, :]).argmin(axis=1)
            assert np.all(np.abs(r_b - t.beats[near])[4:] < 0.07)
            ok = r.beat_in_bar[:len(r_b)] == t.beat_in_bar[near]
            firsts[bar].append(next(i for i in range(len(ok) + 1) if ok[i:].all()))
    # every label right from the fifth bar on, and sooner than without it
    assert max(firsts["auto"]) <= 16 and sum(firsts["auto"]) < sum(firsts[None]), firsts
