"""Show control: an OSC server the show steers the dancer with (``livedance live --control``).

A lighting desk, TouchOSC or Max sends OSC messages over UDP to ``--control [HOST:]PORT``
(bound to 127.0.0.1 unless a host is given):

=========================  =============================================================
``/livedance/style s``     force a style (a code the model knows, e.g. ``C``); ``auto``
                           gives the choice back to the classifier
``/livedance/freeze i``    1: hold the pose shown; 0: dance on (blended back)
``/livedance/rest [i]``    step into the rest pose and stand (``i`` 0: dance again)
``/livedance/variation f`` the motion's random variation, 0 .. 2, for the figures made next
``/livedance/scenario s``  the choreography scenario (``best``, ``likely``, …), from the next
                           dance on (the decided figures are danced out first)
``/livedance/tap``         tap tempo: a tempo hint to the beat tracker (from 3 taps on)
``/livedance/ping [i]``    answered with ``/livedance/pong`` and the engine's state, to the
                           sender (or to port ``i`` of the sender's host)
=========================  =============================================================

Booleans and ints also come as OSC ``T``/``F`` or a float 0.0/1.0 (what TouchOSC buttons send;
a button's release, ``0.0``, is ignored by ``tap``).  Every message is validated — address,
type tags, ranges; a bad one is counted and logged once per address (then only counted), an
unknown address is counted and ignored, and nothing a sender does can raise in the server.

The server runs in its own thread (:class:`ControlServer`) and never touches the engine: valid
commands go into a bounded :class:`ControlInbox` (a ``collections.deque``: appends and pops
are atomic, no lock is shared with the audio path), which the engine empties at its next
block boundary (:meth:`livedance.live.engine.LiveEngine.apply_control`).  The inbox keeps the
newest ``capacity`` commands.  Parsing is rate-limited (``max_rate`` messages per second, a
token bucket): past it, a datagram is dropped unparsed (counted in ``flood``) and the server
stops reading for 5 ms, so the kernel drops the rest of a flood unread (the socket's buffer
is full) and a flood costs the process almost nothing.
"""

from __future__ import annotations

import math
import socket
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np
from pythonosc.osc_message import OscMessage
from pythonosc.osc_message_builder import OscMessageBuilder

from livedance.errors import LivedanceError
from livedance.learn.decode import SCENARIOS
from livedance.sinks.base import Sink, check_port

__all__ = ["Command", "ControlInbox", "ControlServer", "PoseOverride", "ShowState", "ShowStatus",
           "parse_control_address"]

PREFIX = "/livedance"
MAX_VARIATION = 2.0
#: distinct addresses whose bad/unknown messages are counted by name (the rest as "other")
MAX_TRACKED = 64


@dataclass(frozen=True)
class Command:
    """A validated show-control command.

    ``kind``: ``style`` (value: a style code or ``"auto"``), ``freeze`` / ``rest`` (bool),
    ``variation`` (float), ``scenario`` (str) or ``tap`` (None); ``received``: the
    ``time.perf_counter()`` at which its datagram was read (s).
    """

    kind: str
    value: object
    received: float


class ControlInbox:
    """Bounded hand-over of commands from the server thread to the engine.

    :meth:`put` (server thread) appends; :meth:`take` (the engine, at a block boundary) pops
    everything there is.  Both are single ``deque`` operations, atomic under the GIL.  When full,
    the oldest command is dropped (counted in ``overflow``).
    """

    def __init__(self, capacity: int = 256):
        self.capacity = int(capacity)
        self._q: deque[Command] = deque(maxlen=self.capacity)
        self.overflow = 0
        self.put_count = 0

    def put(self, cmd: Command) -> None:
        if len(self._q) >= self.capacity:
            self.overflow += 1
        self._q.append(cmd)
        self.put_count += 1

    def take(self) -> list[Command]:
        out = []
        q = self._q
        while True:
            try:
                out.append(q.popleft())
            except IndexError:
                return out

    def __len__(self) -> int:
        return len(self._q)


def parse_control_address(text: str) -> tuple[str, int]:
    """``--control [HOST:]PORT`` → ``(host, port)``; the host defaults to 127.0.0.1."""
    t = str(text).strip()
    if t.isdigit():
        return "127.0.0.1", check_port(int(t), f"--control {text!r}")
    if t.startswith("["):
        host, sep, port = t[1:].partition("]:")
    else:
        host, sep, port = t.rpartition(":")
    if not sep or not host or not port.isdigit():
        raise LivedanceError(f"--control {text!r}: expected PORT or HOST:PORT, e.g. 9100 or "
                             "0.0.0.0:9100")
    return host, check_port(int(port), f"--control {text!r}")


