"""``livedance corpus``: inspect a dance corpus and export figure takes as BVH."""

from __future__ import annotations

import json
import sys
import warnings

import numpy as np

from livedance.cli import add_command
from livedance.cli.checks import check_distinct
from livedance.cli.common import output_path
from livedance.corpus import load_corpus
from livedance.data.corpus import HOLD, STYLES, Corpus
from livedance.errors import LivedanceError, LivedanceWarning
from livedance.motion.bvh import write_bvh


def register(sub):
    p = add_command(
        sub,
        "corpus",
        example="livedance corpus info ../shared/data/choreonet",
        description=(
            "Sub-commands:\n"
            "  info DIR [--json]                 styles, pieces, figures, beats, minutes of "
            "motion, alignment fit\n"
            "  export-bvh DIR LABEL -o take.bvh  one take of a figure (label 'C-3' or take "
            "'C-3-2') as BVH\n"
            "DIR is a ChoreoNet folder, a corpus.json/corpus.toml manifest or a folder holding "
            "one.  Solved captures are cached in ~/.cache/livedance ($LIVEDANCE_CACHE; 'off' "
            "for none: docs/faults.md)."
        ),
    )
    csub = p.add_subparsers(dest="corpus_command", metavar="SUBCOMMAND")
    pi = add_command(csub, "info", help="summarise a corpus",
                     example="livedance corpus info ../shared/data/choreonet --json",
                     description="Summarise a corpus: per style and per figure label.")
    pi.add_argument("dir", help="corpus folder or manifest")
    pi.add_argument("--json", action="store_true", help="print JSON instead of a table")
    pi.add_argument("--no-cache", action="store_true", help="do not read or write the cache")
    pi.set_defaults(func=run_info)
    pe = add_command(csub, "export-bvh", help="write one take of a figure as BVH",
                     example="livedance corpus export-bvh ../shared/data/choreonet C-3 -o c3.bvh",
                     description="Write one figure take as BVH (Y up, metres by default).")
    pe.add_argument("dir", help="corpus folder or manifest")
    pe.add_argument("label", help="figure label (first take) or take name, e.g. C-3 or C-3-2")
    pe.add_argument("-o", "--output", required=True, help="output .bvh file")
    pe.add_argument("--canonical", action="store_true",
                    help="use the canonical skeleton instead of the performer's bone lengths")
    pe.add_argument("--units", choices=["m", "cm"], default="m",
                    help="length unit (m for Blender, cm for MotionBuilder)")
    pe.add_argument("--force", action="store_true", help="overwrite the output file")
    pe.add_argument("--no-cache", action="store_true", help="do not read or write the cache")
    pe.set_defaults(func=run_export)
    p.set_defaults(func=lambda args: (p.print_help(), 0)[1])
    return p


def _load(args) -> Corpus:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the capture notes: the corpus reports them
        warnings.simplefilter("default", LivedanceWarning)  # cut files, damaged cache
        return load_corpus(args.dir, progress=sys.stderr.isatty(), use_cache=not args.no_cache)


