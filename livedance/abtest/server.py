"""``abtest serve``: the A/B test as a small web page (standard library ``http.server``).

The page (``page.html``) asks for consent, gives the instructions, then shows one pair at a
time: the two clips side by side, played in sync (replayable), with the thesis' −2…+2 scale
(§6.4.2) and a "no preference" middle, and the progress.  A participant gets a code at the
start and resumes with it after a reload or a closed tab.  Every answer is appended to
``answers.jsonl`` in the kit and fsync'd before the server replies, so a crash loses nothing
that was acknowledged.

The API (JSON in and out; anything else is refused with a 4xx and nothing is written):

* ``POST /api/start`` ``{"consent": true}`` → a new participant code and the first pair;
* ``GET /api/state?participant=CODE`` → progress and the current pair (resume);
* ``POST /api/answer`` ``{"participant", "trial", "rating", "plays"}`` → the next pair;
* ``GET /clips/NAME.mp4`` → a clip of the manifest, with HTTP range requests.

Bodies over :data:`MAX_BODY` bytes, unknown participants or trials, a trial other than the
participant's current one, ratings outside −2…2 and any path outside the manifest's clips are
refused.  Participant ``i`` (in order of starting) sees the trials in
:func:`~livedance.abtest.layout.participant_sequence` order.
"""

from __future__ import annotations

import html
import json
import os
import re
import secrets
import sys
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from urllib.parse import parse_qs, unquote, urlsplit

from livedance.abtest.layout import participant_sequence
from livedance.abtest.manifest import ANSWERS, CLIP_NAME, CLIPS, read_manifest
from livedance.errors import LivedanceError

MAX_BODY = 4096
RATINGS = (-2, -1, 0, 1, 2)
CODE_ALPHABET = "ABCDEFGHJKLMNPQRSTUVWXYZ23456789"
CODE = re.compile(r"^[A-Z2-9]{8}$")
_CHUNK = 64 * 1024
PAGE = Path(__file__).with_name("page.html")


class RequestError(Exception):
    """A refused request: HTTP ``status`` and a one-line ``message``."""

    def __init__(self, status: int, message: str):
        super().__init__(message)
        self.status = status


def read_answers(path: str | os.PathLike) -> tuple[list[dict], int]:
    """The records of an answers file, and the length in bytes of a cut last line (a crash
    while writing it: that record was never acknowledged; 0 if none).  Every earlier line is
    whole, since each was fsync'd before the next was written."""
    p = Path(path)
    if not p.exists():
        return [], 0
    data = p.read_bytes()
    lines = data.split(b"\n")
    tail = lines[-1]  # after the last newline: empty, or an unfinished record
    recs = []
    for i, ln in enumerate(lines[:-1], 1):
        if not ln.strip():
            continue
        try:
            rec = json.loads(ln)
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise LivedanceError(f"{p}: line {i} is not JSON ({exc})") from None
        if not isinstance(rec, dict) or rec.get("type") not in ("start", "answer"):
            raise LivedanceError(f"{p}: line {i} is not an answer record")
        recs.append(rec)
    return recs, len(tail)