def _tags(params: list) -> str:
    out = []
    for p in params:
        if isinstance(p, bool):
            out.append("T" if p else "F")
        elif isinstance(p, int):
            out.append("i")
        elif isinstance(p, float):
            out.append("f")
        elif isinstance(p, str):
            out.append("s")
        elif p is None:
            out.append("N")
        else:
            out.append("?")
    return "".join(out)


def _flag(params: list) -> bool | None:
    """One boolean argument: ``i`` 0/1, ``T``/``F``, or ``f`` 0.0/1.0; else ``None``."""
    if len(params) != 1:
        return None
    v = params[0]
    if isinstance(v, bool):
        return v
    if isinstance(v, int) and v in (0, 1):
        return bool(v)
    if isinstance(v, float) and v in (0.0, 1.0):
        return bool(v)
    return None


@dataclass
class _Counts:
    received: int = 0
    accepted: int = 0
    bad: int = 0
    unknown: int = 0
    malformed: int = 0
    flood: int = 0
    pings: int = 0
    by_address: dict = field(default_factory=dict)


class ControlServer:
    """The OSC control server (module docstring): a thread reading ``host:port``.

    Parameters
    ----------
    host, port : str, int
        Where to listen (port 0: any free port; see :attr:`address`).
    inbox : ControlInbox
        Where valid commands go.
    styles : collection of str
        The style codes ``/livedance/style`` accepts (besides ``auto``).
    state : callable, optional
        ``() -> dict``: the engine's state for ``/livedance/pong`` (see :meth:`pong`).
    log : callable, optional
        Where the one line per bad address goes (default: stderr).
    max_rate : float
        Messages parsed per second at most (token bucket, bursts of ``max_rate / 4``); past
        it the server pauses reading for 5 ms per datagram it drops.

    ``counts`` has ``received``, ``accepted``, ``bad``, ``unknown``, ``malformed`` (not OSC),
    ``flood`` (dropped unparsed over the rate), ``pings``, and ``by_address``:
    ``{address: [bad, unknown]}``.
    """

    def __init__(self, host: str, port: int, inbox: ControlInbox, styles=(), state=None,
                 log=None, max_rate: float = 1000.0):
        self.inbox, self.styles = inbox, {str(s) for s in styles}
        self.state = state
        self.log = log if log is not None else (lambda line: print(line, file=sys.stderr,
                                                                   flush=True))
        self.max_rate = float(max_rate)
        self.counts = _Counts()
        self._logged: set[str] = set()
        try:
            infos = socket.getaddrinfo(host, port, type=socket.SOCK_DGRAM)
        except (socket.gaierror, UnicodeError) as exc:
            raise LivedanceError(f"--control {host}:{port}: cannot resolve {host!r} ({exc})") \
                from None
        family, _, _, _, addr = infos[0]
        self.sock = socket.socket(family, socket.SOCK_DGRAM)
        try:
            self.sock.bind(addr)
        except OSError as exc:
            self.sock.close()
            raise LivedanceError(f"--control {host}:{port}: cannot listen there "
                                 f"({exc.strerror or exc})") from None
        self.sock.settimeout(0.2)
        self.address = self.sock.getsockname()[:2]
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._handlers = {
            f"{PREFIX}/style": self._style, f"{PREFIX}/freeze": self._freeze,
            f"{PREFIX}/rest": self._rest, f"{PREFIX}/variation": self._variation,
            f"{PREFIX}/scenario": self._scenario, f"{PREFIX}/tap": self._tap,
            f"{PREFIX}/ping": self._ping}

    @property
    def exposed(self) -> bool:
        """Listening beyond the loopback interface."""
        h = self.address[0]
        return not (h.startswith("127.") or h == "::1")

    def describe(self) -> str:
        return f"control OSC on {self.address[0]}:{self.address[1]}"

    # ------------------------------------------------------------------------------------
    def start(self) -> ControlServer:
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name="livedance-control",
                                            daemon=True)
            self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)
            self._thread = None
        self.sock.close()

    def __enter__(self) -> ControlServer:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def _run(self) -> None:
        tokens, burst = self.max_rate / 4.0, self.max_rate / 4.0
        last = time.perf_counter()
        sock, c = self.sock, self.counts
        while not self._stop.is_set():
            try:
                data, peer = sock.recvfrom(65536)
            except TimeoutError:
                continue
            except OSError:
                if self._stop.is_set():
                    return
                continue
            now = time.perf_counter()
            c.received += 1
            tokens = min(burst, tokens + (now - last) * self.max_rate)
            last = now
            if tokens < 1.0:  # a flood: drop this one and stop reading for a while, so the
                c.flood += 1  # kernel drops the rest unread and the flood costs us nothing
                self._stop.wait(0.005)
                continue
            tokens -= 1.0
            try:
                self.handle(data, peer, now)
            except Exception as exc:  # noqa: BLE001 - nothing a sender does may stop the server
                self._bad("<internal>", f"{type(exc).__name__}: {exc}")

    # ------------------------------------------------------------------------------------
    def handle(self, data: bytes, peer, received: float | None = None) -> None:
        """Validate one datagram (a message or a bundle of them) and act on it."""
        received = time.perf_counter() if received is None else received
        elements = _elements(data)
        if elements is None:
            self.counts.malformed += 1
            self._bad("<malformed>", f"{len(data)} bytes that are not OSC", count=False)
            return
        for addr, tags, dgram in elements:
            h = self._handlers.get(addr)
            if h is None:
                self.counts.unknown += 1
                self._tally(addr, 1)
                continue
            if tags is None or set(tags) - _KNOWN_TAGS:
                self._bad(addr, f"unknown OSC type tags {tags!r}")
                continue
            try:
                params = list(OscMessage(dgram).params)
            except Exception:  # noqa: BLE001 - python-osc raises several kinds on garbage
                self._bad(addr, "arguments that do not match their type tags")
                continue
            why = h(params, peer, received)
            if why:
                self._bad(addr, f"{why}, got ',{_tags(params)}' {params[:3]!r}")
            else:
                self.counts.accepted += 1

    def _tally(self, addr: str, which: int) -> None:
        by = self.counts.by_address
        key = addr if addr in by or len(by) < MAX_TRACKED else "<other>"
        row = by.setdefault(key, [0, 0])
        row[which] += 1

    def _bad(self, addr: str, why: str, count: bool = True) -> None:
        if count:
            self.counts.bad += 1
        self._tally(addr, 0)
        if addr not in self._logged and len(self._logged) < MAX_TRACKED:
            self._logged.add(addr)
            self.log(f"livedance control: bad message to {addr}: {why} (ignored; further bad "
                     "ones to this address are only counted)")

    def _put(self, kind: str, value, received: float) -> None:
        self.inbox.put(Command(kind, value, received))

    # handlers: return None when valid, else why not --------------------------------------
    def _style(self, p, peer, rcv):
        if len(p) != 1 or not isinstance(p[0], str):
            return "expected one string (a style code or 'auto')"
        s = p[0].strip()
        if s.lower() == "auto":
            s = "auto"
        elif s not in self.styles:
            s2 = s.upper()
            if s2 not in self.styles:
                return f"unknown style (the model knows {', '.join(sorted(self.styles))}, or auto)"
            s = s2
        self._put("style", s, rcv)
        return None

    def _freeze(self, p, peer, rcv):
        v = _flag(p)
        if v is None:
            return "expected one int 0 or 1"
        self._put("freeze", v, rcv)
        return None

    def _rest(self, p, peer, rcv):
        v = True if not p else _flag(p)
        if v is None:
            return "expected no argument or one int 0 or 1"
        self._put("rest", v, rcv)
        return None

    def _variation(self, p, peer, rcv):
        if len(p) != 1 or isinstance(p[0], bool) or not isinstance(p[0], (int, float)):
            return f"expected one float in [0, {MAX_VARIATION:g}]"
        v = float(p[0])
        if not (math.isfinite(v) and 0.0 <= v <= MAX_VARIATION):
            return f"expected one float in [0, {MAX_VARIATION:g}]"
        self._put("variation", v, rcv)
        return None

    def _scenario(self, p, peer, rcv):
        if len(p) != 1 or not isinstance(p[0], str) or p[0] not in SCENARIOS:
            return f"expected one string: {', '.join(SCENARIOS)}"
        self._put("scenario", p[0], rcv)
        return None

    def _tap(self, p, peer, rcv):
        if p:
            v = _flag(p)
            if v is None:
                return "expected no argument (or a button's 1 / 0)"
            if not v:
                return None  # a button's release
        self._put("tap", None, rcv)
        return None

    def _ping(self, p, peer, rcv):
        if len(p) > 1 or (p and (isinstance(p[0], bool) or not isinstance(p[0], int)
                                 or not 1 <= p[0] <= 65535)):
            return "expected no argument or one int reply port 1..65535"
        dest = (peer[0], p[0]) if p else peer[:2]
        self.counts.pings += 1
        try:
            self.sock.sendto(self.pong(), dest)
        except OSError:
            pass
        return None

    # ------------------------------------------------------------------------------------
    def pong(self) -> bytes:
        """``/livedance/pong  s f f i s i i s f s i i``: style danced, tempo (BPM, 0 without
        a beat), stream time (s), beat index (-1), figure, frozen, resting, forced style
        (``auto``), variation, scenario, commands accepted, messages refused (bad + unknown +
        malformed + flood)."""
        st = {}
        if self.state is not None:
            try:
                st = dict(self.state() or {})
            except Exception:  # noqa: BLE001 - a state snapshot must not break the server
                st = {}
        c = self.counts
        b = OscMessageBuilder(f"{PREFIX}/pong")
        b.add_arg(str(st.get("style", "")), "s")
        b.add_arg(_finite(st.get("bpm", 0.0)), "f")
        b.add_arg(_finite(st.get("time", 0.0)), "f")
        b.add_arg(int(st.get("beat", -1)), "i")
        b.add_arg(str(st.get("figure", "")), "s")
        b.add_arg(int(bool(st.get("frozen", False))), "i")
        b.add_arg(int(bool(st.get("resting", False))), "i")
        b.add_arg(str(st.get("forced") or "auto"), "s")
        b.add_arg(_finite(st.get("variation", 0.0)), "f")
        b.add_arg(str(st.get("scenario", "")), "s")
        b.add_arg(int(c.accepted), "i")
        b.add_arg(int(c.bad + c.unknown + c.malformed + c.flood), "i")
        return b.build().dgram


