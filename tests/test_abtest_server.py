"""abtest server over real HTTP: the happy path, strict validation (bad requests get a 4xx
and nothing is written), range requests for the clips, and durable, recoverable JSONL."""

from __future__ import annotations

import http.client
import json
import threading

import numpy as np
import pytest

from livedance.abtest import server as srv_mod
from livedance.abtest.layout import SongSpan, make_layout, participant_sequence
from livedance.abtest.manifest import CLIPS, MANIFEST, clip_names, manifest_document, write_json
from livedance.abtest.server import Study, make_server, parse_range, read_answers
from livedance.errors import LivedanceError


def make_fake_kit(d, n_segments=3, seed=0):
    """A kit whose clips are random bytes (the server never decodes them)."""
    down = tuple(0.5 + 2.0 * np.arange(200))
    lay = make_layout([SongSpan("s", down, 0.0, 400.0)], [n_segments], 15.0, seed)
    clips = clip_names(lay)
    (d / CLIPS).mkdir(parents=True)
    rng = np.random.default_rng(seed)
    for name in clips.values():
        (d / CLIPS / name).write_bytes(rng.integers(0, 256, 5000 + int(rng.integers(900)),
                                                    dtype=np.uint8).tobytes())
    write_json(d / MANIFEST, manifest_document(lay, clips, "t"))
    (d / "key.json").write_text('{"secret": "never served"}')
    return lay


@pytest.fixture
def served(tmp_path):
    lay = make_fake_kit(tmp_path)
    srv = make_server(tmp_path, port=0)
    th = threading.Thread(target=srv.serve_forever, args=(0.05,), daemon=True)
    th.start()
    yield tmp_path, srv, lay
    srv.shutdown()
    srv.server_close()


def request(srv, method, path, body=None, headers=None, raw=None):
    c = http.client.HTTPConnection(*srv.server_address[:2], timeout=10)
    h = dict(headers or {})
    data = raw if raw is not None else (json.dumps(body).encode() if body is not None else None)
    if data is not None and "Content-Type" not in h:
        h["Content-Type"] = "application/json"
    c.request(method, path, body=data, headers=h)
    r = c.getresponse()
    out = r.status, dict(r.getheaders()), r.read()
    c.close()
    return out


def jreq(srv, method, path, body=None, **kw):
    st, _, data = request(srv, method, path, body, **kw)
    return st, json.loads(data)


def test_it_listens_on_localhost_unless_told_otherwise(served):
    _, srv, _ = served
    assert srv.server_address[0] == "127.0.0.1"


def test_a_participant_starts_answers_in_their_order_and_resumes(served, monkeypatch):
    d, srv, lay = served
    synced = []
    real_fsync = srv_mod.os.fsync
    monkeypatch.setattr(srv_mod.os, "fsync", lambda fd: (synced.append(fd), real_fsync(fd)))
    st, hdr, page = request(srv, "GET", "/")
    assert st == 200 and b"Strongly prefer A" in page and b"No preference" in page
    st, s = jreq(srv, "POST", "/api/start", {"consent": True})
    assert st == 201 and s["done"] == 0 and s["total"] == 6 and not s["finished"]
    code = s["participant"]
    order = participant_sequence(lay.pairs, lay.seed, 0)
    assert s["trial"]["id"] == order[0]
    given = []
    for k, tid in enumerate(order):
        n_before = len(synced)
        st, s = jreq(srv, "POST", "/api/answer", {"participant": code, "trial": tid,
                                                   "rating": k % 5 - 2, "plays": 1})
        assert st == 200 and s["done"] == k + 1
        given.append((tid, k % 5 - 2))
        recs, _ = read_answers(d / "answers.jsonl")  # on disk before the reply came
        assert [(r["trial"], r["rating"]) for r in recs if r["type"] == "answer"] == given
        assert len(synced) > n_before
        if k == 2:  # resume mid-way by code (lower case and spaces are fine)
            st, r = jreq(srv, "GET", f"/api/state?participant=%20{code.lower()}")
            assert st == 200 and r["trial"]["id"] == order[3] and r["done"] == 3
    assert s["finished"] and "trial" not in s
    # a second participant gets the mirrored order
    st, s2 = jreq(srv, "POST", "/api/start", {"consent": True})
    assert s2["trial"]["id"] == participant_sequence(lay.pairs, lay.seed, 1)[0]


