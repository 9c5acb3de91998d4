"""The dance as OSC over UDP: one bundle per frame, beat and figure events (docs/sinks.md).

Address scheme (``P`` = the prefix, ``/livedance`` by default), every frame in one bundle with
the time tag "immediately":

* ``P/frame  i f f f`` — frame index, song time (s), fractional beat index, bar phase [0, 1)
* ``P/pose  f × n_dof`` — the pose: root translation (m) then each joint's Euler angles (rad)
  in the skeleton's channel order (:meth:`~livedance.motion.skeleton.Skeleton.channel_names`)
* ``P/joint/<Name>  f f f f f f f`` — joint world position x y z (m; Y up, the dancer faces
  +Z, its left is +X) and world rotation as a unit quaternion w x y z
* ``P/beat  i i i f f`` — on the frame a beat starts: beat index, beat in the bar (1 =
  downbeat), meter, tempo (BPM), the beat's song time (s)
* ``P/figure  s s`` — on the first frame and whenever the figure changes: figure, style code
* ``P/stop  f`` — when the stream ends: the last frame's song time

With ``ahead`` (s, ``--osc-ahead MS``) each beat travels in its own bundle instead, sent up to
``ahead`` before the beat is heard and time-tagged with the wall-clock time it is heard (for
receivers that schedule by time tag): ``P/beat`` as above and ``P/beat/next  i f d i f d`` —
the next beat's index, song time (s) and wall-clock time (Unix s, float64), then the same for
the next downbeat.  A beat that could not be announced ahead (the first of a run, or one that
came sooner than predicted) goes out on its frame, tagged with its (just passed) time.  With
``ahead = 0`` (the default) the bundles are byte for byte those without the option.

A live input's frames are sent after the room heard them (``Frame.lag``: the input's latency
and the analysis, ``docs/live.md``), so a beat on its frame would arrive that late.  When a
frame lags by more than a frame and a half its beats are predicted instead: the next beat,
at the newest frame's tempo, is held in one slot that every frame updates, and a timer
thread sends it in its own bundle at the moment the room hears it (``wall_time``'s timeline:
the input's ADC time, less ``--latency-offset``), time-tagged with that moment, with
``P/beat/next`` as for ``ahead`` — so the beat arrives on time whatever the frame loop is
doing.  A beat that could not be predicted (the first of a run, or one sooner than
predicted) goes out at once, late.  With ``ahead`` the same beats leave up to ``ahead``
before that moment, time-tagged with it, from the frame loop.

The per-frame part is packed into a byte template once; each frame then writes its floats into
the template with one vectorised assignment (big-endian float32, as OSC wants), so the cost per
frame does not grow with Python work per joint.  Events are built with python-osc.  A bundle
of the canonical skeleton is 2.3 kB: on a 1500-byte-MTU network it travels as two IP fragments.
"""

from __future__ import annotations

import math
import struct
import threading
import time

import numpy as np

from livedance.data.corpus import display_label
from livedance.errors import LivedanceError
from livedance.frames import Frame
from livedance.motion.skeleton import canonical_skeleton
from livedance.sinks.base import Sink, quat_from_matrix, udp_socket
from livedance.sinks.timing import ntp_timetag, predict, wall_of

#: OSC bundle header with the time tag "immediately" (0x0000000000000001).
BUNDLE_HEAD = b"#bundle\x00" + struct.pack(">II", 0, 1)


def osc_string(s: str) -> bytes:
    """An OSC string: ASCII, NUL-terminated, padded to a multiple of 4 bytes."""
    b = s.encode("ascii") + b"\x00"
    return b + b"\x00" * (-len(b) % 4)


