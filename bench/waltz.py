"""The waltz danced from derived motion, against the captured styles, in one run.

    python bench/waltz.py [CORPUS] [--pieces N] [--seconds S] [--songs K] [--model M]
                          [--json out.json]

ChoreoNet has no waltz capture: ``livedance train`` derives every waltz figure's motion from a
captured figure of another dance, re-timed to one step (weight transfer) on each beat
(:mod:`livedance.learn.derive`).  This measures, in one run:

1. **Derivation** — which capture every waltz figure came from, how much it was re-timed, and
   how well one starting foot per figure fits the expert's waltz sequences (against the same
   solver on the sequences shuffled within each piece, and against all 2^(n-1) assignments).
2. **Dances of the expert's sequences** — per style up to N pieces, the expert's figures from
   the first figure that is not a start pose, S seconds, on the piece's real beats (as
   ``bench/motion.py``: MLPG, variation 0.5, 60 fps, H^d trained on the figure takes only).
   The waltz is danced twice: with the step-mapped derived figures (``waltz``) and, as a
   baseline, with the same capture windows re-timed uniformly (``waltz-uniform``: one constant
   speed from the first step to the end, steps where they fall).  Figures: AIST++ beat
   alignment score (BAS), foot skating, jerk (m/s³), boundary velocity ratio, and the steps
   (weight transfers, :mod:`livedance.motion.steps`) per beat, their median distance to the
   nearest beat (beat periods) and the share of beats with a step within 0.15 (0.25) beat; for
   the waltz also the beats without a step and how many lie next to a boundary whose starting
   feet do not follow on.
3. **The song path** — K waltz songs through the shipped model as ``livedance render`` does
   (beat tracking, style, choreography, motion) for their first S seconds, and through the live
   path's parts (figures decided 3 beats before they start, as the live engine does, motion
   streamed figure by figure with causal foot planting): the same figures,
   plus the share of figures starting on a tracked bar line, the motion kinds and the share of
   the derived figures' beats with a step (the captured start pose W-0 stands).

Ratios are waltz / the captured styles' mean and waltz / waltz-uniform, same run.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from livedance.corpus import load_corpus  # noqa: E402
from livedance.data.corpus import label_key  # noqa: E402
from livedance.evaluate.motion_metrics import (  # noqa: E402
    beat_alignment_score,
    boundary_velocity_ratio,
    foot_skating_ratio,
    mean_jerk,
)
from livedance.learn.derive import (  # noqa: E402
    foot_pairs,
    infer_first_feet,
    motion_training_data,
    warp_window,
)
from livedance.learn.model import DEFAULT_CONFIG, fit_dance, song_matrix  # noqa: E402
from livedance.learn.modelfile import default_model_path, load_model  # noqa: E402
from livedance.learn.online import OnlineChoreographer  # noqa: E402
from livedance.learn.song import analyse_song, choreograph_song, dance_song  # noqa: E402
from livedance.motion.steps import step_timing, weight_transfers  # noqa: E402
from livedance.motion.stream import streamed_motion  # noqa: E402
from livedance.motion.synthesize import (  # noqa: E402
    MotionGenerator,
    dance_features,
    motions_from_dance_models,
)

FPS = 60.0
KEYS = ("BAS", "skating", "jerk", "boundary", "steps_per_beat", "offset_median",
        "beats_with_step", "beats_with_step_25")


def metrics(sk, angles, fps, beats, boundaries, t0=0.0) -> dict:
    pos = sk.fk(angles)
    feet = [sk.names.index(n) for n in ("LeftFoot", "LeftToe", "RightFoot", "RightToe")]
    tb = np.asarray(beats, dtype=float) - t0
    t, _ = weight_transfers(pos, sk, smooth=3.0)
    span = tb[(tb >= -1e-9) & (tb <= (len(angles) - 1) / fps + 1e-9)]
    st = step_timing(t / fps, span) if len(span) >= 2 else {}
    if st:
        st["beats_with_step_25"] = step_timing(t / fps, span, near=0.25)["beats_with_step"]
    return {"BAS": beat_alignment_score(pos, fps, tb),
            "skating": foot_skating_ratio(pos, fps, feet),
            "jerk": mean_jerk(pos, fps),
            "boundary": boundary_velocity_ratio(angles[:, 3:], fps,
                                                np.asarray(boundaries) - t0),
            **st}


def exhaustive_agreement(pairs) -> int:
    """Best agreement of one starting foot per label over all 2^(n-1) assignments."""
    labs = sorted({x for a, b, _ in pairs for x in (a, b)})
    idx = {lab: i for i, lab in enumerate(labs)}
    keys, counts = np.unique(np.array([(idx[a], idx[b], f) for a, b, f in pairs]), axis=0,
                             return_counts=True)
    A, B, F = keys.T
    n = len(labs)
    best = 0
    chunk = 1 << 15
    for start in range(0, 1 << (n - 1), chunk):
        codes = np.arange(start, min(1 << (n - 1), start + chunk), dtype=np.int64)
        bits = np.concatenate([np.zeros((len(codes), 1), np.int8),
                               ((codes[:, None] >> np.arange(n - 1)) & 1).astype(np.int8)],
                              axis=1)
        ok = ((bits[:, B] == (bits[:, A] ^ F)) * counts).sum(axis=1)
        best = max(best, int(ok.max()))
    return best


def missing_steps(sk, m, beats, figs, sources) -> dict:
    """Beats of a dance without a step within 0.15 beat, and how many of them lie within one
    beat of a boundary where the starting feet do not follow on (one step per beat: a figure
    of odd length hands the next one the other foot)."""
    t, _ = weight_transfers(sk.fk(m.angles), sk, smooth=3.0)
    idx = np.interp(m.t0 + t / FPS, beats, np.arange(len(beats), dtype=float))
    hit = set(np.round(idx[np.abs(idx - np.round(idx)) <= 0.15]).astype(int).tolist())
    first, last = figs[0][1], figs[-1][1] + figs[-1][2]
    missing = [b for b in range(first, last + 1) if b not in hit]
    bad = []
    for (a, _, na), (b, sb, _) in zip(figs, figs[1:]):
        fa, fb = sources.get(a, {}).get("first_foot"), sources.get(b, {}).get("first_foot")
        if fa and fb and (fb != fa) != bool(na % 2):
            bad.append(sb)
    near = [b for b in missing if any(abs(b - x) <= 1 for x in bad)]
    # each boundary: the step nearest it within 0.15 beat ("on"), within 0.6 ("moved") or none
    kind = {}
    for _, sb, _ in figs[1:]:
        d = np.abs(idx - sb).min() if len(idx) else np.inf
        key = ("mismatch" if sb in bad else "follow") + "/" + (
            "on" if d <= 0.15 else "moved" if d <= 0.6 else "none")
        kind[key] = kind.get(key, 0) + 1
    return {"beats": last - first + 1, "missing": len(missing), "missing_at_foot_mismatch":
            len(near), "foot_mismatch_boundaries": len(bad), "boundaries": len(figs) - 1,
            "boundary_steps": kind}


def dance_of(perf, style, seconds, labels_ok):
    """The expert's figures of ``perf`` from its first non-pose figure, ``seconds`` long."""
    figs = []
    for f in perf.figures:
        if not figs and f.is_pose:
            continue
        if f.start_beat + f.n_beats >= len(perf.beats) or f.is_pose:
            break
        key = label_key(f.label, style)
        if not f.is_hold and key not in labels_ok:
            break
        figs.append((key, f.start_beat, f.n_beats))
        if perf.beats[f.start_beat + f.n_beats] - perf.beats[figs[0][1]] > seconds:
            break
    return figs


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("corpus", nargs="?",
                    default=str(Path(__file__).resolve().parents[2] / "shared/data/choreonet"))
    ap.add_argument("--pieces", type=int, default=3, help="pieces per style (3)")
    ap.add_argument("--seconds", type=float, default=60.0, help="seconds danced per piece (60)")
    ap.add_argument("--songs", type=int, default=3, help="waltz songs through the song path (3)")
    ap.add_argument("--model", help="model for the song path (default: models/default.ldm)")
    ap.add_argument("--json", help="write the per-piece figures as JSON")
    args = ap.parse_args()

    if not Path(args.corpus).is_dir():
        print(f"skip: {args.corpus} not found")
        return 0
    t0 = time.time()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        corpus = load_corpus(args.corpus, progress=False)
    sk = corpus.skeleton
    perfs = [p for p in corpus.performances if p.audio is not None]
    t1 = time.time()
    feats, trajs, _, sources, report = motion_training_data(corpus.takes, sk, corpus.subjects,
                                                           perfs)
    t_derive = time.time() - t1
    derived = sorted((k for k, v in sources.items() if v["kind"] == "derived"),
                     key=lambda s: (s.split("-")[0], int(s.split("-")[1])))
    print(f"corpus {time.time() - t0 - t_derive:.1f} s; H^d training data with derivation "
          f"{t_derive:.1f} s: {len(sources) - len(derived)} captured figures, {len(derived)} "
          f"derived, not derived: {report['not_derived'] or 'none'}\n")

    # 1. derivation ------------------------------------------------------------------------
    print(f"{'figure':7s} {'beats':>5s} {'foot':>4s} {'speed':>6s} {'score':>6s}  source")
    for lab in derived:
        s = sources[lab]
        print(f"{lab:7s} {s['n_beats']:5d} {s['first_foot']:>4s} {s['speed']:6.2f} "
              f"{s['score']:6.3f}  {s['text']}")
    donors = {sources[lab]["from"][0] for lab in derived}
    print(f"donor styles: {', '.join(sorted(donors))}; donor figures used: "
          f"{len({sources[lab]['from'] for lab in derived})} for {len(derived)} figures")
    wstyles = sorted({lab.split("-")[0] for lab in derived})
    feet_rows = {}
    for st in wstyles:
        labs = set(lab for lab in derived if lab.startswith(st + "-"))
        seqs = [[(f.label, f.n_beats) for f in p.figures] for p in perfs if p.style == st]
        pairs = foot_pairs(seqs, labs)
        _, agree = infer_first_feet(pairs)
        exact = exhaustive_agreement(pairs) if len(labs) <= 24 else None
        rng = np.random.default_rng(0)
        shuffled = []
        for _ in range(5):
            sh = [[s[i] for i in rng.permutation(len(s))] for s in seqs]
            sp = foot_pairs(sh, labs)
            shuffled.append(infer_first_feet(sp)[1] / max(len(sp), 1))
        feet_rows[st] = {"pairs": len(pairs), "agree": agree, "exhaustive_best": exact,
                         "shuffled_share": float(np.mean(shuffled))}
        print(f"starting feet ({st}): {agree} of {len(pairs)} consecutive pairs of derived "
              f"figures agree ({agree / max(len(pairs), 1):.1%}); best over all assignments "
              f"{exact}; sequences shuffled within each piece: {np.mean(shuffled):.1%} "
              f"(mean of 5)")

    # 2. dances of the expert's sequences --------------------------------------------------
    rows, table = [], {}
    if args.pieces <= 0:
        print("\n(--pieces 0: no dances of the expert's sequences)")
    t1 = time.time()
    if args.pieces > 0:
        dance = fit_dance(feats, trajs, DEFAULT_CONFIG, sources)
        motions = motions_from_dance_models(dance)
        uni_feats, uni_trajs = dict(feats), dict(trajs)
        for lab in derived:
            s = sources[lab]
            donor_takes = sources[s["from"]]["takes"]
            frames = []
            for take, (b0, b1) in zip(s["takes"], s["donor_beats"]):
                g = trajs[s["from"]][donor_takes.index(take)]
                frames.append(warp_window(g, np.linspace(b0, b1, s["n_beats"] + 1)))
            uni_trajs[lab] = frames
            uni_feats[lab] = [dance_features(x) for x in frames]
        uni = motions_from_dance_models(fit_dance(uni_feats, uni_trajs, DEFAULT_CONFIG, sources))
        print(f"\nH^d fitted twice (step-mapped and uniform waltz) in {time.time() - t1:.1f} s")

        styles = sorted({p.style for p in perfs})
        for style in styles:
            cand = [p for p in perfs if p.style == style and p.fit.get("ok", True) and p.figures]
            for p in cand[: args.pieces]:
                figs = dance_of(p, style, args.seconds, motions)
                if len(figs) < 2:
                    continue
                kinds = {sources.get(k, {}).get("kind", "none") for k, _, _ in figs}
                variants = [("waltz", motions), ("waltz-uniform", uni)] if "derived" in kinds \
                    else [(style, motions)]
                for name, mdl in variants:
                    gen = MotionGenerator(sk, mdl, fps=FPS, method="mlpg", variation=0.5, seed=1)
                    m = gen.generate(figs, p.beats)
                    row = {"piece": p.id, "style": style, "variant": name, "figures": len(figs),
                           "seconds": round(len(m.angles) / FPS, 1),
                           **metrics(sk, m.angles, FPS, p.beats, m.boundaries, m.t0)}
                    if "derived" in kinds:
                        row.update(missing_steps(sk, m, p.beats, figs, sources))
                    rows.append(row)
                    print(f"{p.id:5s} {name:14s} {len(figs):3d} fig {row['seconds']:5.1f} s  "
                          + "  ".join(f"{k} {row[k]:.3f}" for k in KEYS)
                          + (f"  | {row['missing']} of {row['beats']} beats without a step, "
                             f"{row['missing_at_foot_mismatch']} of them within a beat of the "
                             f"{row['foot_mismatch_boundaries']} (of {row['boundaries']}) "
                             f"boundaries whose feet do not follow on" if "missing" in row else ""))

        def mean(variant_pred, key):
            v = [r[key] for r in rows if variant_pred(r["variant"])]
            return float(np.nanmean(v)) if v else float("nan")

        for name in ("waltz", "waltz-uniform"):
            tot: dict = {}
            for r in rows:
                if r["variant"] == name:
                    for k, v in r.get("boundary_steps", {}).items():
                        tot[k] = tot.get(k, 0) + v
            print(f"{name}: steps at the figure boundaries (feet follow on / not; the step "
                  f"within 0.15 beat, moved up to 0.6, none): "
                  + ", ".join(f"{k} {v}" for k, v in sorted(tot.items())))
        captured_styles = [s for s in styles if s not in wstyles]
        print("\nmean over pieces   " + " ".join(f"{k:>15s}" for k in KEYS))
        table = {}
        for name in captured_styles + ["captured", "waltz", "waltz-uniform"]:
            pred = (lambda v: v in captured_styles) if name == "captured" else (lambda v, n=name:
                                                                                v == n)
            table[name] = {k: mean(pred, k) for k in KEYS}
            print(f"{name:18s} " + " ".join(f"{table[name][k]:15.3f}" for k in KEYS))
        for num, den, name in (("waltz", "captured", "waltz/captured"),
                               ("waltz", "waltz-uniform", "waltz/uniform")):
            print(f"{name:18s} " + " ".join(
                f"{table[num][k] / table[den][k] if table[den][k] else float('nan'):15.2f}"
                for k in KEYS))

    # 3. the song path ---------------------------------------------------------------------
    songs_out = []
    if args.songs > 0:
        model = load_model(args.model or default_model_path())
        msk = model.skeleton()
        music = sorted((Path(args.corpus) / "music" / "W").glob("*.mp3"),
                       key=lambda q: int(q.stem) if q.stem.isdigit() else 0)[: args.songs]
        print(f"\nsong path ({args.model or default_model_path()}), first {args.seconds:g} s "
              f"of each song danced:")
        for path in music:
            t1 = time.time()
            song = analyse_song(path, model)
            figs = choreograph_song(song, model, "best", 0)
            m = dance_song(song, model, figs, "mlpg", 0.5, 0, FPS, 0.0, args.seconds)
            first = figs[0]["start_beat"]
            inner = [f for f in figs[1:] if f["start_s"] < m.t0 + len(m.angles) / FPS]
            on_bar = np.mean([song.beat_in_bar[f["start_beat"]] == 1 for f in inner]) \
                if inner else float("nan")
            kinds = {}
            for f in figs:
                kinds[f["motion"]] = kinds.get(f["motion"], 0) + 1
            met = metrics(msk, m.angles, FPS, song.beats, m.boundaries, m.t0)
            # the beats of the derived figures only (the start pose W-0 is captured, still)
            t, _ = weight_transfers(msk.fk(m.angles), msk, smooth=3.0)
            idx = np.interp(m.t0 + t / FPS, song.beats, np.arange(len(song.beats), dtype=float))
            hit = set(np.round(idx[np.abs(idx - np.round(idx)) <= 0.15]).astype(int).tolist())
            end_beat = np.interp(m.t0 + (len(m.angles) - 1) / FPS, song.beats,
                                 np.arange(len(song.beats), dtype=float))
            der = [f["start_beat"] + k for f in figs if f["motion"] == "derived"
                   for k in range(f["n_beats"]) if f["start_beat"] + k <= end_beat]
            met["derived_beats_with_step"] = float(np.mean([b in hit for b in der])) \
                if der else float("nan")
            r = {"song": str(path), "style": song.style, "bpm": round(60 / float(
                np.median(np.diff(song.beats))), 1), "figures": len(figs),
                "first_figure_beat": first, "on_bar_line": float(on_bar), "motion": kinds,
                "seconds": round(time.time() - t1, 1), **met}
            songs_out.append(r)
            print(f"  {path.name:7s} style {song.style} {r['bpm']:5.1f} BPM {len(figs):3d} "
                  f"figures ({', '.join(f'{v} {k}' for k, v in sorted(kinds.items()))}); "
                  f"figure starts on a bar line {on_bar:.0%}; "
                  + "  ".join(f"{k} {met[k]:.3f}" for k in KEYS + ("derived_beats_with_step",)
                              if k in met)
                  + f"  [{r['seconds']:.0f} s]")
            # the live path's parts: figures decided 3 beats before they start (the live
            # engine's lookahead), motion streamed figure by figure with causal foot planting
            X = song_matrix(song.feats["cscc"], model.config["pool"])
            segs = OnlineChoreographer(model, song.style, -3).process(X, song.beats,
                                                                      song.beat_in_bar)
            t_end = song.beats[0] + args.seconds
            live = [(g.label, g.start_beat, g.n_beats) for g in segs
                    if song.beats[min(g.start_beat, len(song.beats) - 1)] < t_end]
            gen = MotionGenerator(msk, model.motions(), fps=FPS, variation=0.5, seed=0)
            lm = streamed_motion(gen, live, song.beats, block=1)
            lmet = metrics(msk, lm.angles, FPS, song.beats, lm.boundaries, lm.t0)
            t, _ = weight_transfers(msk.fk(lm.angles), msk, smooth=3.0)
            idx = np.interp(lm.t0 + t / FPS, song.beats, np.arange(len(song.beats), dtype=float))
            hit = set(np.round(idx[np.abs(idx - np.round(idx)) <= 0.15]).astype(int).tolist())
            der = [a + k for lab, a, n in live if model.motion_kind(lab) == "derived"
                   for k in range(n)]
            beats_all = sum(n for _, _, n in live)
            pose = sum(n for lab, _, n in live if lab.endswith("-0"))
            lens = sorted({n for lab, _, n in live if model.motion_kind(lab) == "derived"})
            lmet.update(derived_beats_with_step=float(np.mean([b in hit for b in der]))
                        if der else float("nan"), pose_share=pose / max(beats_all, 1),
                        on_bar_line=float(np.mean([song.beat_in_bar[a] == 1
                                                   for _, a, _ in live])),
                        distinct=len({lab for lab, _, _ in live}), figures=len(live))
            r["live"] = lmet
            print(f"  {'':7s} live path: {len(live)} figures ({lmet['distinct']} distinct; "
                  f"derived ones {lens} beats long), pose {lmet['pose_share']:.0%} of the beats, "
                  f"starts on a bar line {lmet['on_bar_line']:.0%}; "
                  + "  ".join(f"{k} {lmet[k]:.3f}" for k in KEYS + ("derived_beats_with_step",)
                              if k in lmet))
    if args.json:
        Path(args.json).write_text(json.dumps({"derived": {k: sources[k] for k in derived},
                                               "feet": feet_rows, "pieces": rows,
                                               "table": table, "songs": songs_out},
                                              indent=1, default=float))
    print(f"\ntotal {time.time() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
