"""Motion quality of generated dances against the real capture of the same figures.

    python bench/motion.py [CORPUS] [--pieces N] [--seconds S] [--json out.json]

For each cha-cha, rumba and tango piece (up to N per style) the expert's figure sequence is
danced three ways on the piece's real beats, at 60 fps on the canonical skeleton:

* ``real``      — each figure's first capture take, put on the beat grid and warped onto the
                  music's beats (no model, no variation): the real dancers on the same song,
                  with the same foot planting as the generated dance (and without it);
* ``generated`` — livedance's generator (MLPG, variation 0.5) from the H^d models;
* ``thesis``    — the thesis' sampler (§6.3.2, variation 1);
* ``streamed``  — the generated dance made the live way (:func:`livedance.motion.stream.
                  streamed_motion`: figure by figure, one-figure lookahead, causal foot
                  planting frame by frame).

The H^d models are trained on the figure takes only (recorded apart from the pieces, so no
piece's dance is in them); the choreography is the expert's, so the comparison is figure for
figure.  The raw capture (80 Hz takes, unwarped) is measured too.  Figures (mean over pieces):
AIST++ Beat Alignment Score, foot-skating ratio, mean jerk (m/s³), and the boundary ratio
(peak joint angular velocity within ±100 ms of a figure boundary over the in-figure peak).
Ratios are generated/real measured in the same run.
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

from livedance.evaluate.motion_metrics import (  # noqa: E402
    beat_alignment_score,
    boundary_velocity_ratio,
    foot_skating_ratio,
    mean_jerk,
)


def metrics(sk, angles, fps, beats, boundaries):
    pos = sk.fk(angles)
    feet = [sk.names.index(n) for n in ("LeftFoot", "LeftToe", "RightFoot", "RightToe")]
    return {"BAS": beat_alignment_score(pos, fps, beats),
            "skating": foot_skating_ratio(pos, fps, feet),
            "jerk": mean_jerk(pos, fps),
            "boundary": boundary_velocity_ratio(angles[:, 3:], fps, boundaries)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("corpus", nargs="?",
                    default=str(Path(__file__).resolve().parents[2] / "shared/data/choreonet"))
    ap.add_argument("--pieces", type=int, default=3, help="pieces per style (3)")
    ap.add_argument("--seconds", type=float, default=60.0, help="seconds danced per piece (60)")
    ap.add_argument("--json", help="write the per-piece figures as JSON")
    args = ap.parse_args()

    from livedance.corpus import load_corpus
    from livedance.data.corpus import label_key
    from livedance.learn.model import DEFAULT_CONFIG, dance_training_data, fit_dance
    from livedance.motion.stream import streamed_motion
    from livedance.motion.synthesize import (
        FigureMotion,
        MotionGenerator,
        figure_frames,
        motions_from_dance_models,
    )

    t0 = time.time()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        corpus = load_corpus(args.corpus, progress=False)
    sk = corpus.skeleton
    feats, trajs, _ = dance_training_data(corpus.takes, sk, corpus.subjects)
    dance = fit_dance(feats, trajs, DEFAULT_CONFIG)
    motions = motions_from_dance_models(dance)
    real = {}
    for lab, m in motions.items():
        tk = corpus.takes[lab][0]
        fr = figure_frames(tk.angles, tk.n_beats, sk, corpus.subjects.get(tk.subject))
        real[lab] = FigureMotion(lab, m.n_beats, m.transmat, m.means, m.covars, fr)
    print(f"corpus and H^d ({len(motions)} figures) in {time.time() - t0:.1f} s\n")

    rows = []
    for style in ("C", "R", "T"):
        perfs = [p for p in corpus.performances if p.style == style and p.fit.get("ok", True)]
        for p in perfs[: args.pieces]:
            figs, t_end = [], None
            for f in p.figures:
                if f.start_beat + f.n_beats >= len(p.beats):
                    break
                figs.append((label_key(f.label, style), f.start_beat, f.n_beats))
                t_end = p.beats[f.start_beat + f.n_beats]
                if t_end - p.beats[figs[0][1]] > args.seconds:
                    break
            if len(figs) < 2:
                continue
            row = {"piece": p.id, "style": style, "figures": len(figs)}
            for name, models, method, var in (("real", real, "mlpg", 0.0),
                                              ("real, no foot lock", real, "mlpg", 0.0),
                                              ("generated", motions, "mlpg", 0.5),
                                              ("thesis", motions, "thesis", 1.0)):
                kw = {"static_std": (1e-3, 1e-3), "boundary_loosen": 20.0} \
                    if name.startswith("real") else {}
                if name == "real, no foot lock":
                    kw["foot_lock"] = False
                gen = MotionGenerator(sk, models, fps=60.0, method=method, variation=var,
                                      seed=1, **kw)
                m = gen.generate(figs, p.beats)
                row[name] = metrics(sk, m.angles, 60.0, p.beats, m.boundaries)
                if name == "generated":  # the live path: figure by figure, frame by frame
                    m = streamed_motion(gen, figs, p.beats, block=1)
                    row["streamed"] = metrics(sk, m.angles, 60.0, p.beats, m.boundaries)
            rows.append(row)
            print(f"{p.id:6s} {len(figs):3d} figures  " + "  ".join(
                f"{k}: BAS {row[k]['BAS']:.3f} skate {row[k]['skating']:.3f} "
                f"jerk {row[k]['jerk']:.0f} bnd {row[k]['boundary']:.2f}"
                for k in ("real", "generated")))

    raw = {"skating": [], "jerk": []}
    for lab in motions:
        tk = corpus.takes[lab][0]
        src = corpus.subjects.get(tk.subject) or sk
        pos = src.fk(tk.angles)
        feet = [src.names.index(n) for n in ("LeftFoot", "LeftToe", "RightFoot", "RightToe")]
        raw["skating"].append(foot_skating_ratio(pos, tk.fps, feet))
        # jerk at 60 fps like the others: cubic resampling of the 80 Hz capture
        from scipy.interpolate import CubicSpline

        t = np.arange(len(pos)) / tk.fps
        p60 = CubicSpline(t, pos, axis=0)(np.arange(0, t[-1], 1 / 60.0))
        raw["jerk"].append(mean_jerk(p60, 60.0))

    def mean(key, name):
        return float(np.mean([r[name][key] for r in rows]))

    print(f"\n{'mean over ' + str(len(rows)) + ' pieces':14s} {'real':>9s} {'real-nolock':>12s} "
          f"{'generated':>10s} {'thesis':>9s} {'streamed':>9s} {'gen/real':>9s} "
          f"{'gen/real-nolock':>16s} {'streamed/gen':>13s}")
    for key in ("BAS", "skating", "jerk", "boundary"):
        r, r0 = mean(key, "real"), mean(key, "real, no foot lock")
        g, t, s = mean(key, "generated"), mean(key, "thesis"), mean(key, "streamed")
        print(f"{key:14s} {r:9.3f} {r0:12.3f} {g:10.3f} {t:9.3f} {s:9.3f} "
              f"{g / max(r, 1e-9):9.2f} {g / max(r0, 1e-9):16.2f} {s / max(g, 1e-9):13.2f}")
    rs, rj = float(np.mean(raw["skating"])), float(np.mean(raw["jerk"]))
    print(f"raw capture (80 Hz takes, unwarped): skating {rs:.3f}, jerk at 60 fps {rj:.0f}; "
          f"generated/raw: skating {mean('skating', 'generated') / rs:.2f}, "
          f"jerk {mean('jerk', 'generated') / rj:.2f}")
    print("\ntargets: BAS gen >= real; skating and jerk gen <= 1.2 x real; boundary <= 1.5")
    if args.json:
        Path(args.json).write_text(json.dumps({"pieces": rows, "raw": raw}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
