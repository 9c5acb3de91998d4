"""The one module of :mod:`livedance.abtest` that touches livedance's dance pipeline.

A song goes song → figures → motion → MP4 exactly as ``livedance render`` does it
(:func:`~livedance.learn.song.analyse_song`, :func:`~livedance.learn.song.choreograph_song`,
``dance_song`` and ``export_motion``), with no caption, so that nothing but the dance differs
between conditions.  The expert's original choreography of a corpus piece is danced with its
capture takes as ``bench/motion.py``'s ``real`` rows: each figure's capture take put on the
beat grid (:func:`~livedance.motion.synthesize.figure_frames`) and laid on the music's beats
by :class:`~livedance.motion.synthesize.MotionGenerator` with a tight static stream and no
variation.  Every livedance-internal import of the kit is here, at the top.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

# ``dance_song`` and ``export_motion`` live in the CLI for now; the redesign moves them out
# (re-point this one line).
from livedance.corpus import load_corpus
from livedance.data.corpus import label_key
from livedance.errors import LivedanceError
from livedance.learn.modelfile import default_model_path, load_model
from livedance.learn.song import analyse_song, choreograph_song, dance_song, with_style
from livedance.motion.synthesize import FigureMotion, MotionGenerator, figure_frames
from livedance.sinks.video import export_motion

__all__ = ["load_model_file", "read_corpus", "analyse", "restyle", "choreograph",
           "capture_motions", "original_motion", "synthesised_motion", "write_clip",
           "motion_styles"]

#: MotionGenerator settings of the original (bench/motion.py ``real``): the capture's own
#: trajectory (tight static stream, loosened ×20 at figure boundaries), no variation.
ORIGINAL_GENERATOR = {"method": "mlpg", "variation": 0.0, "static_std": (1e-3, 1e-3),
                      "boundary_loosen": 20.0}

_MODELS: dict[str, object] = {}


def load_model_file(path: str | os.PathLike | None):
    """The model at ``path`` (``None``: the shipped default, as the CLI's ``--model``),
    loaded once per process."""
    p = Path(path) if path else default_model_path()
    if path is None and not p.exists():
        raise LivedanceError(f"{p}: no default model; train one with 'livedance train CORPUS "
                             f"-o {p}' or name a model in the table")
    key = str(p.resolve()) if p.exists() else str(p)
    if key not in _MODELS:
        _MODELS[key] = load_model(p)
    return _MODELS[key]


def motion_styles(model) -> set[str]:
    """Styles the model has motion (capture-trained dance-figure models) for."""
    if model.dance is None:
        return set()
    return {k.split("-")[0] for k in model.motions()
            if k.split("-")[-1] not in ("0", "HOLD")}


def read_corpus(root: str | os.PathLike):
    """The corpus at ``root`` (:func:`livedance.corpus.load_corpus`, captures solved
    once and cached), quietly."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load_corpus(root, progress=False)


def analyse(path: str | os.PathLike, model, style: str | None = None):
    """Beats, bars, features and style of the song at ``path`` (``SongAnalysis``)."""
    return analyse_song(path, model, style)


def restyle(song, model):
    """``song`` (analysed with another model) with its bars counted in ``model``'s meter."""
    return with_style(song, model, song.style, song.confidence)


def choreograph(song, model, scenario: str, seed: int) -> list[dict]:
    """Figure rows of ``song`` for a §6.3.1 ``scenario`` (the whole song is decoded)."""
    return choreograph_song(song, model, scenario, seed)


def capture_motions(corpus, model, take: int = 0) -> dict[str, FigureMotion]:
    """``label → FigureMotion`` whose trajectory is the ``take``-th capture take (modulo the
    takes there are) of each figure the model knows, on the model's skeleton; the model's
    H^d statistics come along for the generator's dynamic stream."""
    sk = model.skeleton()
    out = {}
    for lab, m in model.motions().items():
        takes = corpus.takes.get(lab) or []
        if not takes:
            continue
        tk = takes[take % len(takes)]
        fr = figure_frames(tk.angles, tk.n_beats, sk, corpus.subjects.get(tk.subject))
        out[lab] = FigureMotion(lab, m.n_beats, m.transmat, m.means, m.covars, fr)
    return out


def original_motion(model, motions: dict[str, FigureMotion], perf, fps: float, start: float,
                    end: float, seed: int = 0):
    """The expert's choreography of corpus piece ``perf`` between ``start`` and ``end`` (s),
    danced with ``motions`` (:func:`capture_motions`) on the piece's beats → ``Motion``."""
    sel, cover = [], None
    for f in perf.figures:
        if f.end_beat >= len(perf.beats):
            break
        a, b = float(perf.beats[f.start_beat]), float(perf.beats[f.end_beat])
        if b > start and a < end:
            sel.append((label_key(f.label, perf.style), f.start_beat, f.n_beats))
            cover = (a if cover is None else cover[0], b)
    if not sel or cover[0] > start + 1e-6 or cover[1] < end - 1e-6:
        raise LivedanceError(f"{perf.id}: the expert's figures do not cover "
                             f"{start:.2f}–{end:.2f} s")
    gen = MotionGenerator(model.skeleton(), motions, fps=fps, seed=seed, **ORIGINAL_GENERATOR)
    return gen.generate(sel, perf.beats, t_start=start, t_end=end)


def synthesised_motion(song, model, figures: list[dict], method: str, variation: float,
                       seed: int, fps: float, start: float, end: float):
    """Motion of the choreography ``figures`` between ``start`` and ``end`` (s), as
    ``livedance render`` makes it."""
    return dance_song(song, model, figures, method, variation, seed, fps, start, end - start)


def write_clip(path: str | os.PathLike, song, model, motion, size: tuple[int, int]) -> int:
    """``motion`` rendered as an H.264/AAC MP4 with the song, without caption; frames."""
    return export_motion(path, motion, model.skeleton(), song.beats, song.beat_in_bar, song.path,
                         size, force=False,
                         caption=False, progress=False)
