"""The event log: what the engine decided and when, one JSON line per event (``--events``).

Every line is one JSON object with ``event`` (its kind), ``t`` (the stream/song time, s, it
refers to) and ``emitted_at`` (``time.time()`` when it reached the sinks, s), written as it
happens and flushed, so a crash keeps every line up to it (at most the last line is cut,
and :func:`read_events` says so).  Kinds:

* ``start`` / ``end`` — the run (``source``, ``fps``; at the end ``frames``, ``dropped``);
* ``beat`` — ``index``, ``t`` the beat's time, ``beat_in_bar``, ``meter``, ``bpm``,
  ``heard_at`` (the wall-clock time it is heard; ``emitted_at`` is when it reached the sinks,
  on the first frame at or after it);
* ``figure`` — ``label``, ``n_beats``, ``start_beat``, ``decided_at`` (stream time of the
  decision; ``null`` for a song choreographed before playing), ``style``, ``source_capture``
  (the figure whose capture-trained motion model H^d dances it, ``null`` when the model has no
  capture of it and the dancer holds still);
* ``style`` — ``style``, ``confidence``, ``votes``, ``verdict`` (``first``, ``switch`` or
  ``""``), ``danced``, ``section``;
* ``section`` — ``index``, ``state`` (``start`` / ``end``): the level gate's pieces of music;
* ``gate`` — ``music`` (true/false): whether the dancer follows a beat (a dance clock) — it
  stands without one;
* ``dropped_frames`` — ``count``, ``first``, ``total``: frames the player skipped.

:func:`summarize` turns a log back into what a run did (``livedance events summary``).
"""

from __future__ import annotations

import json
import math
import os
import time
from collections import Counter
from pathlib import Path

import numpy as np

from livedance import __version__
from livedance.errors import LivedanceError, check_output_path, check_readable_file
from livedance.frames import Event, Frame
from livedance.sinks.base import Sink

__all__ = ["EventLog", "read_events", "summarize"]