BAD_POSTS = [
    ("/api/start", {"consent": False}, 400),
    ("/api/start", {}, 400),
    ("/api/answer", {"participant": "ZZZZZZZZ", "trial": "T", "rating": 0}, 404),
    ("/api/answer", {"participant": "bad code!", "trial": "T", "rating": 0}, 400),
    ("/api/answer", {"participant": "@", "trial": "t000000", "rating": 0}, 400),
    ("/api/nope", {"consent": True}, 404),
]


def test_bad_requests_get_a_4xx_and_write_nothing(served):
    d, srv, lay = served
    st, s = jreq(srv, "POST", "/api/start", {"consent": True})
    code, cur = s["participant"], s["trial"]["id"]
    other = next(t.id for t in lay.trials if t.id != cur)
    before = (d / "answers.jsonl").read_bytes()
    cases = [(p, b, c) for p, b, c in BAD_POSTS] + [
        ("/api/answer", {"participant": code, "trial": "tffffff", "rating": 0}, 404),
        ("/api/answer", {"participant": code, "trial": "../key", "rating": 0}, 404),
        ("/api/answer", {"participant": code, "trial": other, "rating": 0}, 409),
        ("/api/answer", {"participant": code, "trial": cur, "rating": 3}, 400),
        ("/api/answer", {"participant": code, "trial": cur, "rating": "1"}, 400),
        ("/api/answer", {"participant": code, "trial": cur, "rating": 1.0}, 400),
        ("/api/answer", {"participant": code, "trial": cur, "rating": True}, 400),
        ("/api/answer", {"participant": code, "trial": cur, "rating": None}, 400),
        ("/api/answer", {"participant": code, "trial": cur, "rating": 1, "plays": -1}, 400),
        ("/api/answer", {"participant": code, "trial": cur, "rating": 1, "x": 1}, 400),
        ("/api/answer", {"participant": code, "trial": cur}, 400),
        ("/api/answer", [code, cur, 1], 400),
    ]
    for path, body, want in cases:
        st, r = jreq(srv, "POST", path, body)
        assert st == want, (path, body, st, r)
        assert "error" in r
    # oversized, unsized, chunked, not JSON, not declared JSON
    big = json.dumps({"participant": code, "trial": cur, "rating": 1,
                      "plays": 1, "pad": "x" * 5000}).encode()
    assert request(srv, "POST", "/api/answer", raw=big)[0] == 413
    ok = json.dumps({"participant": code, "trial": cur, "rating": 1}).encode()
    assert request(srv, "POST", "/api/answer", raw=ok,
                   headers={"Content-Type": "text/plain"})[0] == 415
    assert request(srv, "POST", "/api/answer", raw=b"{not json")[0] == 400
    assert request(srv, "POST", "/api/answer", raw=b"\xff\xfe")[0] == 400
    c = http.client.HTTPConnection(*srv.server_address[:2], timeout=10)
    c.putrequest("POST", "/api/answer")
    c.putheader("Content-Type", "application/json")
    c.endheaders()
    assert c.getresponse().status == 411
    c.close()
    c = http.client.HTTPConnection(*srv.server_address[:2], timeout=10)
    # the headers of a chunked body only: the server refuses before any chunk (sending the
    # body too would race with its reply and close)
    c.putrequest("POST", "/api/answer")
    c.putheader("Content-Type", "application/json")
    c.putheader("Transfer-Encoding", "chunked")
    c.endheaders()
    assert c.getresponse().status == 411
    c.close()
    for m in ("PUT", "DELETE", "PATCH"):
        assert request(srv, m, "/api/answer", raw=ok)[0] == 405
    # unknown participant on resume, malformed query
    assert jreq(srv, "GET", "/api/state?participant=ZZZZZZZZ")[0] == 404
    assert jreq(srv, "GET", "/api/state")[0] == 400
    assert (d / "answers.jsonl").read_bytes() == before
    # and the good answer still goes through afterwards
    assert jreq(srv, "POST", "/api/answer", {"participant": code, "trial": cur,
                                             "rating": 1})[0] == 200


@pytest.mark.parametrize("path", [
    "/key.json", "/manifest.json", "/answers.jsonl", "/clips/../key.json",
    "/clips/%2e%2e/key.json", "/clips/..%2fkey.json", "/clips/%2e%2e%2fmanifest.json",
    "/clips/0123456789abcdef.mp4", "/clips/", "/clips", "/../../etc/passwd",
    "/clips/..\\key.json", "/%00", "//etc/passwd", "/clips/0123456789ABCDEF.mp4",
])
def test_paths_outside_the_manifest_clips_are_refused(served, path):
    _, srv, _ = served
    c = http.client.HTTPConnection(*srv.server_address[:2], timeout=10)
    c.putrequest("GET", path, skip_accept_encoding=True)
    c.endheaders()
    r = c.getresponse()
    body = r.read()
    c.close()
    assert r.status in (400, 404), path
    assert b"never served" not in body