class Study:
    """The test's state: the blind manifest, the participants and their answers, rebuilt
    from ``answers.jsonl`` at start-up; every change is appended and fsync'd first."""

    def __init__(self, kit: str | os.PathLike):
        self.kit = Path(kit)
        self.manifest = read_manifest(self.kit)
        self.trials: dict = self.manifest["trials"]
        self.pairs = [tuple(p) for p in self.manifest["pairs"]]
        self.seed = int(self.manifest["seed"])
        self.clips = {c for t in self.trials.values() for c in (t["left"], t["right"])}
        self.path = self.kit / ANSWERS
        self.lock = threading.Lock()
        self.participants: dict[str, dict] = {}
        recs, cut = read_answers(self.path)
        self.recovered_cut = cut > 0
        if cut:  # drop the unfinished record (never acknowledged) so appends stay whole
            with open(self.path, "r+b") as fh:
                fh.truncate(self.path.stat().st_size - cut)
                fh.flush()
                os.fsync(fh.fileno())
        for i, rec in enumerate(recs, 1):
            try:
                self._apply(rec)
            except (KeyError, TypeError, ValueError, RequestError) as exc:
                raise LivedanceError(f"{self.path}: record {i} does not fit the kit "
                                     f"({exc})") from None

    # -- state ------------------------------------------------------------------------------
    def _apply(self, rec: dict) -> None:
        code = rec["participant"]
        if rec["type"] == "start":
            if code in self.participants:
                raise ValueError(f"participant {code} started twice")
            idx = int(rec["index"])
            self.participants[code] = {"index": idx, "answers": {},
                                       "sequence": participant_sequence(self.pairs, self.seed,
                                                                        idx)}
        else:
            p = self.participants[code]
            cur = self._current(p)
            if rec["trial"] != cur or rec["rating"] not in RATINGS:
                raise ValueError(f"answer to {rec['trial']} out of order")
            p["answers"][rec["trial"]] = rec["rating"]

    @staticmethod
    def _current(p: dict) -> str | None:
        k = len(p["answers"])
        return p["sequence"][k] if k < len(p["sequence"]) else None

    def _append(self, rec: dict) -> None:
        line = (json.dumps(rec, separators=(",", ":")) + "\n").encode()
        new = not self.path.exists()
        with open(self.path, "ab") as fh:
            fh.write(line)
            fh.flush()
            os.fsync(fh.fileno())
        if new:  # the file's directory entry too
            fd = os.open(self.kit, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)

    def state(self, code: str) -> dict:
        p = self._participant(code)
        cur = self._current(p)
        out = {"participant": code, "done": len(p["answers"]), "total": len(p["sequence"]),
               "finished": cur is None}
        if cur is not None:
            t = self.trials[cur]
            out["trial"] = {"id": cur, "left": f"/{CLIPS}/{t['left']}",
                            "right": f"/{CLIPS}/{t['right']}"}
        return out

    def _participant(self, code) -> dict:
        if not isinstance(code, str) or not CODE.match(code):
            raise RequestError(400, "participant code must be 8 letters/digits")
        p = self.participants.get(code)
        if p is None:
            raise RequestError(404, f"unknown participant {code}")
        return p

    # -- actions ----------------------------------------------------------------------------
    def start(self) -> dict:
        with self.lock:
            code = ""
            while not code or code in self.participants:
                code = "".join(secrets.choice(CODE_ALPHABET) for _ in range(8))
            rec = {"type": "start", "participant": code, "index": len(self.participants),
                   "consent": True, "time": time.time()}
            self._append(rec)
            self._apply(rec)
            return self.state(code)

    def answer(self, code, trial, rating, plays) -> dict:
        with self.lock:
            p = self._participant(code)
            if not isinstance(trial, str) or trial not in self.trials:
                raise RequestError(404, f"unknown pair {trial!r}")
            if type(rating) is not int or rating not in RATINGS:
                raise RequestError(400, "rating must be an integer -2..2")
            if type(plays) is not int or not 0 <= plays <= 10000:
                raise RequestError(400, "plays must be an integer 0..10000")
            cur = self._current(p)
            if trial != cur:
                raise RequestError(409, f"pair {trial} is not the current one "
                                        f"({'finished' if cur is None else cur})")
            rec = {"type": "answer", "participant": code, "trial": trial, "rating": rating,
                   "plays": plays, "index": len(p["answers"]), "time": time.time()}
            self._append(rec)
            self._apply(rec)
            return self.state(code)


def parse_range(header: str, size: int) -> tuple[int, int] | None:
    """``Range: bytes=…`` → ``(first, last)`` inclusive; ``None`` to send the whole file
    (no header, a syntax it ignores, or several ranges).  Raises :class:`RequestError` 416
    for a range that starts past the end."""
    m = re.fullmatch(r"\s*bytes=(\d*)-(\d*)\s*", header or "")
    if not m or (not m.group(1) and not m.group(2)):
        return None
    a, b = m.group(1), m.group(2)
    if not a:  # suffix: the last b bytes
        n = int(b)
        if n == 0:
            raise RequestError(416, "empty suffix range")
        return max(0, size - n), size - 1
    first = int(a)
    last = min(int(b), size - 1) if b else size - 1
    if first >= size or (b and int(b) < first):
        raise RequestError(416, f"range {header.strip()} is outside the {size}-byte clip")
    return first, last


