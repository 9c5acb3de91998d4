"""Objective evaluation of synthesised choreographies (thesis §6.4.1) by cross-validation.

Pieces are split into ``folds`` (by piece, style-stratified); every model is trained on the
other folds and each held-out piece is choreographed over the span its expert choreography
covers, for every scenario.  The style used is the classifier's (a misclassified piece gets
another style's figures, i.e. L3 everywhere).

Assessment unit: the *measure* = a bar of ``meter`` beats counted from the first figure of the
reference choreography (figures span several measures here, so each measure is judged by the
figure covering its first beat).  Levels, as §6.4.1:

- L0 exact: same figure;  L1 exchangeable: synthesised ∈ G(reference), with X fitted on the
  whole corpus;  L2 same piece: both figures occur in one piece of the corpus;  L3 otherwise.

Penalty = Σ level (0–3 per measure); penalty per measure = penalty / measures.
"""

from __future__ import annotations

import time
from collections import defaultdict

import numpy as np

from livedance.learn.decode import SCENARIOS
from livedance.learn.model import (
    SongData,
    beat_labels,
    exchange_pieces,
    song_labels,
    train_model,
)

LEVELS = ("L0", "L1", "L2", "L3")


def fold_assignment(songs: list[SongData], folds: int, seed: int = 0) -> np.ndarray:
    """Fold of each song: styles shuffled (seeded) then dealt round-robin, so every fold
    holds pieces of every style where possible."""
    rng = np.random.default_rng(seed)
    out = np.zeros(len(songs), dtype=int)
    k = 0
    for st in sorted({s.perf.style for s in songs}):
        idx = [i for i, s in enumerate(songs) if s.perf.style == st]
        rng.shuffle(idx)
        for i in idx:
            out[i] = k % folds
            k += 1
    return out


def measure_starts(perf_labels: list[tuple[str, int, int]], meter: int) -> np.ndarray:
    """First beat of every measure of the reference span (``meter`` beats from its start)."""
    start = perf_labels[0][1]
    end = perf_labels[-1][1] + perf_labels[-1][2]
    return np.arange(start, end, meter)


class Assessor:
    """L0–L3 levels against the corpus' reference choreographies."""

    def __init__(self, songs: list[SongData], exchange):
        self.exchange = exchange
        self.pieces_of: dict[str, set[str]] = defaultdict(set)
        for s in songs:
            for lab, _, _ in song_labels(s.perf):
                self.pieces_of[lab].add(s.perf.id)

    def level(self, ref: str, syn: str) -> int:
        if ref == syn:
            return 0
        if self.exchange.exchangeable(ref, syn):
            return 1
        if self.pieces_of.get(ref, set()) & self.pieces_of.get(syn, set()):
            return 2
        return 3