def summarise(c: Corpus) -> dict:
    """Per-style and per-label counts of a corpus (what ``corpus info`` prints)."""
    styles: dict[str, dict] = {}
    labels: dict[str, dict] = {}

    def style_of(label: str, fallback: str = "") -> str:
        return label.split("-")[0] if "-" in label else fallback

    for p in c.performances:
        s = styles.setdefault(p.style, _empty_style())
        s["pieces"] += 1
        s["pieces_poor_fit"] += int(not p.fit.get("ok", True))
        s["beats"] += int(sum(f.n_beats for f in p.figures))
        s["music_minutes"] += (p.beats[p.figures[-1].end_beat] - p.beats[p.figures[0].start_beat]
                               ) / 60.0 if p.figures[-1].end_beat < len(p.beats) else 0.0
        for f in p.figures:
            if f.label == HOLD:
                s["holds"] += 1
                continue
            s["figure_instances"] += 1
            d = labels.setdefault(f.label, _empty_label(p.style))
            d["instances"] += 1
            d["beats_in_pieces"] += f.n_beats
    for lab, ts in c.takes.items():
        st = style_of(lab, ts[0].label if ts else "")
        s = styles.setdefault(st, _empty_style())
        d = labels.setdefault(lab, _empty_label(st))
        d["takes"] += len(ts)
        mins = sum(t.duration for t in ts) / 60.0
        d["motion_minutes"] += mins
        d["take_beats"] = sorted({t.n_beats for t in ts})
        s["takes"] += len(ts)
        s["motion_minutes"] += mins
    donors = any(d["takes"] and not lab.endswith("-0") for lab, d in labels.items())
    for st, s in styles.items():
        labs = [lab for lab, d in labels.items() if d["style"] == st]
        s["figures"] = len(labs)
        s["figures_with_takes"] = sum(1 for lab in labs if labels[lab]["takes"])
        s["figures_without_takes"] = sorted(lab for lab in labs if not labels[lab]["takes"]
                                            and labels[lab]["instances"])
        # what `livedance train` does with them (livedance.learn.derive): figures without a
        # take, other than the start/end poses, get motion derived from the captured figures
        missing = [lab for lab in s["figures_without_takes"] if not lab.endswith("-0")]
        s["derived_at_training"] = sorted(missing, key=_label_key) if donors else []
        s["labels"] = sorted(labs, key=_label_key)
        s["capture"] = ("none" if not s["figures_with_takes"] else
                        "own" if not s["figures_without_takes"] else "partial")
        s["music_minutes"] = round(s["music_minutes"], 2)
        s["motion_minutes"] = round(s["motion_minutes"], 2)
    for d in labels.values():
        d["motion_minutes"] = round(d["motion_minutes"], 3)
    fk = [t.fk_rms for t in c.all_takes() if t.fk_rms is not None]
    frames = [len(t.angles) for t in c.all_takes() if t.fk_rms is not None]
    out = {
        "root": str(c.root) if c.root else None,
        "styles": {k: styles[k] for k in sorted(styles, key=lambda x: (x not in STYLES, x))},
        "labels": {k: labels[k] for k in sorted(labels, key=_label_key)},
        "performances": [{"id": p.id, "style": p.style, "figures": len(p.figures),
                          "beats": int(sum(f.n_beats for f in p.figures)), "fit": p.fit}
                         for p in c.performances],
        "fk_rms_mm": (round(1000 * float(np.sqrt(np.average(np.square(fk), weights=frames))), 2)
                      if fk else None),
        "skeleton": {"joints": c.skeleton.n_joints, "dof": c.skeleton.n_dof,
                     "height_m": round(c.skeleton.height(), 3),
                     "subjects": len(c.subjects)} if c.skeleton is not None else None,
        "notes": list(c.notes),
    }
    return out


def capture_line(name: str, d: dict) -> str:
    """One line on a style's capture (a :func:`summarise` style entry): own, partial or none,
    and which figures ``livedance train`` derives from the other figures' capture."""
    have, n = d["figures_with_takes"], d["figures"]
    der = d["derived_at_training"]
    rest = [lab for lab in d["figures_without_takes"] if lab not in der]
    if d["capture"] == "own":
        out = f"{name}: own capture of all {n} figures"
    elif have:
        got = sorted(set(d.get("labels", [])) - set(d["figures_without_takes"]), key=_label_key)
        poses = all(lab.endswith("-0") for lab in got)
        which = (f" ({'only the start/end pose ' if poses else ''}{', '.join(got)})"
                 if got and len(got) <= 3 else "")
        out = f"{name}: own capture of {have} of {n} figures{which}"
    else:
        out = f"{name}: no capture of its own"
    if der:
        out += (f"; {len(der)} derived at training from the captured figures (re-timed to one "
                f"step per beat): {', '.join(der[:6])}{' ...' if len(der) > 6 else ''}")
    if rest:
        out += f"; no motion (stands): {', '.join(rest)}"
    return out


def _label_key(label: str):
    parts = label.split("-")
    return (parts[0], int(parts[1]) if len(parts) > 1 and parts[1].isdigit() else 0, label)


def _empty_style() -> dict:
    return {"pieces": 0, "pieces_poor_fit": 0, "beats": 0, "music_minutes": 0.0,
            "figure_instances": 0, "holds": 0, "figures": 0, "takes": 0, "motion_minutes": 0.0}


