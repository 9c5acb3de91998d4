"""When things happen, for the sinks that schedule ahead: beat predictions, clocks, time tags.

A :class:`~livedance.frames.Frame` shows song time ``time_s``, heard at ``wall_time``
(``time.time()`` s, set by the player: for a live input the room's time, from the input's
ADC time, the frame itself being sent ``lag`` s later), so any song time ``t`` is heard at
``wall_time + (t - time_s)``.  Its current beat began at ``beat_time``; at the frame's tempo the
next beat is due one period later and the next downbeat ``meter - beat_in_bar + 1`` periods
later (:func:`predict`).  Sinks that run their own threads (the MIDI clock) sleep on the
monotonic clock: :func:`wall_to_monotonic` maps a wall time onto it.  OSC receivers that
schedule by time tag get NTP time stamps (:func:`ntp_timetag`).
"""

from __future__ import annotations

import math
import struct
import time
from dataclasses import dataclass

from livedance.frames import Frame

__all__ = ["NTP_EPOCH", "BeatPrediction", "ntp_timetag", "predict", "wall_of",
           "wall_to_monotonic"]

#: seconds from the NTP epoch (1900-01-01) to the Unix epoch (1970-01-01)
NTP_EPOCH = 2208988800


@dataclass(frozen=True)
class BeatPrediction:
    """The next beat and the next downbeat after a frame's current beat.

    Attributes
    ----------
    beat, downbeat : int
        Their beat indices.
    t_beat, t_downbeat : float
        Their song times, s.
    wall_beat, wall_downbeat : float
        When they are heard (``time.time()`` s).
    beat_in_bar : int
        The next beat's place in its bar (1 = downbeat).
    period : float
        The beat period at the frame's tempo, s.
    """

    beat: int
    downbeat: int
    t_beat: float
    t_downbeat: float
    wall_beat: float
    wall_downbeat: float
    beat_in_bar: int
    period: float


def wall_of(frame: Frame, t: float) -> float:
    """Wall-clock time (``time.time()`` s) at which song time ``t`` (s) is heard."""
    return frame.wall_time + (t - frame.time_s)


def predict(frame: Frame) -> BeatPrediction | None:
    """The next beat and downbeat of ``frame`` at its tempo, or ``None`` without a beat."""
    if not frame.has_beat or not math.isfinite(frame.beat_time):
        return None
    period = 60.0 / frame.bpm
    k = int(math.floor(frame.beat + 1e-6))
    meter = max(1, int(frame.meter))
    bib = min(max(1, int(frame.beat_in_bar)), meter)
    to_down = meter - bib + 1
    t1 = frame.beat_time + period
    td = frame.beat_time + to_down * period
    return BeatPrediction(k + 1, k + to_down, t1, td, wall_of(frame, t1), wall_of(frame, td),
                          bib % meter + 1, period)


def wall_to_monotonic(wall: float) -> float:
    """The ``time.monotonic()`` reading at wall-clock time ``wall`` (``time.time()`` s)."""
    return time.monotonic() + (wall - time.time())


def ntp_timetag(wall: float) -> bytes:
    """An OSC time tag (64-bit NTP: seconds since 1900, 32-bit fraction) of a Unix time, s
    ("immediately", ``0x0000000000000001``, for a time that is not finite)."""
    if not math.isfinite(wall):
        return struct.pack(">II", 0, 1)
    sec = math.floor(wall)
    frac = int((wall - sec) * 4294967296.0)
    return struct.pack(">II", (int(sec) + NTP_EPOCH) & 0xFFFFFFFF, min(frac, 0xFFFFFFFF))
