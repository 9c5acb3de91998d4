"""A new song through the trained models: beats, style, and a choreography (thesis §6.3.1).

:func:`analyse_song` decodes the song once and computes what the models need (CSCC and MFCC
frames, beats with bar positions, the style); :func:`choreograph_song` decodes a figure
sequence on its beat/bar lattice with one of the five scenarios.  ``livedance choreograph``,
``livedance render`` and ``livedance demo`` all go through these two functions.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, replace

import numpy as np

from livedance.data.corpus import label_key
from livedance.errors import LivedanceError
from livedance.motion.synthesize import MotionGenerator


@dataclass
class SongAnalysis:
    """``y``: mono audio at ``sr`` Hz; ``beats`` (n,) s; ``beat_in_bar`` (n,) 1 = downbeat,
    counted in the style's meter (``tracked_beat_in_bar``: as the beat tracker gave them);
    ``style``/``confidence`` from the classifier (or forced); ``feats``: ``{"cscc", "mfcc"}``;
    ``tracked_beats``/``beat_strength``: every beat the tracker found and how strongly each
    was heard (``beats`` is every other one of them where the style is danced at half the
    tracked tempo: :func:`with_style`)."""

    path: str
    y: np.ndarray
    sr: int
    beats: np.ndarray
    beat_in_bar: np.ndarray
    style: str
    confidence: float
    feats: dict
    tracked_beat_in_bar: np.ndarray | None = None
    tracked_beats: np.ndarray | None = None
    beat_strength: np.ndarray | None = None

    @property
    def duration(self) -> float:
        return len(self.y) / float(self.sr)


def analyse_song(path: str | os.PathLike, model, style: str | None = None) -> SongAnalysis:
    """Decode ``path`` and compute its beats, features and style for ``model``."""
    from livedance.audio.io import load_audio
    from livedance.learn.beatsource import track_beats
    from livedance.learn.features import SR, song_features

    y, sr = load_audio(path, sr=SR)
    feats = song_features(path, ("cscc", "mfcc"), SR, y=y)  # cached by file content
    try:
        beats, beat_in_bar, strength = track_beats(y, sr, strength=True)
    except LivedanceError as exc:
        raise LivedanceError(f"{path}: {exc}") from exc
    song = SongAnalysis(str(path), y, sr, beats, beat_in_bar, "", 0.0, feats, beat_in_bar,
                        beats, strength)
    if style:
        return with_style(song, model, style)
    style, conf = model.classify(feats["mfcc"], beats, beat_in_bar)
    return with_style(song, model, style, float(conf))


def with_style(song: SongAnalysis, model, style: str, confidence: float = 1.0) -> SongAnalysis:
    """``song`` danced as ``style``: on every other tracked beat where half the tracked tempo
    is the style's more probable tempo (:meth:`~livedance.learn.style.StyleClassifier.octave`:
    a slow rumba the tracker took at double tempo; the set heard more strongly,
    :func:`~livedance.learn.beatsource.halve`), as the live engine dances it; its bars
    re-counted in that style's meter (from the tracker's own bar positions).  Raises for a
    style the model does not know."""
    from livedance.learn.beatsource import halve, with_meter

    if style not in model.style.styles_:
        raise LivedanceError(f"--style {style}: the model knows "
                             f"{', '.join(model.style.styles_)}")
    tracked = song.tracked_beat_in_bar if song.tracked_beat_in_bar is not None \
        else song.beat_in_bar
    beats = song.tracked_beats if song.tracked_beats is not None else song.beats
    if len(beats) == len(tracked) and len(beats) > 2:
        bpm = 60.0 / max(float(np.median(np.diff(beats))), 1e-3)
        if model.style.octave(style, bpm) == 0.5:
            beats, tracked = halve(beats, tracked, song.beat_strength)
    bib = with_meter(tracked, model.meters.get(style, int(tracked.max())))
    return replace(song, style=style, confidence=confidence, beats=beats, beat_in_bar=bib)


def choreograph_song(song: SongAnalysis, model, scenario: str = "best", seed: int = 0
                     ) -> list[dict]:
    """Figure rows ``{label, start_beat, n_beats, start_s, end_s, motion, motion_source}``
    (beats from the first tracked beat) for ``song`` with the given scenario; ``motion`` is
    ``"captured"``, ``"derived"`` or ``"none"`` and ``motion_source`` names the capture the
    figure's motion was made from (:meth:`~livedance.learn.model.DanceModel.motion_source`).
    Raises if no figure fits."""
    from livedance.learn.model import segments_to_json, song_matrix

    if not model.style_labels(song.style):
        raise LivedanceError(f"style {song.style}: the model has no figures for it (its "
                             f"training pieces of that style were music only); try --style")
    X = song_matrix(song.feats["cscc"], model.config["pool"])
    segs = model.choreograph(X, song.beats, song.beat_in_bar, song.style, scenario, seed)
    if not segs:
        raise LivedanceError(f"{song.path}: too few beats to place a figure")
    rows = segments_to_json(segs, song.beats)
    for r in rows:
        key = label_key(r["label"], song.style)
        r["motion"], r["motion_source"] = model.motion_kind(key), model.motion_source(key)
    return rows


def choreography_document(song: SongAnalysis, figures: list[dict], scenario: str,
                          seed: int) -> dict:
    """The JSON document ``livedance choreograph`` writes."""
    from livedance.data.corpus import STYLES

    return {"song": song.path, "style": song.style,
            "style_name": STYLES.get(song.style, song.style),
            "style_confidence": round(song.confidence, 3), "scenario": scenario, "seed": seed,
            "tempo_bpm": round(60.0 / float(np.median(np.diff(song.beats))), 1)
            if len(song.beats) > 1 else None,
            "figures": figures}


def dance_song(song, model, figures: list[dict], method: str = "mlpg", variation: float = 0.5,
               seed: int = 0, fps: float = 60.0, start: float = 0.0,
               duration: float | None = None):
    """Motion for the choreography rows ``figures`` of ``song`` → :class:`Motion`.

    Only the figures overlapping ``[start, start + duration)`` are generated; frames cover
    exactly that window (clipped to the danced part of the song).
    """
    if model.dance is None:
        raise LivedanceError("the model has no dance-figure (motion) models; retrain it with "
                             "motion capture")
    motions = model.motions()
    keys = [label_key(f["label"], song.style) for f in figures]
    movable = [k for k in keys if not k.endswith("-HOLD")]
    if not movable or sum(k in motions for k in movable) < 0.5 * len(movable):
        have = sorted({k.split("-")[0] for k in motions if k.split("-")[1] not in ("0", "HOLD")})
        raise LivedanceError(
            f"{song.path}: the model has no motion capture of {song.style} figures (the "
            f"training corpus has none); pass --style with one of {', '.join(have)}")
    end = start + duration if duration is not None else figures[-1]["end_s"]
    t_a = max(start, figures[0]["start_s"])
    t_b = min(end, figures[-1]["end_s"])
    if t_b <= t_a:
        raise LivedanceError(f"{song.path}: nothing is danced between {start:g} s and {end:g} s "
                             f"(the dance spans {figures[0]['start_s']:g}–"
                             f"{figures[-1]['end_s']:g} s)")
    sel = [(k, f["start_beat"], f["n_beats"]) for k, f in zip(keys, figures)
           if f["end_s"] > t_a and f["start_s"] < t_b]
    gen = MotionGenerator(model.skeleton(), motions, fps=fps, method=method,
                          variation=variation, seed=seed)
    return gen.generate(sel, song.beats, t_start=t_a, t_end=t_b)
