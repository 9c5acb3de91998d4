"""Reader for the ChoreoNet ballroom corpus (Ye et al., ACM MM 2020).

Layout under ``root`` (the ``choreonet/`` directory, see ``shared/data/README.md``)::

    choreography/{C,R,T,W}.json   one object per dance: dance_id, start_pos (25 fps frame),
                                  end_pos, movements ("<style>-<figure>-<take>", HOLD, START),
                                  durations (beats of each movement)
    music/<S>/<id>.mp3            the dance's music (any format livedance decodes)
    beats/<S>/<id>.beats          machine beats "time_s<TAB>beat_in_bar"
    movement_interval.csv         where each figure take lies in the capture (80 Hz)
    raw_c3d/*.c3d                 Vicon marker capture

Alignment (:func:`load_performances`).  The JSON's frame counts drift by several beats, so the
figure sequence is laid on the machine beats instead: the first figure starts on the tracked beat
nearest ``start_pos / 25`` s and each figure lasts its ``durations`` count of beats.  Where the
dance runs past the last tracked beat but still lies inside the audio (the tracker stopped early,
e.g. tango 7), the beat grid is extended at the median period of the last 16 beats and the number
of invented beats is recorded.  ``end_pos`` is, per the authors, where the last figure starts; on
many pieces it is where the dance ends: both readings are tried and the closer one is reported.

Movement names: ``<style>-<figure>-<take>`` becomes label ``<style>-<figure>`` with that take;
``HOLD`` (stay still until the next figure) stays :data:`~livedance.data.corpus.HOLD`; figure ``0``
takes are the start/end poses (``FigureSpan.is_pose``); tango's ``START`` (the 16-beat opening
stand before the first step) is read as the style's start pose ``<style>-0`` with no take.
"""

from __future__ import annotations

import json
import os
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from livedance.audio.io import SUPPORTED_EXTENSIONS, audio_info
from livedance.data.beatfile import read_beats
from livedance.data.corpus import HOLD, STYLES, FigureSpan, Performance
from livedance.errors import LivedanceError, check_readable_dir, check_readable_file

#: Frame rate of ``start_pos`` / ``end_pos`` in the choreography JSON.
CHOREO_FPS = 25.0
#: Capture rate of ``raw_c3d`` and of the frames in ``movement_interval.csv``.
CAPTURE_FPS = 80.0

#: A piece is flagged (``fit["ok"] = False``) when ``end_pos`` is further than this from both of
#: its readings (beats) ...
END_TOLERANCE_BEATS = 4.0
#: ... or when more than this many beats had to be extrapolated past the tracked ones.
MAX_EXTRAPOLATED_BEATS = 8

#: A figure take's name in ``movement_interval.csv``: ``<style>-<figure>-<take>``.
MOVE_RE = re.compile(r"^([A-Z])-(\d+)-(\d+)$")


class ChoreoNetWarning(UserWarning):
    """A ChoreoNet piece was skipped, flagged or repaired; the message says which and why."""


@dataclass
class Dance:
    """One entry of ``choreography/<S>.json`` as read, before alignment."""

    style: str
    id: str
    start_pos: int
    end_pos: int
    movements: list[str]
    durations: list[int]
    source: Path = field(default_factory=Path)


def parse_movement(style: str, name: str) -> tuple[str, str | None]:
    """Map a JSON movement name to ``(label, take)``.

    ``"C-3-2"`` → ``("C-3", "C-3-2")``; ``"HOLD"`` → ``(HOLD, None)``; ``"START"`` →
    ``("<style>-0", None)``.  Raises ``ValueError`` on anything else.
    """
    if name == HOLD:
        return HOLD, None
    if name == "START":
        return f"{style}-0", None
    m = MOVE_RE.match(name)
    if not m or m.group(1) != style:
        raise ValueError(f"unexpected movement name {name!r} in style {style}")
    return f"{m.group(1)}-{int(m.group(2))}", name


