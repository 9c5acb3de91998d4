"""What every streaming sink shares: the :class:`Sink` habit, UDP and quaternion helpers.

A sink is opened once, receives frames one at a time at the output clock, and is closed::

    with OscSink("127.0.0.1", 9000) as osc, BvhRecorder("take.bvh", skeleton, fps=60) as rec:
        for frame in source:
            osc.send(frame)
            rec.send(frame)

The same :class:`~livedance.frames.Frame` goes to every sink — the pose, the beat and the
events computed once, where the dance is made (:mod:`livedance.frames`) — and each sink only
packs what it needs.  A sink that cannot go on (the user closed the window) raises
:class:`~livedance.frames.StopPlayback`; :class:`~livedance.sinks.player.Player` then stops
cleanly.
"""

from __future__ import annotations

import socket

import numpy as np

from livedance.errors import LivedanceError
from livedance.frames import Frame, StopPlayback


class Sink:
    """Base class: ``open()`` / ``send(frame)`` / ``close()``, usable as a context manager.

    ``every_frame``: a recording sink (BVH) wants every frame even when the player is late
    and drops frames for the real-time sinks; the player then catches it up.
    """

    every_frame = False
    name = "sink"

    def open(self) -> Sink:
        return self

    def send(self, frame: Frame) -> None:
        raise NotImplementedError

    def close(self) -> None:
        pass

    def abort(self) -> None:
        """Close after an error (a recording sink discards its partial output)."""
        self.close()

    def describe(self) -> str:
        return self.name

    def __enter__(self) -> Sink:
        return self.open()

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None or issubclass(exc_type, (KeyboardInterrupt, StopPlayback)):
            self.close()
        else:
            self.abort()


def parse_host_port(text: str, what: str = "--osc") -> tuple[str, int]:
    """``"HOST:PORT"`` (``[v6]:PORT`` for IPv6) → ``(host, port)``; one-line error otherwise."""
    t = str(text).strip()
    if t.startswith("["):
        host, sep, port = t[1:].partition("]:")
    elif t.count(":") > 1:  # "::1" is not host ':' port 1
        raise LivedanceError(f"{what} {text!r}: an IPv6 address needs brackets and a port, "
                             "e.g. [::1]:9000")
    else:
        host, sep, port = t.rpartition(":")
    if not sep or not host or not port:
        raise LivedanceError(f"{what} {text!r}: expected HOST:PORT, e.g. 127.0.0.1:9000")
    try:
        p = int(port)
    except ValueError:
        raise LivedanceError(f"{what} {text!r}: port {port!r} is not a number") from None
    check_port(p, f"{what} {text!r}")
    return host, p


def check_port(port: int, what: str) -> int:
    if not isinstance(port, (int, np.integer)) or isinstance(port, bool) or \
            not 1 <= int(port) <= 65535:
        raise LivedanceError(f"{what}: port must be an integer 1..65535, got {port!r}")
    return int(port)


def udp_socket(host: str, port: int, what: str) -> tuple[socket.socket, tuple]:
    """A UDP socket and the resolved destination address of ``host:port``.

    Raises a one-line :class:`LivedanceError` for a bad port or a host that does not resolve.
    """
    check_port(port, what)
    if not isinstance(host, str) or not host.strip() or any(c.isspace() for c in host):
        raise LivedanceError(f"{what}: bad host name {host!r}")
    try:
        infos = socket.getaddrinfo(host, int(port), type=socket.SOCK_DGRAM)
    except (socket.gaierror, UnicodeError) as exc:
        raise LivedanceError(f"{what}: cannot resolve host {host!r} ({exc})") from None
    family, _, _, _, addr = infos[0]
    sock = socket.socket(family, socket.SOCK_DGRAM)
    if family == socket.AF_INET:
        try:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_BROADCAST, 1)
        except OSError:
            pass
    return sock, addr


def quat_from_matrix(m: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` → unit quaternions ``(..., 4)`` ``(w, x, y, z)``, w ≥ 0.

    Shepperd's method, branch-free over the batch (every case computed, the best-conditioned
    one taken per matrix): for a frame's 24 joints it is ~10× faster than going through
    scipy's ``Rotation``, which dominates a sink's per-frame cost otherwise.
    """
    m = np.asarray(m, dtype=float)
    m00, m11, m22 = m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]
    t = np.stack([1 + m00 + m11 + m22, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22,
                  1 - m00 - m11 + m22], axis=-1)
    a = m[..., 2, 1] - m[..., 1, 2]
    b = m[..., 0, 2] - m[..., 2, 0]
    c = m[..., 1, 0] - m[..., 0, 1]
    d = m[..., 0, 1] + m[..., 1, 0]
    e = m[..., 0, 2] + m[..., 2, 0]
    g = m[..., 1, 2] + m[..., 2, 1]
    cases = np.stack([np.stack([t[..., 0], a, b, c], -1), np.stack([a, t[..., 1], d, e], -1),
                      np.stack([b, d, t[..., 2], g], -1), np.stack([c, e, g, t[..., 3]], -1)],
                     axis=-2)
    k = np.argmax(t, axis=-1)
    q = np.take_along_axis(cases, k[..., None, None], axis=-2)[..., 0, :]
    q = q / (2.0 * np.sqrt(np.take_along_axis(t, k[..., None], axis=-1)))
    return q * np.where(q[..., :1] < 0, -1.0, 1.0)
