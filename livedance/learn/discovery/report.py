"""The text of a discovery report: the fitness sweep, the patterns against the expert's figures
and the co-occurrence tables (thesis Tables 4.1–4.6) of every style."""

from __future__ import annotations

from livedance.data.corpus import STYLES

__all__ = ["format_report", "pattern_names"]


def pattern_names(stream: str, m: int) -> list[str]:
    """Table labels of a stream's patterns, as in the thesis: A_a… (music), V_a… (motion),
    LArm_a… for body parts."""
    pre = {"music": "A", "motion": "V", "left_arm": "LArm", "right_arm": "RArm",
           "left_leg": "LLeg", "right_leg": "RLeg"}.get(stream, stream)
    return [f"{pre}_{chr(ord('a') + i)}" for i in range(m)]


def format_report(results: dict) -> str:
    """Plain-text tables of :func:`~livedance.learn.discovery.analysis.analyse` results per
    style (``{style: result}``)."""
    lines = []
    for st, r in results.items():
        lines.append(f"== {STYLES.get(st, st)} ({st}): {len(r['pieces'])} pieces, "
                     f"{r['frames']} frames ({r['frames'] / r['fps'] / 60:.1f} min) at "
                     f"{r['fps']:g} fps ==")
        for name, s in r["streams"].items():
            pcs = f", {s['n_components']} principal components" if s["n_components"] else ""
            lines.append(f"{name}: {s['what']} ({s['n_features']} values{pcs}), N = "
                         f"{s['n_states']} states per branch")
            lines.append("  M      " + "".join(f"{m:>8d}" for m in s["candidates"]))
            lines.append("  alpha  " + "".join(f"{v:8.2f}" for v in s["alpha"]))
            lines.append("  beta   " + "".join(f"{v:8.2f}" for v in s["beta"]))
            f = s["figures"]
            how = "normalised alpha/beta crossing" if len(s["candidates"]) > 1 else "given"
            lines.append(f"  M = {s['branches']} ({how}): "
                         f"{s['segments']} segments, mean {s['mean_segment_s']:.2f} s; vs the "
                         f"expert's {f['n_known']} figure labels: NMI {f['nmi']:.3f} (chance "
                         f"{f.get('nmi_chance', float('nan')):.3f}), purity {f['purity']:.3f} "
                         f"(chance {f.get('purity_chance', float('nan')):.3f})")
        for pr in r["pairs"]:
            rows = pattern_names(pr["rows"], len(pr["counts"]))
            cols = pattern_names(pr["cols"], len(pr["counts"][0]))
            lines.append(f"co-occurrence {pr['rows']} x {pr['cols']} (% of each row's "
                         f"frames):")
            lines.append("  " + " " * 8 + "".join(f"{c:>8s}" for c in cols))
            for name, row in zip(rows, pr["row_percent"], strict=True):
                lines.append(f"  {name:<8s}" + "".join(f"{v:8.1f}" for v in row))
            lines.append(f"  mutual information {pr['mi']:.4f} bits; circularly shifted "
                         f"{pr['null_mean']:.4f} +- {pr['null_std']:.4f} (z {pr['z']:.1f}, "
                         f"p {pr['p']:.3f})")
        lines.append("")
    return "\n".join(lines).rstrip() + "\n"