def cross_validate(songs: list[SongData], folds: int = 5, seed: int = 0,
                   scenarios: tuple[str, ...] = SCENARIOS, config: dict | None = None,
                   progress=None, oracle_style: bool = False, n_jobs: int = 1,
                   segmentation: str = "free", lookahead: int | None = None) -> dict:
    """Run the §6.4 evaluation; returns a JSON-ready dict (see :func:`format_report`).

    ``oracle_style``: choreograph with the true style instead of the classifier's (isolates
    the figure models from style errors); ``n_jobs``: processes per fold's training;
    ``segmentation``: ``"free"`` (the decoder places the figure boundaries on the beat
    lattice) or ``"reference"`` (the expert's boundaries are given and only the labels are
    decoded — the thesis' setting, where measures are segmented for both analysis and
    synthesis); ``lookahead``: decode with the streaming
    :class:`~livedance.learn.online.OnlineChoreographer` (figure by figure, each from the music
    up to ``lookahead`` beats after its start) instead of the whole-song decoder.
    """
    from livedance.learn.exchange import ExchangeableFigures
    from livedance.learn.model import DEFAULT_CONFIG
    from livedance.learn.online import OnlineChoreographer

    cfg = dict(DEFAULT_CONFIG)
    cfg.update(config or {})
    danced = [s for s in songs if s.perf.figures]
    extra = [s for s in songs if not s.perf.figures]  # music only: style classification
    folds = max(2, min(folds, len(danced)))
    t0 = time.time()
    ref_x = ExchangeableFigures(n_frames=cfg["x_n_frames"], max_clusters=cfg["x_max_clusters"],
                                min_count=cfg["x_min_count"],
                                min_lift=cfg["x_min_lift"]).fit(exchange_pieces(danced))
    assess = Assessor(danced, ref_x)
    songs = danced + extra
    fold_of = np.concatenate([fold_assignment(danced, folds, seed),
                              fold_assignment(extra, folds, seed + 1)]).astype(int)
    styles = sorted({s.perf.style for s in songs})
    counts = {sc: np.zeros(4, dtype=int) for sc in scenarios}
    pairs: dict[str, list[tuple[str, str, int]]] = {sc: [] for sc in scenarios}
    per_song = []
    style_conf = np.zeros((len(styles), len(styles)), dtype=int)
    win_conf = np.zeros((len(styles), len(styles)), dtype=int)
    train_times = []
    for k in range(folds):
        train = [s for s, f in zip(songs, fold_of, strict=False) if f != k]
        test = [(i, s) for i, (s, f) in enumerate(zip(songs, fold_of, strict=False)) if f == k]
        if not test or not train:
            continue
        t = time.time()
        model = train_model(train, cfg, n_jobs=n_jobs)
        train_times.append(time.time() - t)
        for i, s in test:
            p = s.perf
            # the corpus' beats are annotated: no tracker's octave errors to allow for
            st, conf = model.classify(s.mfcc, p.beats, p.beat_in_bar, octave_error=0.0)
            if st in styles:
                style_conf[styles.index(p.style), styles.index(st)] += 1
            for _, wst, _ in model.style.predict_windows(s.mfcc, 30.0, p.beats, p.beat_in_bar,
                                                         octave_error=0.0):
                if wst in styles:
                    win_conf[styles.index(p.style), styles.index(wst)] += 1
            if not p.figures:
                per_song.append({"song": p.id, "style": p.style, "predicted_style": st,
                                 "style_confidence": round(conf, 3), "fold": int(k),
                                 "style_only": True})
                continue
            if oracle_style:
                st = p.style
            ref = song_labels(p)
            meter = model.meters.get(p.style, int(np.max(p.beat_in_bar)))
            mstarts = measure_starts(ref, meter)
            end = ref[-1][1] + ref[-1][2]
            ref_at = beat_labels(ref, end + 1)[mstarts]
            row = {"song": p.id, "style": p.style, "predicted_style": st,
                   "style_confidence": round(conf, 3), "fold": int(k),
                   "measures": int(len(mstarts)), "penalty": {}}
            decodable = bool(model.style_labels(st))
            lat = None
            if decodable and lookahead is None:  # one lattice for every offline scenario
                segs_ref = None
                if segmentation == "reference":
                    segs_ref = np.array([b for _, b, _ in ref] + [end])
                lat = model.lattice(s.X, p.beats, p.beat_in_bar, st, ref[0][1], end,
                                    segments=segs_ref)
            for sc in scenarios:
                if decodable and lookahead is not None:
                    oc = OnlineChoreographer(model, st, lookahead, sc, seed=seed * 1000 + i)
                    segs = oc.process(s.X, p.beats, p.beat_in_bar, start=ref[0][1], end=end)
                    syn_at = beat_labels([(g.label, g.start_beat, g.n_beats) for g in segs],
                                         end + 1)[mstarts]
                elif decodable:
                    segs = model.choreograph(s.X, p.beats, p.beat_in_bar, st, sc,
                                             seed=seed * 1000 + i, lattice=lat)
                    syn = [(g.label, g.start_beat, g.n_beats) for g in segs]
                    syn_at = beat_labels(syn, end + 1)[mstarts]
                else:
                    syn_at = np.full(len(mstarts), "", dtype=object)
                lv = np.array([assess.level(r, h)
                               for r, h in zip(ref_at, syn_at, strict=True)], dtype=int)
                counts[sc] += np.bincount(lv, minlength=4)
                pairs[sc] += [(r, h, int(v)) for r, h, v in zip(ref_at, syn_at, lv, strict=False)]
                row["penalty"][sc] = int(lv.sum())
            per_song.append(row)
        if progress:
            progress(k)
    result = {"folds": folds, "seed": seed, "n_songs": len(danced),
              "n_style_songs": len(songs), "oracle_style": oracle_style,
              "segmentation": segmentation, "lookahead": lookahead,
              "unit": "measure (bar of meter beats from the reference's first figure)",
              "scenarios": {}, "per_song": per_song,
              "train_seconds_per_fold": [round(x, 2) for x in train_times],
              "seconds": round(time.time() - t0, 1),
              "exchangeable_group_size": float(ref_x.indicator_.sum(axis=1).mean())}
    for sc in scenarios:
        c = counts[sc]
        n = int(c.sum())
        pen = int((c * np.arange(4)).sum())
        result["scenarios"][sc] = {
            "L0": int(c[0]), "L1": int(c[1]), "L2": int(c[2]), "L3": int(c[3]),
            "measures": n, "penalty": pen,
            "penalty_per_measure": round(pen / max(n, 1), 4),
            "L0_L2_percent": round(float(100.0 * (n - c[3]) / max(n, 1)), 2),
        }
    acc = np.trace(style_conf) / max(style_conf.sum(), 1)
    wacc = np.trace(win_conf) / max(win_conf.sum(), 1)
    result["style"] = {"styles": styles, "accuracy": round(float(acc), 4),
                       "confusion": style_conf.tolist(),
                       "window_30s_accuracy": round(float(wacc), 4),
                       "window_confusion": win_conf.tolist()}
    result["_pairs"] = pairs
    return result


