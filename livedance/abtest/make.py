"""``abtest make``: songs or a corpus → a kit of A/B clips, a blind manifest and a key.

The steps (each parallel over songs or segments with joblib, with a tqdm bar on stderr):

1. analyse every song once (beats, bars, features, style; corpus pieces keep their style);
2. lay out the segments on bar lines (:func:`~livedance.abtest.layout.make_layout`) inside
   the span every condition dances (for corpus pieces: the expert's figures without the
   start/end poses);
3. choreograph each song once per scenario, model and seed its segments need (the whole song
   is decoded, as ``livedance choreograph`` does);
4. render both clips of every segment: same window, frame rate, size, camera and audio, no
   caption, so that only the dance differs.

The kit is built in a hidden folder next to ``out`` and renamed onto it when complete, so an
interrupted ``make`` never leaves a half kit where a finished one is expected.
"""

from __future__ import annotations

import os
import shutil
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from joblib import Parallel, delayed
from tqdm import tqdm

from livedance.abtest import render
from livedance.abtest.conditions import ORIGINAL, Table, table_6_3
from livedance.abtest.layout import SongSpan, make_layout
from livedance.abtest.manifest import (
    CLIPS,
    KEY,
    MANIFEST,
    clip_names,
    key_document,
    manifest_document,
    write_json,
)
from livedance.errors import LivedanceError, check_readable_file

AUDIO_EXTENSIONS = (".mp3", ".wav", ".flac", ".ogg", ".m4a", ".aiff", ".aif")


def _pose(label: str) -> bool:
    return label.endswith("-0") or label.upper() == "HOLD"


def original_span(perf) -> tuple[float, float] | None:
    """Seconds ``(lo, hi)`` of the expert's figures of ``perf`` on its beats, without the
    start/end poses (figure 0) and holds at either end; ``None`` if nothing is left."""
    figs = [f for f in perf.figures if f.end_beat < len(perf.beats)]
    while figs and _pose(figs[0].label):
        figs = figs[1:]
    while figs and _pose(figs[-1].label):
        figs = figs[:-1]
    if not figs:
        return None
    return float(perf.beats[figs[0].start_beat]), float(perf.beats[figs[-1].end_beat])


def _analyse_job(sid: str, path: str, style: str | None):
    """``(id, SongAnalysis or None, error message or None)``."""
    model = render.load_model_file(None)
    try:
        return sid, render.analyse(path, model, style), None
    except LivedanceError as exc:
        return sid, None, str(exc)


def _choreograph_job(sid: str, song, needs: list[tuple[str | None, str, int]]):
    out = {}
    for model_path, scenario, seed in needs:
        model = render.load_model_file(model_path)
        s = song if model_path is None else render.restyle(song, model)
        out[(model_path, scenario, seed)] = render.choreograph(s, model, scenario, seed)
    return sid, out


def _render_job(seg: dict, song, sides: list[dict], fps: float, size: tuple[int, int]):
    """Both clips of one segment; returns ``(segment index, [(frames, t0)] per side)``."""
    done = []
    for side in sides:
        if side["kind"] == ORIGINAL:
            model = render.load_model_file(None)
            motion = render.original_motion(model, side["motions"], side["perf"], fps,
                                            seg["start"], seg["end"], seed=0)
        else:
            model = render.load_model_file(side["model"])
            s = song if side["model"] is None else render.restyle(song, model)
            motion = render.synthesised_motion(s, model, side["figures"], side["method"],
                                               side["variation"], side["seed"], fps,
                                               seg["start"], seg["end"])
        if abs(motion.t0 - seg["start"]) > 0.5 / fps:
            raise LivedanceError(f"{song.path}: the {side['name']} dance starts at "
                                 f"{motion.t0:.2f} s, after the segment's {seg['start']:.2f} s")
        n = render.write_clip(side["path"], song, model, motion, size)
        done.append((n, float(motion.t0)))
    if done[0][0] != done[1][0]:
        raise LivedanceError(f"{song.path}: segment {seg['start']:.2f} s: the two clips have "
                             f"{done[0][0]} and {done[1][0]} frames")
    return seg["index"], done