def _finite(v) -> float:
    try:
        v = float(v)
    except (TypeError, ValueError):
        return 0.0
    return v if math.isfinite(v) else 0.0


#: the OSC type tags python-osc parses (others are refused before it sees them)
_KNOWN_TAGS = set("ifdsbhtTFNrm")


def _osc_string(data: bytes, at: int) -> tuple[str, int] | None:
    """The NUL-terminated, 4-byte padded ASCII string at ``at`` and the offset after it."""
    end = data.find(b"\x00", at)
    if end < 0:
        return None
    try:
        text = data[at:end].decode("ascii")
    except UnicodeDecodeError:
        return None
    return text, (end + 4) & ~3


def _elements(data: bytes, depth: int = 0) -> list[tuple[str, str | None, bytes]] | None:
    """``[(address, type tags, message bytes)]`` of a datagram (a message or a bundle of
    them, nested up to 4 deep), split by hand so that nothing malformed reaches python-osc
    (whose parser logs a warning per unknown type tag); ``None`` if it is not OSC."""
    if data.startswith(b"#bundle\x00"):
        if depth > 4 or len(data) < 16:
            return None
        out, i = [], 16
        while i < len(data):
            if i + 4 > len(data):
                return None
            n = int.from_bytes(data[i:i + 4], "big")
            if n <= 0 or n % 4 or i + 4 + n > len(data):
                return None
            sub = _elements(data[i + 4:i + 4 + n], depth + 1)
            if sub is None:
                return None
            out += sub
            i += 4 + n
        return out
    if not data.startswith(b"/") or len(data) % 4:
        return None
    a = _osc_string(data, 0)
    if a is None:
        return None
    addr, j = a
    if j >= len(data):
        return [(addr, "", data)]  # no type tag string: no arguments
    t = _osc_string(data, j)
    if t is None or not t[0].startswith(","):
        return [(addr, None, data)]
    return [(addr, t[0][1:], data)]