def _page(title: str, consent: str) -> bytes:
    """The page (``page.html`` beside this module) with the title and the consent text."""
    return (PAGE.read_text(encoding="utf-8").replace("{{TITLE}}", html.escape(title))
            .replace("{{CONSENT}}", consent)).encode()


class Handler(BaseHTTPRequestHandler):
    server_version = "livedance-abtest"
    protocol_version = "HTTP/1.1"
    study: Study
    page: bytes

    def log_message(self, fmt, *args):  # quiet: the CLI prints what matters
        pass

    # -- plumbing ---------------------------------------------------------------------------
    def _send(self, status: int, body: bytes, ctype: str, extra: dict | None = None,
              head: bool = False) -> None:
        self.send_response(status)
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        self.send_header("X-Content-Type-Options", "nosniff")
        for k, v in (extra or {}).items():
            self.send_header(k, v)
        self.end_headers()
        if not head:
            self.wfile.write(body)

    def _json(self, status: int, doc: dict) -> None:
        self._send(status, json.dumps(doc).encode(), "application/json")

    def _error(self, exc: RequestError, extra: dict | None = None) -> None:
        extra = dict(extra or {})
        if self.command not in ("GET", "HEAD"):  # the body may be unread: end the connection
            extra["Connection"] = "close"
            self.close_connection = True
        self._send(exc.status, json.dumps({"error": str(exc)}).encode(), "application/json",
                   extra, head=self.command == "HEAD")

    def _route(self) -> tuple[str, dict]:
        raw = self.path
        if "\\" in raw or "\x00" in raw or not raw.startswith("/"):
            raise RequestError(400, "malformed path")
        u = urlsplit(raw)
        return unquote(u.path), parse_qs(u.query, max_num_fields=4)

    def _body(self) -> dict:
        if self.headers.get("Transfer-Encoding"):
            raise RequestError(411, "send a Content-Length, not a chunked body")
        n = self.headers.get("Content-Length")
        if n is None or not n.isdigit():
            raise RequestError(411, "a Content-Length is required")
        if int(n) > MAX_BODY:
            raise RequestError(413, f"body over {MAX_BODY} bytes")
        ctype = (self.headers.get("Content-Type") or "").split(";")[0].strip().lower()
        if ctype != "application/json":
            raise RequestError(415, "the body must be application/json")
        raw = self.rfile.read(int(n))
        try:
            doc = json.loads(raw.decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError):
            raise RequestError(400, "the body is not JSON") from None
        if not isinstance(doc, dict):
            raise RequestError(400, "the body must be a JSON object")
        return doc

    # -- methods ----------------------------------------------------------------------------
    def do_GET(self, head: bool = False):  # noqa: N802 - http.server's naming
        try:
            path, query = self._route()
            if path in ("/", "/index.html"):
                return self._send(200, self.page, "text/html; charset=utf-8", head=head)
            if path == "/api/state":
                code = query.get("participant", [])
                if len(code) != 1:
                    raise RequestError(400, "one participant code, please")
                return self._json(200, self.study.state(code[0].strip().upper()))
            if path.startswith(f"/{CLIPS}/"):
                return self._clip(path[len(CLIPS) + 2:], head)
            raise RequestError(404, "no such page")
        except RequestError as exc:
            self._error(exc)
        except Exception as exc:  # noqa: BLE001 - a bug must not kill the connection silently
            self._error(RequestError(500, f"internal error: {type(exc).__name__}"))

    def do_HEAD(self):  # noqa: N802
        self.do_GET(head=True)

    def do_POST(self):  # noqa: N802
        try:
            path, _ = self._route()
            if path not in ("/api/start", "/api/answer"):
                raise RequestError(404, "no such API")
            doc = self._body()
            if path == "/api/start":
                if set(doc) != {"consent"} or doc["consent"] is not True:
                    raise RequestError(400, "consent must be given: {\"consent\": true}")
                return self._json(201, self.study.start())
            if set(doc) - {"participant", "trial", "rating", "plays"} or \
                    not {"participant", "trial", "rating"} <= set(doc):
                raise RequestError(400, "an answer is {participant, trial, rating, plays}")
            code = doc["participant"].strip().upper() if isinstance(doc["participant"], str) \
                else doc["participant"]
            return self._json(200, self.study.answer(code, doc["trial"], doc["rating"],
                                                     doc.get("plays", 0)))
        except RequestError as exc:
            self._error(exc)
        except Exception as exc:  # noqa: BLE001 - a bug must not kill the connection silently
            self._error(RequestError(500, f"internal error: {type(exc).__name__}"))

    def _refuse(self):
        self._error(RequestError(405, f"method {self.command} not allowed"))

    do_PUT = do_DELETE = do_PATCH = do_OPTIONS = _refuse  # noqa: N815

    def _clip(self, name: str, head: bool) -> None:
        if not CLIP_NAME.match(name) or name not in self.study.clips:
            raise RequestError(404, "no such clip")
        f = self.study.kit / CLIPS / name
        size = f.stat().st_size
        try:
            rng = parse_range(self.headers.get("Range", ""), size)
        except RequestError as exc:
            return self._error(exc, {"Content-Range": f"bytes */{size}"})
        first, last = rng if rng else (0, size - 1)
        n = last - first + 1
        self.send_response(206 if rng else 200)
        self.send_header("Content-Type", "video/mp4")
        self.send_header("Accept-Ranges", "bytes")
        self.send_header("Content-Length", str(n))
        self.send_header("Cache-Control", "no-store")
        if rng:
            self.send_header("Content-Range", f"bytes {first}-{last}/{size}")
        self.end_headers()
        if head:
            return
        try:
            with open(f, "rb") as fh:
                fh.seek(first)
                while n > 0:
                    buf = fh.read(min(_CHUNK, n))
                    if not buf:
                        break
                    self.wfile.write(buf)
                    n -= len(buf)
        except (BrokenPipeError, ConnectionResetError):  # the browser moved on (seek)
            self.close_connection = True