def test_clips_are_served_whole_and_by_byte_ranges(served):
    d, srv, _ = served
    name = sorted((d / CLIPS).iterdir())[0].name
    data = (d / CLIPS / name).read_bytes()
    n = len(data)
    st, h, body = request(srv, "GET", f"/clips/{name}")
    assert st == 200 and body == data and h["Accept-Ranges"] == "bytes"
    assert h["Content-Type"] == "video/mp4"
    for rng, a, b in [("bytes=0-99", 0, 99), ("bytes=100-", 100, n - 1),
                      ("bytes=-50", n - 50, n - 1), (f"bytes=10-{n + 100}", 10, n - 1),
                      ("bytes=0-0", 0, 0)]:
        st, h, body = request(srv, "GET", f"/clips/{name}", headers={"Range": rng})
        assert st == 206, rng
        assert body == data[a:b + 1] and h["Content-Range"] == f"bytes {a}-{b}/{n}"
        assert int(h["Content-Length"]) == b - a + 1
    st, h, _ = request(srv, "GET", f"/clips/{name}", headers={"Range": f"bytes={n}-"})
    assert st == 416 and h["Content-Range"] == f"bytes */{n}"
    st, h, body = request(srv, "HEAD", f"/clips/{name}")
    assert st == 200 and body == b"" and int(h["Content-Length"]) == n
    # a syntax it does not take (several ranges) is the whole file, as RFC 9110 allows
    st, _, body = request(srv, "GET", f"/clips/{name}", headers={"Range": "bytes=0-1,5-9"})
    assert st == 200 and body == data


def test_parse_range_edges():
    assert parse_range("", 10) is None and parse_range("items=0-1", 10) is None
    assert parse_range("bytes=-", 10) is None
    assert parse_range("bytes=-20", 10) == (0, 9)
    with pytest.raises(srv_mod.RequestError):
        parse_range("bytes=5-2", 10)
    with pytest.raises(srv_mod.RequestError):
        parse_range("bytes=-0", 10)


def test_a_cut_last_line_is_dropped_on_restart_and_the_answers_go_on_whole(tmp_path):
    lay = make_fake_kit(tmp_path, n_segments=2)
    st = Study(tmp_path)
    code = st.start()["participant"]
    order = participant_sequence(lay.pairs, lay.seed, 0)
    st.answer(code, order[0], 2, 1)
    with open(tmp_path / "answers.jsonl", "ab") as fh:  # a crash in the middle of a write
        fh.write(b'{"type":"answer","participant":"' + code.encode() + b'","tri')
    st2 = Study(tmp_path)  # a restart
    assert st2.recovered_cut and st2.state(code)["trial"]["id"] == order[1]
    st2.answer(code, order[1], -1, 2)
    recs, cut = read_answers(tmp_path / "answers.jsonl")
    assert not cut
    assert [(r["trial"], r["rating"]) for r in recs if r["type"] == "answer"] == \
        [(order[0], 2), (order[1], -1)]
    assert Study(tmp_path).state(code)["done"] == 2


def test_an_answers_file_that_does_not_fit_the_kit_is_a_one_line_error(tmp_path):
    make_fake_kit(tmp_path)
    (tmp_path / "answers.jsonl").write_text('{"type":"start","participant":"AAAAAAAA",'
                                            '"index":0}\nnot json\n{"type":"start"}\n')
    with pytest.raises(LivedanceError, match="answers.jsonl: line 2 is not JSON"):
        Study(tmp_path)
    (tmp_path / "answers.jsonl").write_text('{"type":"answer","participant":"AAAAAAAA",'
                                            '"trial":"t0","rating":1}\n')
    with pytest.raises(LivedanceError, match="record 1 does not fit the kit"):
        Study(tmp_path)


def test_serving_a_folder_that_is_not_a_kit_is_a_one_line_error(tmp_path, capsys):
    from livedance.cli import main

    assert main(["abtest", "serve", str(tmp_path), "--port", "0"]) == 2
    err = capsys.readouterr().err.strip()
    assert "manifest.json: no such file" in err and len(err.splitlines()) == 1