class BundleTemplate:
    """A bundle of fixed-shape messages whose numeric arguments change every frame.

    ``messages``: ``[(address, typetags)]`` or ``[(address, typetags, strings)]`` with typetags
    of ``f``, ``i`` and ``s``; string arguments are fixed (taken in order from ``strings``).
    :meth:`pack` takes the float arguments of all messages in order (``(n_floats,)``) and the
    int ones (``(n_ints,)``) and returns the bundle's bytes.
    """

    def __init__(self, messages: list[tuple]):
        buf = bytearray(BUNDLE_HEAD)
        f_off: list[int] = []
        i_off: list[int] = []
        for address, tags, *rest in messages:
            strings = list(rest[0]) if rest else []
            if set(tags) - {"f", "i", "s"} or tags.count("s") != len(strings):
                raise ValueError(f"{address}: template messages take f, i and fixed s "
                                 "arguments (one string per s)")
            body = bytearray(osc_string(address) + osc_string("," + tags))
            offs: list[tuple[str, int]] = []
            for t in tags:
                if t == "s":
                    body += osc_string(strings.pop(0))
                else:
                    offs.append((t, len(body)))
                    body += b"\x00" * 4
            buf += struct.pack(">i", len(body))
            start = len(buf)
            buf += body
            for t, o in offs:
                (f_off if t == "f" else i_off).append(start + o)
        self.template = np.frombuffer(bytes(buf), dtype=np.uint8).copy()
        self.n_floats, self.n_ints = len(f_off), len(i_off)
        self._f = (np.asarray(f_off, np.intp)[:, None] + np.arange(4)).ravel()
        self._i = (np.asarray(i_off, np.intp)[:, None] + np.arange(4)).ravel()

    def pack(self, floats: np.ndarray, ints: np.ndarray | None = None) -> bytes:
        buf = self.template
        buf[self._f] = np.asarray(floats, dtype=">f4").reshape(-1).view(np.uint8)
        if self.n_ints:
            buf[self._i] = np.asarray(ints, dtype=">i4").reshape(-1).view(np.uint8)
        return buf.tobytes()


def message_element(address: str, args: list) -> bytes:
    """A bundle element (size-prefixed message) built with python-osc."""
    from pythonosc.osc_message_builder import OscMessageBuilder

    b = OscMessageBuilder(address=address)
    for a in args:
        if isinstance(a, str):
            b.add_arg(a, "s")
        elif isinstance(a, (int, np.integer)) and not isinstance(a, bool):
            b.add_arg(int(a), "i")
        elif isinstance(a, Double):
            b.add_arg(float(a), "d")
        else:
            b.add_arg(float(a), "f")
    dgram = b.build().dgram
    return struct.pack(">i", len(dgram)) + dgram


class Double(float):
    """A float sent as OSC ``d`` (float64) by :func:`message_element`."""


def check_prefix(prefix: str) -> str:
    p = str(prefix)
    if not p.startswith("/") or p.endswith("/") or any(c in p for c in " #*,?[]{}") or \
            not p.isascii():
        raise LivedanceError(f"OSC prefix {prefix!r}: must start with '/', not end with '/', "
                             "and contain no spaces or any of #*,?[]{}")
    return p