def _empty_label(style: str) -> dict:
    return {"style": style, "instances": 0, "beats_in_pieces": 0, "takes": 0,
            "motion_minutes": 0.0, "take_beats": []}


def run_info(args) -> int:
    c = _load(args)
    s = summarise(c)
    if args.json:
        print(json.dumps(s, indent=1, default=_json_default))
        return 0
    print(f"corpus {s['root']}")
    print(f"{'style':10s} {'pieces':>6s} {'poor':>4s} {'beats':>6s} {'music':>7s} "
          f"{'figures':>7s} {'w/take':>6s} {'instances':>9s} {'takes':>5s} {'motion':>7s}  "
          f"capture")
    for st, d in s["styles"].items():
        cap = d["capture"] + (f", {len(d['derived_at_training'])} derived"
                              if d["derived_at_training"] else "")
        print(f"{STYLES.get(st, st):10s} {d['pieces']:6d} {d['pieces_poor_fit']:4d} "
              f"{d['beats']:6d} {d['music_minutes']:6.1f}m {d['figures']:7d} "
              f"{d['figures_with_takes']:6d} {d['figure_instances']:9d} {d['takes']:5d} "
              f"{d['motion_minutes']:6.2f}m  {cap}")
    print("\nmotion capture per style:")
    for st, d in s["styles"].items():
        print("  " + capture_line(STYLES.get(st, st), d))
    print("\nalignment fit (figure counts laid on the machine beats from start_pos):")
    for p in s["performances"]:
        f = p["fit"]
        flag = "ok  " if f.get("ok", True) else "POOR"
        detail = "; ".join(f.get("problems", []) + f.get("notes", []))
        err = f.get("end_pos_error_beats", 0.0)
        print(f"  {p['id']:6s} {flag} {p['figures']:3d} figures {p['beats']:4d} beats  "
              f"start beat {f.get('start_beat', 0):3d}  end_pos {err:+6.1f}"
              f" beats ({f.get('end_pos_reading', '-')})" + (f"  [{detail}]" if detail else ""))
    print("\nfigures (label: instances in pieces / beats there, takes / minutes):")
    line = []
    for lab, d in s["labels"].items():
        line.append(f"{lab} {d['instances']}/{d['beats_in_pieces']}b {d['takes']}t "
                    f"{d['motion_minutes'] * 60:.0f}s")
    for i in range(0, len(line), 4):
        print("  " + "   ".join(f"{x:26s}" for x in line[i:i + 4]).rstrip())
    if s["skeleton"]:
        k = s["skeleton"]
        print(f"\nskeleton: {k['joints']} joints, {k['dof']} values/frame, canonical height "
              f"{k['height_m']:.2f} m, {k['subjects']} captures; FK error over the takes "
              + (f"{s['fk_rms_mm']} mm RMS" if s["fk_rms_mm"] is not None
                 else "not measured (BVH takes)"))
    if s["notes"]:
        print(f"\nnotes ({len(s['notes'])}):")
        for n in s["notes"]:
            print(f"  - {n}")
    return 0


def _json_default(o):
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


def run_export(args) -> int:
    check_distinct([("-o", args.output)], [("DIR", args.dir)])
    out = output_path(args.output, args.force)
    c = _load(args)
    try:
        t = c.find_take(args.label)
    except KeyError:
        known = ", ".join(sorted(c.takes)[:12])
        raise LivedanceError(f"{args.dir}: no take or figure '{args.label}' (labels with takes: "
                             f"{known}{' ...' if len(c.takes) > 12 else ''})") from None
    sk = c.subjects.get(t.subject) if t.subject else None
    angles = t.angles
    if args.canonical or sk is None:
        if sk is not None:  # keep the feet on the floor: scale the root by the hip heights
            angles = c.skeleton.retarget(angles, sk)
        sk = c.skeleton
    write_bvh(out, sk, angles, t.fps, units=args.units)
    print(f"{out}: {t.take} ({t.label}), {len(angles)} frames at {t.fps:g} fps, "
          f"{t.n_beats} beats, skeleton {sk.name}")
    return 0
