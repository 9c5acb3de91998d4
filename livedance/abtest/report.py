"""``abtest report``: thesis Table 6.4 from a kit's answers, with its uncertainty.

A rating ``r`` in −2…2 is for the right clip over the left one (−2 strongly prefer A, the
left; +2 strongly prefer B, the right).  Through the key it becomes a *preference* for the
cell's condition ``b`` over its condition ``a`` (``r`` when ``a`` was on the left, ``−r``
otherwise): Table 6.4's matrix holds the mean preference of every cell (row ``a``, column
``b``; positive: the column's condition was preferred), over all answers given.

* 95 % confidence interval: percentile bootstrap over participants (resample participants
  with replacement, keep all their answers, recompute the cell mean).
* Sign test per cell: over participants, the sign of each one's mean preference in the cell
  (ties dropped), exact two-sided binomial test against 1/2.
* Consistency per participant: each segment seen in both orders agrees when its two
  preferences have the same sign (both "no preference" agree too); with the mean absolute
  difference of the two and the side bias (mean raw rating: > 0 leans to the right clip).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from scipy.stats import binom

from livedance.abtest.manifest import ANSWERS, read_key
from livedance.abtest.server import read_answers
from livedance.errors import LivedanceError, atomic_output


def answers_table(key: dict, records: list[dict]) -> list[dict]:
    """One row per answer: participant, cell, segment, ``left`` side, rating, preference."""
    layout = key["layout_obj"]
    trials = {t.id: t for t in layout.trials}
    segs = {s.index: s for s in layout.segments}
    rows = []
    for rec in records:
        if rec.get("type") != "answer":
            continue
        t = trials.get(rec["trial"])
        if t is None:
            raise LivedanceError(f"answer to trial {rec['trial']!r}, which the key does not have "
                                 f"(answers of another kit?)")
        r = int(rec["rating"])
        rows.append({"participant": rec["participant"], "cell": segs[t.segment].cell,
                     "segment": t.segment, "left": t.left, "rating": r,
                     "pref": r if t.left == "a" else -r})
    return rows


def sign_test(values) -> dict:
    """Exact two-sided sign test of ``values`` against a median of 0 (zeros dropped)."""
    v = np.asarray(values, dtype=float)
    pos, neg = int((v > 0).sum()), int((v < 0).sum())
    n = pos + neg
    p = 1.0 if n == 0 else float(min(1.0, 2.0 * binom.cdf(min(pos, neg), n, 0.5)))
    return {"positive": pos, "negative": neg, "ties": int(len(v) - n), "p": p}


def bootstrap_means(sums: np.ndarray, counts: np.ndarray, n_boot: int, seed: int) -> np.ndarray:
    """Cell means of ``n_boot`` resamples of the participants: ``sums``/``counts`` are
    ``(P, C)`` per participant and cell; returns ``(n_boot, C)`` (NaN where no answer)."""
    P = sums.shape[0]
    rng = np.random.default_rng(seed)
    W = rng.multinomial(P, np.full(P, 1.0 / P), size=n_boot).astype(float)  # (B, P)
    with np.errstate(invalid="ignore", divide="ignore"):
        return (W @ sums) / (W @ counts)


def consistency(rows: list[dict]) -> list[dict]:
    """Per participant: segments answered in both orders, how many agree, and the side bias."""
    out = []
    for p in sorted({r["participant"] for r in rows}):
        mine = [r for r in rows if r["participant"] == p]
        by = {}
        for r in mine:
            by.setdefault(r["segment"], {})[r["left"]] = r["pref"]
        both = [d for d in by.values() if len(d) == 2]
        agree = sum(int(np.sign(d["a"]) == np.sign(d["b"])) for d in both)
        out.append({"participant": p, "answers": len(mine), "both_orders": len(both),
                    "agree": agree,
                    "agreement": agree / len(both) if both else None,
                    "mean_abs_diff": float(np.mean([abs(d["a"] - d["b"]) for d in both]))
                    if both else None,
                    "side_bias": float(np.mean([r["rating"] for r in mine]))})
    return out


def analyse(kit: str | os.PathLike, n_boot: int = 2000, seed: int = 0) -> dict:
    """The report of the kit at ``kit`` as a dict (see the module docstring)."""
    key = read_key(kit)
    table = key["table_obj"]
    recs, _ = read_answers(Path(kit) / ANSWERS)
    rows = answers_table(key, recs)
    names = list(table.conditions)
    parts = sorted({r["participant"] for r in rows})
    started = sorted({r["participant"] for r in recs if r.get("type") == "start"})
    C = len(table.cells)
    S = np.zeros((len(parts), C))
    N = np.zeros((len(parts), C))
    pi = {p: i for i, p in enumerate(parts)}
    for r in rows:
        S[pi[r["participant"]], r["cell"]] += r["pref"]
        N[pi[r["participant"]], r["cell"]] += 1
    boot = bootstrap_means(S, N, n_boot, seed) if parts else np.full((0, C), np.nan)
    cells = []
    for c, cell in enumerate(table.cells):
        vals = [r["pref"] for r in rows if r["cell"] == c]
        have = N[:, c] > 0
        per_part = S[have, c] / N[have, c]
        b = boot[:, c][np.isfinite(boot[:, c])] if len(boot) else np.array([])
        ci = [float(np.percentile(b, 2.5)), float(np.percentile(b, 97.5))] if len(b) else None
        cells.append({"a": cell.a, "b": cell.b, "segments": cell.segments,
                      "answers": len(vals), "participants": int(have.sum()),
                      "mean": float(np.mean(vals)) if vals else None, "ci95": ci,
                      "sign_test": sign_test(per_part)})
    matrix = [[None] * len(names) for _ in names]
    for cell in cells:
        matrix[names.index(cell["a"])][names.index(cell["b"])] = cell["mean"]
    return {"kit": str(kit), "conditions": names, "participants": len(parts),
            "started": len(started), "answers": len(rows), "bootstrap": n_boot,
            "cells": cells, "matrix": matrix, "consistency": consistency(rows)}


def format_report(rep: dict) -> str:
    """Table 6.4 and the per-cell and per-participant figures as text."""
    names = rep["conditions"]
    w = max(12, *(len(n) + 1 for n in names))
    lines = [f"{rep['answers']} answers from {rep['participants']} participants "
             f"({rep['started']} started); preference for the column's condition over the "
             f"row's, -2..+2", "",
             "Table 6.4: mean preference [95 % CI, bootstrap over participants]",
             " " * w + "".join(f"{n:>22s}" for n in names)]
    by = {(c["a"], c["b"]): c for c in rep["cells"]}
    for a in names:
        row = f"{a:<{w}s}"
        for b in names:
            c = by.get((a, b))
            if c is None or c["mean"] is None:
                row += f"{'':>22s}" if c is None else f"{'(no answers)':>22s}"
            else:
                lo, hi = c["ci95"]
                row += f"{c['mean']:>+8.2f} [{lo:+.2f},{hi:+.2f}]"
        lines.append(row)
    lines += ["", f"{'cell (a vs b)':<{2 * w}s}{'answers':>8s}{'mean':>7s}{'+':>4s}{'-':>4s}"
              f"{'=':>4s}{'sign p':>9s}"]
    for c in rep["cells"]:
        st = c["sign_test"]
        mean = f"{c['mean']:+.2f}" if c["mean"] is not None else "-"
        lines.append(f"{c['a'] + ' vs ' + c['b']:<{2 * w}s}{c['answers']:>8d}{mean:>7s}"
                     f"{st['positive']:>4d}{st['negative']:>4d}{st['ties']:>4d}{st['p']:>9.3f}")
    lines += ["", "consistency (same pair in both orders): participant, answers, both orders, "
              "agree, mean |difference|, side bias"]
    for c in rep["consistency"]:
        ag = f"{c['agree']}/{c['both_orders']}"
        mad = f"{c['mean_abs_diff']:.2f}" if c["mean_abs_diff"] is not None else "-"
        lines.append(f"  {c['participant']}  {c['answers']:4d}  {c['both_orders']:4d}  "
                     f"{ag:>7s}  {mad:>5s}  {c['side_bias']:+.2f}")
    return "\n".join(lines)


def plot_matrix(rep: dict, path: str | os.PathLike) -> None:
    """Table 6.4 as a PNG heat map (written atomically)."""
    import matplotlib  # heavy: only when a plot is asked for

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = rep["conditions"]
    M = np.array([[np.nan if v is None else v for v in row] for row in rep["matrix"]])
    fig, ax = plt.subplots(figsize=(1.6 * len(names) + 2.5, 1.2 * len(names) + 1.8))
    im = ax.imshow(np.ma.masked_invalid(M), cmap="RdBu_r", vmin=-2, vmax=2)
    by = {(c["a"], c["b"]): c for c in rep["cells"]}
    for i, a in enumerate(names):
        for j, b in enumerate(names):
            c = by.get((a, b))
            if c is None or c["mean"] is None:
                continue
            lo, hi = c["ci95"]
            ax.text(j, i, f"{c['mean']:+.2f}\n[{lo:+.2f}, {hi:+.2f}]\np={c['sign_test']['p']:.2f}",
                    ha="center", va="center", fontsize=8)
    ax.set_xticks(range(len(names)), names, rotation=30, ha="right")
    ax.set_yticks(range(len(names)), names)
    ax.set_xlabel("B (column): preferred when > 0")
    ax.set_ylabel("A (row)")
    ax.set_title(f"Mean preference, {rep['participants']} participants, {rep['answers']} answers")
    fig.colorbar(im, ax=ax, shrink=0.8)
    fig.tight_layout()
    with atomic_output(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)