def format_report(res: dict) -> str:
    """The evaluation table as text."""
    extra = res.get("n_style_songs", res["n_songs"]) - res["n_songs"]
    more = f" (+{extra} music-only for style)" if extra else ""
    lines = [f"cross-validation: {res['folds']} folds by piece, {res['n_songs']} pieces{more}; "
             f"unit = {res['unit']}; style = "
             f"{'true' if res.get('oracle_style') else 'classified'}; figure boundaries = "
             f"{res.get('segmentation', 'free')}"
             + (f"; online, {res['lookahead']} beats of lookahead"
                if res.get("lookahead") is not None else ""),
             f"{'scenario':<13}{'L0':>6}{'L1':>6}{'L2':>6}{'L3':>6}{'L0-L2 %':>9}"
             f"{'penalty':>9}{'per measure':>13}"]
    for sc, r in res["scenarios"].items():
        lines.append(f"{sc:<13}{r['L0']:>6}{r['L1']:>6}{r['L2']:>6}{r['L3']:>6}"
                     f"{r['L0_L2_percent']:>9.1f}{r['penalty']:>9}"
                     f"{r['penalty_per_measure']:>13.3f}")
    st = res["style"]
    lines.append(f"style accuracy (whole piece): {100 * st['accuracy']:.1f} %; "
                 f"30-s windows: {100 * st['window_30s_accuracy']:.1f} %")
    lines.append("style confusion (rows = true " + " ".join(st["styles"]) + "):")
    for s, row in zip(st["styles"], st["confusion"], strict=False):
        lines.append(f"  {s}: " + " ".join(f"{v:3d}" for v in row))
    lines.append(f"mean exchangeable group size |G_j| = {res['exchangeable_group_size']:.2f}; "
                 f"{res['seconds']:.0f} s in all")
    return "\n".join(lines)