def _sources(inputs: list[str], style: str | None, pieces: list[str] | None = None):
    """``(sources, corpus)``: ``sources`` = ``[(id, audio path, performance or None, style)]``;
    ``pieces``: only these corpus piece ids."""
    if len(inputs) == 1 and Path(inputs[0]).is_dir():
        corpus = render.read_corpus(inputs[0])
        styles = render.motion_styles(render.load_model_file(None))
        out = []
        for p in corpus.performances:
            if p.audio is None or not Path(p.audio).is_file() or p.style not in styles:
                continue
            if not p.fit.get("ok", True) or (style and p.style != style):
                continue
            if pieces and p.id not in pieces:
                continue
            out.append((p.id, str(p.audio), p, p.style))
        if pieces:
            have = {o[0] for o in out}
            miss = [x for x in pieces if x not in have]
            if miss:
                raise LivedanceError(f"{inputs[0]}: no usable piece {', '.join(miss)} (pieces "
                                     f"need music, a clean fit and a style with capture)")
        if not out:
            raise LivedanceError(f"{inputs[0]}: no piece with music, a clean fit of its "
                                 f"figures and a style the model can dance "
                                 f"({', '.join(sorted(styles)) or 'none'})")
        return out, corpus
    out, seen = [], set()
    for s in inputs:
        if not Path(s).exists():
            raise LivedanceError(f"{s}: no such corpus folder or song")
        p = check_readable_file(s)
        if p.suffix.lower() not in AUDIO_EXTENSIONS:
            raise LivedanceError(f"{p}: not a song (expected {', '.join(AUDIO_EXTENSIONS)}) "
                                 f"nor a corpus folder")
        sid, k = p.stem, 1
        while sid in seen:
            k += 1
            sid = f"{p.stem}-{k}"
        seen.add(sid)
        out.append((sid, str(p), None, style))
    return out, None


def check_out_dir(out: str | os.PathLike, force: bool) -> Path:
    """``out`` may become the kit: absent, empty, or (with ``force``) replaced."""
    o = Path(out)
    if o.exists() and not o.is_dir():
        raise LivedanceError(f"{o}: exists and is not a directory")
    if o.is_dir() and any(o.iterdir()) and not force:
        raise LivedanceError(f"{o}: already exists and is not empty (use --force to replace)")
    parent = o.resolve().parent
    if not parent.is_dir():
        raise LivedanceError(f"{o}: directory {parent} does not exist")
    if not os.access(parent, os.W_OK):
        raise LivedanceError(f"{o}: directory {parent} is not writable")
    return o