class KitServer(ThreadingHTTPServer):
    """A threaded HTTP server that takes a browser dropping a connection in its stride."""

    daemon_threads = True

    def handle_error(self, request, client_address):
        exc = sys.exc_info()[1]
        if isinstance(exc, (ConnectionError, TimeoutError)):
            return  # a closed tab, a seek that abandoned a range request
        print(f"livedance abtest: error serving {client_address[0]}: "
              f"{type(exc).__name__}: {exc}", file=sys.stderr)


def make_server(kit: str | os.PathLike, host: str = "127.0.0.1", port: int = 8080
                ) -> KitServer:
    """A server for the kit at ``kit`` (not yet serving; call ``serve_forever``)."""
    study = Study(kit)
    consent_file = Path(kit) / "consent.txt"
    if consent_file.is_file():
        consent = "".join(f"<p>{html.escape(p.strip())}</p>" for p in
                          consent_file.read_text(encoding="utf-8").split("\n\n") if p.strip())
    else:
        consent = DEFAULT_CONSENT
    page = _page(study.manifest.get("title") or "A/B dance test", consent)
    handler = type("KitHandler", (Handler,), {"study": study, "page": page})
    try:
        srv = KitServer((host, port), handler)
    except OSError as exc:
        raise LivedanceError(f"{host}:{port}: cannot listen ({exc.strerror or exc})") from None
    srv.study = study
    return srv


DEFAULT_CONSENT = (
    "<p>You are invited to take part in a study of computer-generated dance. You will watch "
    "short animations of a dancer set to music, two at a time, and say which one you prefer. "
    "It takes about half an hour; you may stop at any time and come back later with the code "
    "you will be given.</p><p>We record only your ratings, a random code and the time of each "
    "answer: no name, no address, nothing that identifies you. Your ratings are used for "
    "research and may be published in aggregate.</p>")