def plot_confusion(pairs: list[tuple[str, str, int]], title: str, path) -> None:
    """Fig. 6.5: reference × synthesised figure counts, coloured by assessment level."""
    from livedance.plots import pyplot, save_figure

    plt = pyplot()
    def natural(lab: str):
        st, _, rest = lab.partition("-")
        return (st, int(rest) if rest.isdigit() else 10**6, rest)

    labels = sorted({r for r, _, _ in pairs} | {h for _, h, _ in pairs if h}, key=natural)
    pos = {lab: i for i, lab in enumerate(labels)}
    n = len(labels)
    cnt = np.zeros((n, n))
    lev = np.full((n, n), 3)
    for r, h, v in pairs:
        if h:
            cnt[pos[r], pos[h]] += 1
            lev[pos[r], pos[h]] = v
    import matplotlib.colors as mcolors

    colours = np.array([mcolors.to_rgb(c) for c in ("#1a9641", "#a6d96a", "#fdae61", "#d7191c")])
    img = np.ones((n, n, 3))
    nz = cnt > 0
    shade = 0.35 + 0.65 * np.log1p(cnt) / max(np.log1p(cnt).max(), 1e-9)
    img[nz] = 1 - shade[nz, None] * (1 - colours[lev[nz]])
    size = max(6.0, min(18.0, 0.12 * n + 3))
    fig, ax = plt.subplots(figsize=(size, size), dpi=100)
    ax.imshow(img, interpolation="nearest")
    ticks = list(labels)  # HOLD stays style-qualified here (R-HOLD ≠ W-HOLD)
    ax.set_xticks(range(n), ticks, rotation=90, fontsize=max(3, 8 - n // 30))
    ax.set_yticks(range(n), ticks, fontsize=max(3, 8 - n // 30))
    ax.set_xlabel("synthesised figure")
    ax.set_ylabel("reference figure")
    from matplotlib.patches import Patch

    ax.legend(handles=[Patch(color=colours[i], label=LEVELS[i]) for i in range(4)],
              loc="upper right", fontsize=8)
    ax.set_title(title)
    save_figure(fig, path)


def plot_levels(res: dict, path) -> None:
    """Fig. 6.6: measures per assessment level for every scenario."""
    from livedance.plots import pyplot, save_figure

    plt = pyplot()
    scs = list(res["scenarios"])
    fig, ax = plt.subplots(figsize=(8, 4), dpi=110)
    w = 0.8 / len(scs)
    for k, sc in enumerate(scs):
        r = res["scenarios"][sc]
        ax.bar(np.arange(4) + (k - (len(scs) - 1) / 2) * w, [r[lv] for lv in LEVELS], w,
               label=f"{sc} (penalty {r['penalty']})")
    ax.set_xticks(range(4), ["L0 exact", "L1 exchangeable", "L2 same piece", "L3 no match"])
    ax.set_ylabel("measures")
    ax.legend(fontsize=8)
    ax.set_title("Assessment levels per synthesis scenario (cf. thesis Fig. 6.6)")
    save_figure(fig, path)


def plot_style_confusion(res: dict, path) -> None:
    from livedance.plots import pyplot, save_figure

    plt = pyplot()
    st = res["style"]
    C = np.array(st["confusion"])
    fig, ax = plt.subplots(figsize=(4.5, 4), dpi=110)
    ax.imshow(C, cmap="Blues")
    for i in range(len(C)):
        for j in range(len(C)):
            ax.text(j, i, str(C[i, j]), ha="center", va="center")
    ax.set_xticks(range(len(C)), st["styles"])
    ax.set_yticks(range(len(C)), st["styles"])
    ax.set_xlabel("predicted style")
    ax.set_ylabel("true style")
    ax.set_title(f"Style classification, accuracy {100 * st['accuracy']:.0f} %")
    save_figure(fig, path)