def _clean(v):
    """JSON-safe values: numpy scalars to Python, non-finite floats to ``None``."""
    if isinstance(v, dict):
        return {str(k): _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        v = float(v)
        return v if math.isfinite(v) else None
    if isinstance(v, (np.bool_,)):
        return bool(v)
    return v


class EventLog(Sink):
    """Write the frames' events to ``path`` as JSON lines.

    Parameters
    ----------
    path : path-like
        The log (refused if it exists, unless ``force``).
    force : bool
    source : str
        What was danced (written in the ``start`` line).
    motions : collection of str, optional
        The figures the model has capture-trained motion for (``source_capture``).
    decided : list of Event, optional
        Events decided before playback (an offline song's style and figures), written first.

    Counts ``lines`` written.
    """

    name = "events"

    def __init__(self, path, force: bool = False, source: str = "", motions=None,
                 decided: list[Event] | None = None):
        self.path = check_output_path(path, force=force)
        self.source = str(source)
        self.motions = set(motions) if motions is not None else None
        self.decided = list(decided or [])
        self.lines = 0
        self._fh = None
        self._music: bool | None = None
        self._frames = 0
        self._dropped = 0
        self._last_t = math.nan

    def describe(self) -> str:
        return f"event log {self.path}"

    def open(self) -> EventLog:
        if self._fh is None:
            try:
                self._fh = open(self.path, "w", encoding="utf-8")  # noqa: SIM115 - kept open
            except OSError as exc:
                raise LivedanceError(f"{self.path}: cannot write ({exc.strerror or exc})") \
                    from None
            self.write("start", 0.0, {"source": self.source, "livedance": __version__})
            for e in self.decided:
                self.event(e)
        return self

    def write(self, kind: str, t: float, data: dict, emitted_at: float | None = None) -> None:
        """One line: ``{"event": kind, "t": t, **data, "emitted_at": …}``, flushed."""
        if self._fh is None:
            self.open()
        obj = {"event": kind, "t": t, **data,
               "emitted_at": time.time() if emitted_at is None else emitted_at}
        self._fh.write(json.dumps(_clean(obj), allow_nan=False, separators=(",", ":")) + "\n")
        self._fh.flush()
        self.lines += 1

    def event(self, e: Event, emitted_at: float | None = None) -> None:
        """An engine or player :class:`~livedance.frames.Event`."""
        data = dict(e.data)
        if e.kind == "figure":
            data.setdefault("decided_at", None)
            lab = str(data.get("label", ""))
            data["source_capture"] = None if self.motions is None or lab not in self.motions \
                else lab
        elif e.kind == "dropped_frames":
            self._dropped = int(data.get("total", self._dropped))
        self.write(e.kind, float(e.t), data, emitted_at)

    def send(self, frame: Frame) -> None:
        now = time.time()
        self._frames += 1
        self._last_t = frame.time_s
        for e in frame.events:
            self.event(e, now)
        music = frame.has_beat
        if music != self._music:
            if self._music is not None or music:
                self.write("gate", frame.time_s, {"music": music}, now)
            self._music = music
        k = frame.beat_start
        if k is not None and music:
            self.write("beat", frame.beat_start_time, {
                "index": int(k), "beat_in_bar": int(frame.beat_start_bib),
                "meter": int(frame.meter), "bpm": float(frame.bpm),
                "heard_at": frame.wall_time - (frame.time_s - frame.beat_start_time)}, now)

    def close(self) -> None:
        if self._fh is not None:
            self.write("end", self._last_t, {"frames": self._frames, "dropped": self._dropped})
            try:
                os.fsync(self._fh.fileno())
            except OSError:
                pass
            self._fh.close()
            self._fh = None

    def abort(self) -> None:
        """After an error the log is kept (everything up to it is the point of a log)."""
        if self._fh is not None:
            self._fh.close()
            self._fh = None


# --------------------------------------------------------------------------------------------
# reading back
# --------------------------------------------------------------------------------------------
def read_events(path) -> tuple[list[dict], bool]:
    """The events of a log, and whether its last line was cut (a crash mid-write).

    A malformed line anywhere else is a one-line :class:`LivedanceError` naming the line.
    """
    p = check_readable_file(path)
    out: list[dict] = []
    cut = False
    with open(p, encoding="utf-8", errors="replace") as fh:
        lines = fh.read().split("\n")
    last = len(lines) - 1
    while last >= 0 and not lines[last].strip():
        last -= 1
    for i, line in enumerate(lines[: last + 1]):
        if not line.strip():
            continue
        try:
            obj = json.loads(line)
        except json.JSONDecodeError as exc:
            if i == last and not lines[last].endswith("}"):
                cut = True
                break
            raise LivedanceError(f"{p}:{i + 1}: not a JSON line ({exc.msg})") from None
        if not isinstance(obj, dict) or not isinstance(obj.get("event"), str):
            raise LivedanceError(f"{p}:{i + 1}: not an event line (no 'event' kind)")
        out.append(obj)
    if not out:
        raise LivedanceError(f"{p}: no events")
    return out, cut


def _num(xs) -> np.ndarray:
    return np.array([x for x in xs if isinstance(x, (int, float)) and math.isfinite(x)], float)


def summarize(events: list[dict], cut: bool = False) -> str:
    """What a run did, from its events: sections, styles, beats (tempo, how late they reached
    the sinks), figures (and how long before their start each was decided), drops."""
    by = {}
    for e in events:
        by.setdefault(e["event"], []).append(e)
    lines = []
    start = by.get("start", [{}])[0]
    end = by.get("end", [None])[-1]
    ts = _num(e.get("t") for e in events)
    span = f"{ts.min():.1f}–{ts.max():.1f} s" if len(ts) else "no times"
    lines.append(f"{len(events)} events, stream {span}"
                 + (f", source {start['source']}" if start.get("source") else "")
                 + ("" if end is not None else " — no end line (the run did not finish)")
                 + (" — last line cut" if cut else ""))
    secs = by.get("section", [])
    if secs:
        opened = {}
        spans = []
        for e in secs:
            if e.get("state") == "start":
                opened[e.get("index")] = e.get("t")
            elif e.get("state") == "end" and e.get("index") in opened:
                spans.append((opened.pop(e.get("index")), e.get("t")))
        spans += [(t, None) for t in opened.values()]
        txt = ", ".join(f"{a:.1f}–{b:.1f} s" if b is not None else f"{a:.1f} s–"
                        for a, b in sorted(spans, key=lambda x: x[0]))
        lines.append(f"sections: {len(spans)} ({txt})")
    gates = by.get("gate", [])
    if gates:
        on = sum(1 for g in gates if g.get("music"))
        lines.append(f"gate: beat followed {on}×, standing without a beat "
                     f"{len(gates) - on}×")
    styles = by.get("style", [])
    if styles:
        dec = [s for s in styles if s.get("verdict") in ("first", "switch")]
        conf = _num(s.get("confidence") for s in styles)
        seq = " → ".join(f"{s.get('style')} at {s.get('t', 0):.0f} s "
                         f"({s.get('confidence', 0):.2f})" for s in dec) or "none decided"
        lines.append(f"styles: {seq}; {len(styles)} windows judged, confidence median "
                     f"{np.median(conf):.2f}" + (f", min {conf.min():.2f}" if len(conf) else ""))
    beats = by.get("beat", [])
    if beats:
        bpm = _num(b.get("bpm") for b in beats)
        late = _num(b["emitted_at"] - b["heard_at"] for b in beats
                    if isinstance(b.get("emitted_at"), (int, float))
                    and isinstance(b.get("heard_at"), (int, float)))
        late_txt = (f"; reached the sinks {np.median(late) * 1000:.0f} ms after they were "
                    f"heard (median; p95 {np.percentile(late, 95) * 1000:.0f} ms)"
                    if len(late) else "")
        down = sum(1 for b in beats if b.get("beat_in_bar") == 1)
        lines.append(f"beats: {len(beats)} ({down} downbeats), tempo median "
                     f"{np.median(bpm):.1f} BPM (range {bpm.min():.1f}–{bpm.max():.1f})"
                     + late_txt)
    figs = by.get("figure", [])
    if figs:
        cnt = Counter(str(f.get("label")) for f in figs)
        top = ", ".join(f"{k} ×{v}" for k, v in cnt.most_common(8))
        no_cap = sum(1 for f in figs if f.get("source_capture") is None)
        lines.append(f"figures: {len(figs)} ({len(cnt)} different: {top}"
                     + (" …" if len(cnt) > 8 else "") + ")"
                     + (f"; {no_cap} without capture (held still)" if no_cap else ""))
        # decision margins: the figure's first beat time minus the time it was decided
        bt = {int(b["index"]): float(b["t"]) for b in beats
              if isinstance(b.get("index"), int) and isinstance(b.get("t"), (int, float))}
        margins, in_beats = [], []
        if len(bt) >= 2:
            ks = np.array(sorted(bt))
            tk = np.array([bt[k] for k in ks])
            for f in figs:
                d, s = f.get("decided_at"), f.get("start_beat")
                if isinstance(d, (int, float)) and isinstance(s, int):
                    t_s = float(np.interp(s, ks, tk, left=np.nan, right=np.nan))
                    if math.isfinite(t_s):
                        margins.append(t_s - d)
                        period = float(np.median(np.diff(tk))) if len(tk) > 1 else 0.5
                        in_beats.append((t_s - d) / period)
        if margins:
            m = np.asarray(margins)
            lines.append(f"decision margins: median {np.median(m):.2f} s "
                         f"({np.median(in_beats):.1f} beats) before the figure starts, "
                         f"min {m.min():.2f} s, over {len(m)} figures")
        elif any(f.get("decided_at") is None for f in figs):
            lines.append("decision margins: the figures were decided before playing (a song)")
    drops = by.get("dropped_frames", [])
    if drops or end is not None:
        n = sum(int(d.get("count", 0)) for d in drops)
        frames = end.get("frames") if end is not None else None
        lines.append(f"drops: {n} frames in {len(drops)} events"
                     + (f" of {frames + n} ({n / max(1, frames + n):.2%})" if frames else ""))
    known = {"start", "end", "beat", "figure", "style", "section", "gate", "dropped_frames"}
    other = Counter(e["event"] for e in events if e["event"] not in known)
    if other:
        lines.append("other events: " + ", ".join(f"{k} ×{v}" for k, v in other.items()))
    return "\n".join(lines)


def summary_of(path) -> str:
    """:func:`summarize` of the log at ``path`` (first line: its name)."""
    ev, cut = read_events(path)
    return f"{Path(path)}: " + summarize(ev, cut)