# --------------------------------------------------------------------------------------------
# the engine's side: what the commands change (used by LiveEngine.apply_control)
# --------------------------------------------------------------------------------------------
@dataclass
class ShowState:
    """What show control has set on an engine.

    Attributes
    ----------
    forced : str or None
        The style forced with ``/livedance/style`` (``None``: the classifier's, or the style
        the engine was given).
    frozen, resting : bool
    taps : list of float
        ``perf_counter`` times of the recent taps.
    tap_bpm : float
        The tempo the taps gave (``nan`` before 3 taps).
    applied : int
        Commands applied.
    latency : deque of float
        Seconds from each command's arrival at the server to its application (the last 1000).
    """

    forced: str | None = None
    frozen: bool = False
    resting: bool = False
    taps: list = field(default_factory=list)
    tap_bpm: float = float("nan")
    applied: int = 0
    latency: deque = field(default_factory=lambda: deque(maxlen=1000))

    #: taps further apart than this start a new tap sequence (s)
    TAP_GAP = 2.0

    def tap(self, at: float) -> float | None:
        """Record a tap at ``perf_counter`` time ``at``; the tempo of the sequence (median of
        its last 4 intervals) from its third tap on, else ``None``."""
        if self.taps and at - self.taps[-1] > self.TAP_GAP:
            self.taps = []
        self.taps = (self.taps + [at])[-5:]
        if len(self.taps) < 3:
            return None
        iv = sorted(b - a for a, b in zip(self.taps[:-1], self.taps[1:], strict=False))
        med = iv[len(iv) // 2] if len(iv) % 2 else 0.5 * (iv[len(iv) // 2 - 1] + iv[len(iv) // 2])
        bpm = 60.0 / med if med > 0 else float("nan")
        if not 40.0 <= bpm <= 250.0:
            return None
        self.tap_bpm = bpm
        return bpm


class PoseOverride:
    """Freeze and rest over the dance: the pose shown is held (freeze) or moved into the rest
    pose where the dancer stands (rest), and given back to the dance, each blended over
    ``blend_s`` from the pose shown at the change.

    Parameters
    ----------
    blend_s : float
    rest_at : callable
        ``pose (n_dof,) -> the rest pose standing there (n_dof,)``.
    """

    def __init__(self, blend_s: float, rest_at):
        self.blend_s, self.rest_at = float(blend_s), rest_at
        self.reset()

    def reset(self) -> None:
        self._mode: str | None = None
        self._since = -math.inf
        self._from = None
        self._target = None
        self._last = None

    def apply(self, t, angles, labels, frozen: bool, resting: bool):
        """Output poses ``(n, n_dof)`` and labels of frames at ``t (n,)`` s showing the
        dance's ``angles (n, n_dof)`` and ``labels (n,)``."""
        mode = "rest" if resting else "freeze" if frozen else None
        n = len(t)
        if n == 0:
            return angles, labels
        if mode is None and mode == self._mode and t[0] - self._since >= self.blend_s:
            self._last = angles[-1].copy()
            return angles, labels
        out = np.array(angles, dtype=float, copy=True)
        labels = np.array(labels, dtype=object, copy=True)
        for i in range(n):
            if mode != self._mode:
                start = self._last if self._last is not None else angles[i]
                self._mode, self._since, self._from = mode, float(t[i]), np.array(start)
                self._target = self._from.copy() if mode == "freeze" else \
                    self.rest_at(self._from) if mode == "rest" else None
            tgt = angles[i] if mode is None else self._target
            w = min(1.0, (t[i] - self._since) / self.blend_s) if self.blend_s > 0 else 1.0
            out[i] = tgt if w >= 1.0 else self._from + w * (tgt - self._from)
            if mode == "rest":
                labels[i] = ""
            self._last = out[i].copy()
        return out, labels


class ShowStatus(Sink):
    """The state ``/livedance/pong`` reports, kept from the frames the player sends (a sink:
    the control server reads :meth:`snapshot` from its own thread)."""

    name = "show status"

    def __init__(self, engine):
        self.engine = engine
        self._snap: dict = {}

    def send(self, frame) -> None:
        sh = self.engine.show
        self._snap = {  # one new dict per frame: the server reads a complete one
            "style": frame.style, "bpm": frame.bpm if frame.has_beat else 0.0,
            "time": frame.time_s, "beat": int(math.floor(frame.beat)) if frame.has_beat else -1,
            "figure": frame.label, "frozen": sh.frozen, "resting": sh.resting,
            "forced": sh.forced, "variation": self.engine.generator.variation,
            "scenario": self.engine.choreography.scenario}

    def snapshot(self) -> dict:
        return self._snap