class OscSink(Sink):
    """Send every frame as an OSC bundle over UDP to ``host:port`` (scheme above).

    Parameters
    ----------
    host, port: the receiver (a name, IPv4 or IPv6 address; port 1..65535).
    prefix: address prefix of every message.
    skeleton: the skeleton the frames pose (joint names, channel count); default canonical.
    joints, pose: whether to send ``/joint/<Name>`` and ``/pose`` (both on by default).
    ahead: seconds (0..2) by which beat bundles are sent before the beat, time-tagged (0: the
    beats go in the frame bundles, as without the option).

    Frames that lag their song time (a live input's) have their beats predicted and sent on
    time by a timer thread (module docstring; ``on_time`` counts them).

    Raises :class:`LivedanceError` (one line) for a bad host, port or prefix.  Counts
    ``sent`` bundles, ``beats`` and ``figures``; a send that fails (no route, buffer full) is
    counted in ``errors`` (the last one kept in ``last_error``) instead of stopping the show.
    """

    name = "osc"

    def __init__(self, host: str, port: int, prefix: str = "/livedance", skeleton=None,
                 joints: bool = True, pose: bool = True, ahead: float = 0.0):
        self.host, self.port, self.prefix = host, port, check_prefix(prefix)
        if not (isinstance(ahead, (int, float)) and 0.0 <= ahead <= 2.0):
            raise LivedanceError(f"--osc-ahead {ahead * 1000:g} ms: must be between 0 and 2000")
        self.ahead = float(ahead)
        self.early = 0  # beats announced ahead of their frame (time-tagged, or predicted)
        self._announced: int | None = None  # the last beat sent ahead of or on its frame
        self._predicted: int | None = None  # the last beat a late frame sent ahead of its own
        self.on_time = 0  # beats the timer sent at the moment they are heard
        self._cond = threading.Condition()  # guards the slot, the counts and _announced
        self._slot: tuple[int, float, bytes] | None = None  # (beat, wall time, bundle) to send
        self._timer: threading.Thread | None = None
        self._closing = False
        self.skeleton = skeleton if skeleton is not None else canonical_skeleton()
        self.joints, self.pose = bool(joints), bool(pose)
        self.sock, self.addr = udp_socket(host, port, f"OSC {host}:{port}")
        P, sk = self.prefix, self.skeleton
        msgs = [(f"{P}/frame", "ifff")]
        if self.pose:
            msgs.append((f"{P}/pose", "f" * sk.n_dof))
        if self.joints:
            msgs += [(f"{P}/joint/{nm}", "f" * 7) for nm in sk.names]
        self.template = BundleTemplate(msgs)
        self.sent = self.beats = self.figures = self.errors = 0
        self.last_error: OSError | None = None
        self._last_time = 0.0

    def describe(self) -> str:
        return f"OSC {self.host}:{self.port} {self.prefix}"

    def pack(self, frame: Frame) -> bytes:
        """The bundle of one frame (frame, pose, joints, then any beat/figure events)."""
        parts = [np.array([frame.time_s, frame.beat, frame.bar_phase])]
        if self.pose:
            parts.append(frame.angles)
        if self.joints:
            q = quat_from_matrix(frame.rotations)
            parts.append(np.concatenate([frame.positions, q], axis=1).ravel())
        data = self.template.pack(np.concatenate(parts), np.array([frame.index]))
        extra = b""
        for k, bib, t in ([] if self.ahead or self._late(frame) else self._frame_beats(frame)):
            extra += message_element(f"{self.prefix}/beat", [
                int(k), int(bib), int(frame.meter), float(frame.bpm), float(t)])
            self.beats += 1
        if frame.figure_start:
            extra += message_element(f"{self.prefix}/figure",
                                     [display_label(str(frame.label)), str(frame.style)])
            self.figures += 1
        return data + extra

    def send(self, frame: Frame) -> None:
        self._send(self.pack(frame))
        if self.ahead:
            for b in self.beat_bundles(frame):
                self._send(b)
        elif self._late(frame):
            for b in self._schedule(frame):
                self._send(b)
        self._last_time = float(frame.time_s)

    #: a frame that lags its song time by more than this many frame periods has its beats
    #: predicted (a live input's); under it (a song, sent as heard) they ride on their frames
    LATE_FRAMES = 1.5

    def _late(self, frame: Frame) -> bool:
        """``frame`` is sent after its song time was heard (by more than ``LATE_FRAMES``)."""
        return frame.lag > self.LATE_FRAMES / frame.fps

    def _frame_beats(self, frame: Frame) -> list[tuple[int, int, float]]:
        """Without ``ahead``, for a frame sent as it is heard: its beat start for its bundle
        ``(index, beat in bar, song time s)``, unless a late frame before it already sent it."""
        s = frame.beat_start
        if s is None:
            if not frame.has_beat:
                self._predicted = None
            return []
        if self._predicted is not None:
            if self._predicted - 2 <= s <= self._predicted:
                return []  # a late frame before this one already sent it
            self._predicted = None
        return [(s, int(frame.beat_start_bib), float(frame.beat_start_time))]

    def _due_beats(self, frame: Frame, within: float) -> list[tuple[int, int, float]]:
        """The beats ``(index, beat in bar, song time s)`` to send with ``frame``: its own beat
        start if it was not sent yet, and the next beats (at the frame's tempo) heard no more
        than ``within`` s after the frame is sent (``wall_time + lag``); as many as the frame
        lags behind, at least the next one."""
        out: list[tuple[int, int, float]] = []
        if not frame.has_beat:
            self._announced = None
            return out
        k = int(np.floor(frame.beat + 1e-6))
        period = 60.0 / frame.bpm
        lag = frame.lag if math.isfinite(frame.lag) else 0.0
        span = int(math.ceil(max(lag, 0.0) / period - 1e-9))  # beats the frame lags behind
        if self._announced is not None and k + span < self._announced - 1:
            self._announced = None  # the beats are counted afresh (a new piece)
        s = frame.beat_start
        if s is not None and (self._announced is None or s > self._announced):
            out.append((s, int(frame.beat_start_bib), float(frame.beat_start_time)))
            self._announced = s
        p = predict(frame)
        if p is None:
            return out
        now = frame.wall_time + lag
        meter = max(1, int(frame.meter))
        last = self._announced if self._announced is not None else k
        for j in range(span + 1):
            t = p.t_beat + j * p.period
            if wall_of(frame, t) - now > within:
                break
            if p.beat + j > last:
                out.append((p.beat + j, (p.beat_in_bar - 1 + j) % meter + 1, t))
                self.early += 1
                last = self._announced = p.beat + j
        return out

    def _schedule(self, frame: Frame) -> list[bytes]:
        """A late frame without ``ahead``: the beat bundles to send now (beats already heard
        that were not sent), and the next beat put in the timer's slot."""
        with self._cond:
            out = [self._beat_bundle(k, bib, frame, t)
                   for k, bib, t in self._due_beats(frame, 0.0)]
            self.beats += len(out)
            p = predict(frame) if frame.has_beat else None
            slot = None
            if p is not None:
                last = self._announced if self._announced is not None else p.beat - 1
                period, meter = p.period, max(1, int(frame.meter))
                j = max(0, last + 1 - p.beat)
                if j <= 8:  # the next beat not sent yet, at this frame's tempo
                    t = p.t_beat + j * period
                    slot = (p.beat + j, wall_of(frame, t), self._beat_bundle(
                        p.beat + j, (p.beat_in_bar - 1 + j) % meter + 1, frame, t))
            self._slot = slot
            self._predicted = self._announced
            if slot is not None and self._timer is None and not self._closing:
                self._timer = threading.Thread(target=self._run, name="livedance-osc-beats",
                                               daemon=True)
                self._timer.start()
            self._cond.notify()
        return out

    def _run(self) -> None:
        """The timer: send the slot's beat when it is heard (the last ~2 ms slept plainly, the
        most precise wait)."""
        c = self._cond
        while True:
            with c:
                if self._closing:
                    return
                slot = self._slot
                if slot is None:
                    c.wait(0.1)
                    continue
                wait = slot[1] - time.time()
                if wait > 0.003:
                    c.wait(wait - 0.002)  # re-planned by the next frame, or close to it
                    continue
            if wait > 0:
                time.sleep(wait)
            with c:
                if self._slot is not slot or self._closing:
                    continue  # a newer frame moved it meanwhile
                k = slot[0]
                if self._announced is None or k > self._announced:
                    self._send(slot[2])
                    self._announced = self._predicted = k
                    self.beats += 1
                    self.early += 1
                    self.on_time += 1
                self._slot = None

    def beat_bundles(self, frame: Frame) -> list[bytes]:
        """With ``ahead``: the time-tagged beat bundles to send with ``frame`` — its own beat
        if it starts here and was not announced, and the next beat once it is due within
        ``ahead`` of when the frame is sent (``wall_time + lag``)."""
        out = [self._beat_bundle(k, bib, frame, t)
               for k, bib, t in self._due_beats(frame, self.ahead)]
        self.beats += len(out)
        return out

    def _beat_bundle(self, k: int, bib: int, frame: Frame, t: float) -> bytes:
        """Beat ``k`` (place ``bib`` in its bar, song time ``t``) at ``frame``'s tempo and
        meter: ``P/beat`` and ``P/beat/next`` in a bundle tagged with its wall-clock time."""
        meter = max(1, int(frame.meter))
        period = 60.0 / frame.bpm
        bib = min(max(1, int(bib)), meter)
        to_down = meter - bib + 1
        t1, td = t + period, t + to_down * period
        return (b"#bundle\x00" + ntp_timetag(wall_of(frame, t))
                + message_element(f"{self.prefix}/beat", [
                    int(k), bib, meter, float(frame.bpm), float(t)])
                + message_element(f"{self.prefix}/beat/next", [
                    int(k) + 1, float(t1), Double(wall_of(frame, t1)),
                    int(k) + to_down, float(td), Double(wall_of(frame, td))]))

    def _send(self, data: bytes) -> None:
        with self._cond:  # the timer thread sends too
            try:
                self.sock.sendto(data, self.addr)
                self.sent += 1
            except OSError as exc:
                self.errors += 1
                self.last_error = exc

    def close(self) -> None:
        with self._cond:
            self._closing, self._slot = True, None
            self._cond.notify()
        if self._timer is not None:
            self._timer.join(1.0)
            self._timer = None
        if self.sock.fileno() >= 0:
            self._send(BUNDLE_HEAD + message_element(f"{self.prefix}/stop", [self._last_time]))
            self.sock.close()
