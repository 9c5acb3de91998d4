"""Resolume Arena/Avenue's tempo controller driven by the tracked beats, over OSC.

Resolume listens for OSC on UDP (port 7000 by default; Preferences → OSC → OSC Input) at
fixed addresses, one per control of its interface, with float parameters normalised to
[0, 1] (resolume.com/support/en/osc).  Its tempo controller (the BPM box, Tap and Resync on
the toolbar, resolume.com/support/en/bpm) has:

* ``/composition/tempocontroller/tempo  f`` — the tempo, normalised over the controller's
  range: ``(bpm - 20) / (500 - 20)`` for Resolume 7's 20–500 BPM (the range is a parameter:
  Resolume 4 used 2–500);
* ``/composition/tempocontroller/resync  i`` — the Resync button: everything set to BPM sync
  jumps back to the first beat of the bar.  Buttons take ``1`` (press) then ``0`` (release).

:class:`ResolumeSink` sends the tempo on each beat (when it changed by more than
``min_change`` BPM, and at least every ``refresh`` s) and a Resync on each downbeat, on the
frame at which the downbeat is heard.  Each is a plain OSC message (no bundle).
"""

from __future__ import annotations

import math
import struct

from livedance.errors import LivedanceError
from livedance.frames import Frame
from livedance.sinks.base import Sink, udp_socket
from livedance.sinks.osc import osc_string

__all__ = ["RESYNC", "TEMPO", "ResolumeSink", "osc_message"]

TEMPO = "/composition/tempocontroller/tempo"
RESYNC = "/composition/tempocontroller/resync"


def osc_message(address: str, tag: str, value) -> bytes:
    """One OSC message with a single ``f`` or ``i`` argument."""
    if tag == "f":
        arg = struct.pack(">f", float(value))
    elif tag == "i":
        arg = struct.pack(">i", int(value))
    else:
        raise ValueError("tag must be 'f' or 'i'")
    return osc_string(address) + osc_string("," + tag) + arg


class ResolumeSink(Sink):
    """Drive Resolume's tempo controller at ``host:port`` from the frames' beats.

    Parameters
    ----------
    host, port : str, int
        Resolume's OSC input.
    bpm_range : tuple of float
        The tempo controller's range (BPM) that ``0 .. 1`` spans.
    min_change : float
        BPM change that makes a beat send the tempo again.
    refresh : float
        Seconds after which the tempo is sent again anyway (a Resolume started late learns it).

    Counts ``tempos`` and ``resyncs`` sent; a failed send is counted in ``errors``.
    """

    name = "resolume"

    def __init__(self, host: str, port: int, bpm_range: tuple[float, float] = (20.0, 500.0),
                 min_change: float = 0.05, refresh: float = 2.0):
        lo, hi = (float(x) for x in bpm_range)
        if not 0 < lo < hi:
            raise LivedanceError(f"Resolume BPM range {lo:g}..{hi:g}: need 0 < min < max")
        self.host, self.port, self.bpm_range = host, port, (lo, hi)
        self.min_change, self.refresh = float(min_change), float(refresh)
        self.sock, self.addr = udp_socket(host, port, f"--resolume {host}:{port}")
        self.tempos = self.resyncs = self.errors = 0
        self._bpm = math.nan
        self._at = -math.inf

    def describe(self) -> str:
        return f"Resolume {self.host}:{self.port}"

    def normalised(self, bpm: float) -> float:
        """Resolume's ``0 .. 1`` value of a tempo (clipped to the range)."""
        lo, hi = self.bpm_range
        return min(1.0, max(0.0, (float(bpm) - lo) / (hi - lo)))

    def messages(self, frame: Frame) -> list[bytes]:
        """What ``frame`` sends: on a beat, the tempo (if due) and, on a downbeat, a resync."""
        k = frame.beat_start
        if k is None or not frame.has_beat:
            return []
        out = []
        if abs(frame.bpm - self._bpm) > self.min_change or frame.time_s - self._at >= \
                self.refresh or frame.time_s < self._at:
            out.append(osc_message(TEMPO, "f", self.normalised(frame.bpm)))
            self._bpm, self._at = float(frame.bpm), float(frame.time_s)
            self.tempos += 1
        if int(frame.beat_start_bib) == 1:
            out += [osc_message(RESYNC, "i", 1), osc_message(RESYNC, "i", 0)]
            self.resyncs += 1
        return out

    def send(self, frame: Frame) -> None:
        for m in self.messages(frame):
            try:
                self.sock.sendto(m, self.addr)
            except OSError:
                self.errors += 1

    def close(self) -> None:
        if self.sock.fileno() >= 0:
            self.sock.close()