def read_choreography(path: str | os.PathLike) -> list[Dance]:
    """Read one ``choreography/<S>.json`` file; malformed content → :class:`LivedanceError`."""
    p = check_readable_file(path)
    style = p.stem
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise LivedanceError(f"{p}: not valid JSON ({exc})") from exc
    if not isinstance(data, list):
        raise LivedanceError(f"{p}: expected a list of dances, got {type(data).__name__}")
    dances = []
    for k, d in enumerate(data):
        where = f"{p}: dance #{k}"
        if not isinstance(d, dict):
            raise LivedanceError(f"{where}: expected an object")
        missing = [x for x in ("dance_id", "start_pos", "end_pos", "movements", "durations")
                   if x not in d]
        if missing:
            raise LivedanceError(f"{where}: missing field(s) {', '.join(missing)}")
        mov, dur = d["movements"], d["durations"]
        if not isinstance(mov, list) or not isinstance(dur, list) or len(mov) != len(dur):
            raise LivedanceError(f"{where}: movements and durations must be lists of equal length")
        if not mov:
            raise LivedanceError(f"{where}: empty movement list")
        if not all(isinstance(x, int) and x > 0 for x in dur):
            raise LivedanceError(f"{where}: durations must be positive integers (beats)")
        for name in mov:
            try:
                parse_movement(style, name)
            except ValueError as exc:
                raise LivedanceError(f"{where}: {exc}") from exc
        for key in ("start_pos", "end_pos"):
            if not isinstance(d[key], (int, float)) or d[key] < 0:
                raise LivedanceError(f"{where}: {key} must be a non-negative frame number")
        st = d.get("dance_type", style)
        if st != style:
            raise LivedanceError(f"{where}: dance_type {st!r} in file for style {style!r}")
        dances.append(Dance(style, str(d["dance_id"]), int(d["start_pos"]), int(d["end_pos"]),
                            [str(x) for x in mov], [int(x) for x in dur], p))
    return dances


def _audio_duration(path: Path) -> float | None:
    """Length of an audio file in s from its container header (PyAV: quiet and fast on mp3),
    else from libsndfile; ``None`` if neither can tell."""
    try:
        import av

        with av.open(str(path)) as c:
            if c.duration:
                return c.duration / 1e6
    except Exception:  # noqa: BLE001 - any decoder failure: fall back to libsndfile
        pass
    try:
        return audio_info(path).duration
    except LivedanceError:
        return None