def make_kit(inputs: list[str], out: str | os.PathLike, table: Table | None = None,
             seconds: float = 15.0, seed: int = 0, size: tuple[int, int] = (640, 360),
             fps: float = 30.0, style: str | None = None, jobs: int | None = None,
             force: bool = False, progress: bool = True, title: str = "",
             pieces: list[str] | None = None) -> dict:
    """Build the kit in ``out`` (see the module docstring); returns a summary with timings.

    Parameters
    ----------
    inputs : a corpus folder (one path), or song files.
    table : conditions and cells (default: Table 6.3, without the original for songs).
    seconds : target segment length (s); segments are whole bars.
    seed : the layout's (and the order's) random seed.
    size, fps : clip size (W, H) in pixels and frame rate (Hz), the same for every clip.
    style : force a style code for songs (or keep only that style's corpus pieces).
    jobs : worker processes (default: the machine's cores).
    pieces : only these corpus pieces (ids such as ``"R-3"``).
    """
    t_all = time.perf_counter()
    o = check_out_dir(out, force)
    if not 10 <= fps <= 120:
        raise LivedanceError(f"--fps {fps:g}: must be between 10 and 120")
    render.load_model_file(None)  # the default model: one clear error if it is missing
    sources, corpus = _sources([str(i) for i in inputs], style, pieces)
    if pieces and corpus is None:
        raise LivedanceError("--pieces picks pieces of a corpus folder; songs were given")
    table = table or table_6_3(with_original=corpus is not None)
    if table.needs_original and corpus is None:
        raise LivedanceError("the table has the original choreography, which only corpus "
                             "pieces have; give a corpus folder or drop 'original'")
    for c in table.conditions.values():
        if not c.is_original:
            render.load_model_file(c.model)
    jobs = jobs or os.cpu_count() or 1
    bar = dict(file=sys.stderr, disable=not progress, leave=False)
    timing = {}

    # 1. analysis
    t = time.perf_counter()
    songs, skipped = {}, {}
    with tqdm(total=len(sources), desc="analysing songs", unit="song", **bar) as pb:
        par = Parallel(n_jobs=min(jobs, len(sources)), return_as="generator_unordered")
        for sid, song, err in par(delayed(_analyse_job)(sid, path, st)
                                  for sid, path, _, st in sources):
            if err is not None:
                if corpus is None:  # a song the user named: its error is the answer
                    raise LivedanceError(err)
                skipped[sid] = err
                if progress:
                    tqdm.write(f"skipping piece {sid}: {err}", file=sys.stderr)
            else:
                songs[sid] = song
            pb.update()
    timing["analyse_s"] = time.perf_counter() - t
    sources = [src for src in sources if src[0] in songs]
    if not sources:
        raise LivedanceError(f"{inputs[0]}: no piece could be analysed "
                             f"({'; '.join(skipped.values())})")

    # 2. layout
    spans, info = [], {}
    for sid, path, perf, _ in sources:
        song = songs[sid]
        lo, hi = float(song.beats[0]), float(song.beats[-1])
        if perf is not None:
            span = original_span(perf)
            if span is None:
                continue
            lo, hi = max(lo, span[0]), min(hi, span[1])
            down = perf.beats[perf.beat_in_bar == 1]
        else:
            down = song.beats[song.beat_in_bar == 1]
        spans.append(SongSpan(sid, tuple(float(d) for d in down), lo, hi))
        info[sid] = {"path": path, "style": song.style,
                     "tempo_bpm": round(60.0 / float(np.median(np.diff(song.beats))), 1),
                     "bars": "expert annotation" if perf is not None else "tracked"}
    layout = make_layout(spans, [c.segments for c in table.cells], seconds, seed)

    # 3. choreographies each song's segments need
    def side_spec(seg, side):
        cell = table.cells[seg.cell]
        cond = table.conditions[cell.a if side == "a" else cell.b]
        variant = 1 if (side == "b" and cell.diagonal) else 0
        return cond, variant

    needs: dict[str, set] = {}
    for seg in layout.segments:
        for side in "ab":
            cond, v = side_spec(seg, side)
            if not cond.is_original:
                needs.setdefault(seg.song, set()).add((cond.model, cond.choreography,
                                                       cond.seed + v))
    t = time.perf_counter()
    figures: dict[tuple, list] = {}
    if needs:
        with tqdm(total=len(needs), desc="choreographing", unit="song", **bar) as pb:
            par = Parallel(n_jobs=min(jobs, len(needs)), return_as="generator_unordered")
            for sid, rows in par(delayed(_choreograph_job)(sid, songs[sid], sorted(
                    n, key=str)) for sid, n in needs.items()):
                for k, v in rows.items():
                    figures[(sid, *k)] = v
                pb.update()
    timing["choreograph_s"] = time.perf_counter() - t

    # 4. rendering
    perfs = {sid: perf for sid, _, perf, _ in sources}
    real = {}
    for seg in layout.segments:
        for side in "ab":
            cond, v = side_spec(seg, side)
            if cond.is_original and v not in real:
                real[v] = render.capture_motions(corpus, render.load_model_file(None), v)
    clips = clip_names(layout)
    tmp = o.resolve().parent / f".{o.name}.partial-{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    (tmp / CLIPS).mkdir(parents=True)
    try:
        jobs_list = []
        for seg in layout.segments:
            sides = []
            for side in "ab":
                cond, v = side_spec(seg, side)
                spec = {"name": cond.name, "kind": ORIGINAL if cond.is_original else "synth",
                        "path": str(tmp / CLIPS / clips[(seg.index, side)])}
                if cond.is_original:
                    spec.update(perf=perfs[seg.song], motions=real[v])
                else:
                    spec.update(model=cond.model, method=cond.method, variation=cond.variation,
                                seed=cond.seed + v,
                                figures=figures[(seg.song, cond.model, cond.choreography,
                                                 cond.seed + v)])
                sides.append(spec)
            light = replace(songs[seg.song], feats={})
            jobs_list.append(({"index": seg.index, "start": seg.start, "end": seg.end}, light,
                              sides))
        t = time.perf_counter()
        frames = {}
        with tqdm(total=len(jobs_list), desc="rendering segments", unit="segment", **bar) as pb:
            par = Parallel(n_jobs=min(jobs, len(jobs_list)), return_as="generator_unordered")
            for idx, done in par(delayed(_render_job)(seg, song, sides, fps, size)
                                 for seg, song, sides in jobs_list):
                frames[idx] = done[0][0]
                pb.update()
        timing["render_s"] = time.perf_counter() - t
        timing["total_s"] = time.perf_counter() - t_all
        key = key_document(layout, table, clips, info)
        key["clips"] = {"fps": fps, "width": size[0], "height": size[1],
                        "frames": {str(k): v for k, v in sorted(frames.items())}}
        key["skipped"] = skipped
        key["made"] = {"jobs": jobs, **{k: round(v, 2) for k, v in timing.items()}}
        write_json(tmp / KEY, key)
        write_json(tmp / MANIFEST, manifest_document(layout, clips, title or "A/B dance test"))
        if o.exists():
            old = o.resolve().parent / f".{o.name}.old-{os.getpid()}"
            os.replace(o, old)
            os.replace(tmp, o)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, o)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    return {"out": str(o), "segments": len(layout.segments), "trials": len(layout.trials),
            "clips": 2 * len(layout.segments), "songs": len({s.song for s in layout.segments}),
            "timing": timing, "jobs": jobs, "skipped": skipped}