def _extend_beats(t: np.ndarray, bib: np.ndarray, meter: int, n_total: int
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Extend the beat grid to ``n_total`` beats at the median period of the last 16 beats."""
    n = len(t)
    if n_total <= n:
        return t, bib
    period = float(np.median(np.diff(t[-17:]))) if n > 1 else 0.5
    k = np.arange(1, n_total - n + 1)
    t_new = np.concatenate([t, t[-1] + k * period])
    if bib[-1] > 0:
        b_new = (bib[-1] - 1 + k) % meter + 1
    else:
        b_new = np.zeros_like(k)
    return t_new, np.concatenate([bib, b_new]).astype(int)


def align_dance(dance: Dance, beats: np.ndarray, beat_in_bar: np.ndarray,
                audio_duration: float | None = None, audio: Path | None = None
                ) -> Performance | None:
    """Lay one dance's figure sequence on its beats; ``None`` if the counts cannot fit.

    Returns a :class:`Performance` whose ``fit`` holds: ``start_pos_s``, ``start_beat``,
    ``start_offset_s`` (tracked beat − start_pos), ``start_beat_in_bar``, ``n_beats`` (counted),
    ``tracked_beats``, ``extrapolated_beats``, ``end_pos_s``, ``end_pos_reading``
    (``"dance_end"`` or ``"last_figure_start"``), ``end_pos_error_beats`` (signed, end_pos minus
    that reading), ``ok``, ``problems`` (why ``ok`` is False) and ``notes`` (repairs that do not
    make the fit poor: a few extrapolated beats, or many when ``end_pos`` confirms them within a
    beat; a last figure cut by the end of the music).  Beats from index ``tracked_beats`` on are
    extrapolated.  When even the last figure's start lies past the end of the audio, returns
    ``None``.
    """
    t, bib = np.asarray(beats, float), np.asarray(beat_in_bar, int)
    meter = int(bib.max()) if bib.max() > 0 else (3 if dance.style == "W" else 4)
    period = float(np.median(np.diff(t))) if len(t) > 1 else 0.5
    start_s = dance.start_pos / CHOREO_FPS
    end_s = dance.end_pos / CHOREO_FPS
    i0 = int(np.argmin(np.abs(t - start_s)))
    dur = np.asarray(dance.durations, int)
    n_counted = int(dur.sum())
    end_beat = i0 + n_counted              # the boundary after the last figure
    n_needed = end_beat + 1                # that boundary must be a beat of the grid
    problems: list[str] = []   # make the fit poor (ok = False)
    notes: list[str] = []      # repairs that the alignment itself confirms
    starts = i0 + np.concatenate([[0], np.cumsum(dur)[:-1]])
    n_last = int(dur[-1])
    n_extra = max(0, n_needed - len(t))
    if n_extra:
        t2, b2 = _extend_beats(t, bib, meter, n_needed)
        limit = (audio_duration if audio_duration is not None else t[-1]) + period
        if t2[end_beat] > limit:
            # only the last figure (typically the end pose) may be cut by the end of the music
            fits = np.nonzero(t2[int(starts[-1]):] <= limit)[0]
            n_last = int(fits[-1]) if len(fits) else 0
            if n_last < 1:
                return None
            notes.append(f"last figure cut from {dur[-1]} to {n_last} beats by the end of the "
                         f"music")
            n_extra = max(0, int(starts[-1]) + n_last + 1 - len(t))
        t, bib = t2[: len(t) + n_extra], b2[: len(t) + n_extra]
    figures = []
    for k, (name, s, d) in enumerate(zip(dance.movements, starts, dur, strict=True)):
        label, take = parse_movement(dance.style, name)
        figures.append(FigureSpan(label, int(s), n_last if k == len(dur) - 1 else int(d), take))
    # end_pos as a fractional beat index on the (possibly extended) grid
    if end_s > t[-1]:
        end_idx = len(t) - 1 + (end_s - t[-1]) / period
    elif end_s < t[0]:
        end_idx = (end_s - t[0]) / period
    else:
        end_idx = float(np.interp(end_s, t, np.arange(len(t))))
    readings = {"dance_end": end_idx - end_beat,
                "last_figure_start": end_idx - int(starts[-1])}
    reading = min(readings, key=lambda k: abs(readings[k]))
    err = float(readings[reading])
    offset = float(t[i0] - start_s)
    if abs(err) > END_TOLERANCE_BEATS:
        problems.append(f"end_pos is {err:+.1f} beats from the counted {reading.replace('_', ' ')}")
    if n_extra:
        msg = f"{n_extra} beats extrapolated past the last tracked beat"
        if n_extra <= MAX_EXTRAPOLATED_BEATS or abs(err) <= 1.0:
            notes.append(msg + (" (end_pos agrees)" if n_extra > MAX_EXTRAPOLATED_BEATS else ""))
        else:
            problems.append(msg)
    if abs(offset) > 0.5 * period:
        notes.append(f"start_pos is {-offset:+.2f} s from the first figure's beat")
    ok = not problems
    fit = {
        "start_pos_s": start_s,
        "start_beat": i0,
        "start_offset_s": round(offset, 4),
        "start_beat_in_bar": int(bib[i0]),
        "n_beats": n_counted,
        "tracked_beats": int(len(beats)),
        "extrapolated_beats": int(n_extra),
        "beat_period_s": round(period, 4),
        "end_pos_s": end_s,
        "end_pos_reading": reading,
        "end_pos_error_beats": round(err, 2),
        "ok": bool(ok),
        "problems": problems,
        "notes": notes,
    }
    return Performance(id=f"{dance.style}-{dance.id}", style=dance.style, audio=audio,
                       beats=t, beat_in_bar=bib, figures=figures, meter=meter, fit=fit)


def read_dances(root: str | os.PathLike) -> list[Dance]:
    """Every dance of every ``choreography/<S>.json`` under ``root`` (style order C, R, T, W)."""
    r = check_readable_dir(root)
    cdir = r / "choreography"
    if not cdir.is_dir():
        raise LivedanceError(f"{r}: not a ChoreoNet directory (no choreography/ folder)")
    dances: list[Dance] = []
    files = sorted(cdir.glob("*.json"), key=lambda q: (list(STYLES).index(q.stem)
                                                      if q.stem in STYLES else 99, q.stem))
    if not files:
        raise LivedanceError(f"{cdir}: no <style>.json files")
    for f in files:
        dances.extend(read_choreography(f))
    return dances


def _find_music(root: Path, style: str, dance_id: str) -> Path | None:
    for ext in (".mp3",) + SUPPORTED_EXTENSIONS:
        q = root / "music" / style / f"{dance_id}{ext}"
        if q.is_file():
            return q
    return None


def load_performances(root: str | os.PathLike, *, include_flagged: bool = True,
                      warn: bool = True, music_only: bool = False) -> list[Performance]:
    """Read and align every ChoreoNet dance that has music and beats.

    ``root``: the ``choreonet/`` directory.  Dances without an mp3 or ``.beats`` file, and dances
    whose beat counts run past the end of their music, are skipped with a
    :class:`ChoreoNetWarning`; dances that fit poorly (``fit["ok"]`` False, see
    :func:`align_dance`) are kept and warned about, or dropped with ``include_flagged=False``.
    ``music_only``: keep the dances whose counts do not fit as music of a known style —
    performances with no figures (``fit["aligned"] = False``), which train the style classifier
    only.  Returns performances in style then numeric id order.
    """
    r = Path(root)
    out: list[Performance] = []
    notes: list[str] = []
    no_music: list[str] = []
    for d in read_dances(r):
        audio = _find_music(r, d.style, d.id)
        beats_path = r / "beats" / d.style / f"{d.id}.beats"
        if audio is None or not beats_path.is_file():
            no_music.append(f"{d.style}-{d.id}" + ("" if audio is None else " (no beats)"))
            continue
        t, b = read_beats(beats_path)
        perf = align_dance(d, t, b, _audio_duration(audio), audio)
        if perf is None:
            why = f"{sum(d.durations)} counted beats do not fit the music"
            if music_only:
                notes.append(f"{d.style}-{d.id}: music only ({why}; style training only)")
                out.append(Performance(f"{d.style}-{d.id}", d.style, audio, t, b, [],
                                       int(b.max()) if len(b) and b.max() in (3, 4) else 4,
                                       {"ok": False, "aligned": False, "problems": [why]}))
            else:
                notes.append(f"{d.style}-{d.id}: skipped ({why})")
            continue
        if not perf.fit["ok"]:
            notes.append(f"{perf.id}: {'kept' if include_flagged else 'dropped'}, poor fit ("
                         + "; ".join(perf.fit["problems"]) + ")")
            if not include_flagged:
                continue
        out.append(perf)
    if warn and no_music:
        warnings.warn(f"ChoreoNet: skipped {len(no_music)} dances without music: "
                      + ", ".join(no_music), ChoreoNetWarning, stacklevel=2)
    if warn:
        for n in notes:
            warnings.warn(f"ChoreoNet: {n}", ChoreoNetWarning, stacklevel=2)
    out.sort(key=lambda p: (list(STYLES).index(p.style) if p.style in STYLES else 99,
                            int(p.id.split("-")[1]) if p.id.split("-")[1].isdigit() else 0))
    return out


# --- figure takes from the capture -----------------------------------------------------------

@dataclass
class Interval:
    """One row of ``movement_interval.csv``: a take's frame range (80 Hz) in a capture file."""

    c3d: str
    take: str
    start: int
    end: int            # exclusive
    n_beats: int | None
    line: int


def read_intervals(path: str | os.PathLike) -> list[Interval]:
    """Read ``movement_interval.csv`` (``c3d_file, movement_tag, ..., start_frame, end_frame,
    beats``); frame numbers are rounded, the end frame is inclusive in the file."""
    import csv

    p = check_readable_file(path)
    with open(p, newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    if not rows:
        raise LivedanceError(f"{p}: empty file")
    head = [h.strip() for h in rows[0]]
    need = ("c3d_file", "movement_tag", "start_frame", "end_frame", "beats")
    missing = [h for h in need if h not in head]
    if missing:
        raise LivedanceError(f"{p}: missing column(s) {', '.join(missing)}")
    ix = {h: head.index(h) for h in need}
    out = []
    for ln, row in enumerate(rows[1:], start=2):
        if not any(c.strip() for c in row):
            continue
        if len(row) < len(head):
            raise LivedanceError(f"{p}: line {ln}: expected {len(head)} columns, got {len(row)}")
        try:
            s = int(round(float(row[ix["start_frame"]])))
            e = int(round(float(row[ix["end_frame"]]))) + 1
        except ValueError as exc:
            raise LivedanceError(f"{p}: line {ln}: frame numbers are not numbers") from exc
        if e <= s or s < 0:
            raise LivedanceError(f"{p}: line {ln}: empty or negative frame range")
        b = row[ix["beats"]].strip()
        try:
            nb = int(float(b)) if b else None
        except ValueError as exc:
            raise LivedanceError(f"{p}: line {ln}: beats '{b}' is not a number") from exc
        out.append(Interval(row[ix["c3d_file"]].strip(), row[ix["movement_tag"]].strip(),
                            s, e, nb, ln))
    return out
