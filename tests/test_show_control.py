"""Show control: the OSC server's validation over real UDP, the engine's side of every command,
and a flood of 10,000 messages per second for 10 s against the frame rate and beat timing."""

from __future__ import annotations

import socket
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
from _show import Record

from livedance.errors import LivedanceError
from livedance.live.control import (
    Command,
    ControlInbox,
    ControlServer,
    ShowState,
    parse_control_address,
)
from livedance.sinks.osc import message_element


def _msg(address, *args) -> bytes:
    return message_element(address, list(args))[4:]  # the message without its size prefix


def _bundle(*msgs) -> bytes:
    return b"#bundle\x00" + b"\x00" * 7 + b"\x01" + b"".join(
        len(m).to_bytes(4, "big") + m for m in msgs)


def _wait(cond, timeout=3.0):
    t0 = time.time()
    while not cond() and time.time() - t0 < timeout:
        time.sleep(0.01)
    return cond()


@pytest.fixture
def server():
    logged = []
    inbox = ControlInbox()
    srv = ControlServer("127.0.0.1", 0, inbox, styles=["C", "R", "T", "W"],
                        state=lambda: {"style": "C", "bpm": 121.5, "time": 12.25, "beat": 24,
                                       "figure": "C-3", "frozen": True, "forced": "R",
                                       "variation": 0.5, "scenario": "best"},
                        log=logged.append)
    srv.start()
    cli = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    cli.bind(("127.0.0.1", 0))
    cli.settimeout(2.0)
    yield srv, inbox, cli, logged
    cli.close()
    srv.stop()


def test_every_valid_command_reaches_the_inbox_in_order(server):
    srv, inbox, cli, logged = server
    good = [_msg("/livedance/style", "R"), _msg("/livedance/style", "auto"),
            _msg("/livedance/style", "t"), _msg("/livedance/freeze", 1),
            _msg("/livedance/freeze", 0.0), _msg("/livedance/rest"), _msg("/livedance/rest", 0),
            _msg("/livedance/variation", 0.75), _msg("/livedance/variation", 2),
            _msg("/livedance/scenario", "likely"), _msg("/livedance/tap"),
            _msg("/livedance/tap", 1.0), _msg("/livedance/tap", 0.0),  # a button's release
            _bundle(_msg("/livedance/freeze", 1), _msg("/livedance/variation", 0.0))]
    for d in good:
        cli.sendto(d, srv.address)
    assert _wait(lambda: srv.counts.accepted == 15)
    got = [(c.kind, c.value) for c in inbox.take()]
    assert got == [("style", "R"), ("style", "auto"), ("style", "T"), ("freeze", True),
                   ("freeze", False), ("rest", True), ("rest", False), ("variation", 0.75),
                   ("variation", 2.0), ("scenario", "likely"), ("tap", None), ("tap", None),
                   ("freeze", True), ("variation", 0.0)]
    assert srv.counts.bad == 0 and not logged and len(inbox) == 0


def test_bad_messages_are_counted_and_logged_once_per_address_and_unknown_ones_ignored(server):
    srv, inbox, cli, logged = server
    bad = [_msg("/livedance/style", 3), _msg("/livedance/style", "Z"),
           _msg("/livedance/freeze", 2), _msg("/livedance/freeze", "yes"),
           _msg("/livedance/freeze"), _msg("/livedance/rest", 7),
           _msg("/livedance/variation", 2.5), _msg("/livedance/variation", float("nan")),
           _msg("/livedance/variation", "a"), _msg("/livedance/variation", -0.1),
           _msg("/livedance/scenario", "nope"), _msg("/livedance/tap", "x"),
           _msg("/livedance/ping", 70000), _msg("/livedance/ping", "x")]
    unknown = [_msg("/livedance/jump", 1), _msg("/other/thing"), _msg("/livedance")]
    garbage = [b"hello world", b"\x00\x01\x02", b"/livedance/style\x00\x00\x00\x00,q\x00\x00"]
    for d in bad + unknown + garbage:
        cli.sendto(d, srv.address)
    n = len(bad) + len(unknown) + len(garbage)
    assert _wait(lambda: srv.counts.received == n)
    assert _wait(lambda: srv.counts.bad + srv.counts.unknown + srv.counts.malformed == n)
    c = srv.counts
    # the unknown type tag 'q' is a bad /livedance/style; the other two are not OSC at all
    assert (c.bad, c.unknown, c.accepted, c.malformed) == (len(bad) + 1, 3, 0, 2)
    assert len(inbox) == 0  # nothing reached the engine
    # one line per address: style, freeze, rest, variation, scenario, tap, ping, <malformed>
    addrs = [ln.split("bad message to ")[1].split(":")[0] for ln in logged]
    assert sorted(addrs) == sorted(["/livedance/style", "/livedance/freeze", "/livedance/rest",
                                    "/livedance/variation", "/livedance/scenario",
                                    "/livedance/tap", "/livedance/ping", "<malformed>"])
    assert any("expected one float in [0, 2]" in ln for ln in logged)
    assert c.by_address["/livedance/variation"] == [4, 0]
    assert c.by_address["/livedance/style"] == [3, 0]  # logged once, for the first of them
    assert c.by_address["/livedance/jump"] == [0, 1]
    # the server is still answering
    cli.sendto(_msg("/livedance/ping"), srv.address)
    assert cli.recvfrom(65536)[0].startswith(b"/livedance/pong")


def test_ping_is_answered_with_pong_and_the_engine_state_to_the_sender_or_a_port(server):
    from pythonosc.osc_message import OscMessage

    srv, inbox, cli, logged = server
    cli.sendto(_msg("/livedance/ping"), srv.address)
    m = OscMessage(cli.recvfrom(65536)[0])
    assert m.address == "/livedance/pong"
    assert list(m.params) == ["C", 121.5, 12.25, 24, "C-3", 1, 0, "R", 0.5, "best", 0, 0]
    other = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    other.bind(("127.0.0.1", 0))
    other.settimeout(2.0)
    cli.sendto(_msg("/livedance/ping", other.getsockname()[1]), srv.address)
    assert OscMessage(other.recvfrom(65536)[0]).address == "/livedance/pong"
    other.close()
    assert srv.counts.pings == 2


def test_control_listens_on_loopback_unless_a_host_is_given():
    assert parse_control_address("9100") == ("127.0.0.1", 9100)
    assert parse_control_address("0.0.0.0:9100") == ("0.0.0.0", 9100)
    assert parse_control_address("[::1]:9100") == ("::1", 9100)
    for bad in ("", "abc", "host:", "127.0.0.1:0", "70000", "1.2.3.4:x"):
        with pytest.raises(LivedanceError, match="--control"):
            parse_control_address(bad)
    inbox = ControlInbox()
    with ControlServer("127.0.0.1", 0, inbox) as a:
        assert not a.exposed
        with pytest.raises(LivedanceError, match="cannot listen there"):
            ControlServer("127.0.0.1", a.address[1], inbox)
    b = ControlServer("0.0.0.0", 0, inbox)
    assert b.exposed
    b.stop()


def test_the_inbox_is_bounded_and_keeps_the_newest_commands():
    box = ControlInbox(capacity=4)
    for i in range(10):
        box.put(Command("variation", i / 10, 0.0))
    assert box.overflow == 6 and [c.value for c in box.take()] == [0.6, 0.7, 0.8, 0.9]


def test_three_taps_give_the_tempo_and_a_pause_starts_a_new_sequence():
    sh = ShowState()
    assert sh.tap(10.0) is None and sh.tap(10.5) is None
    assert sh.tap(11.0) == pytest.approx(120.0)
    assert sh.tap(11.52) == pytest.approx(60 / 0.5)  # median of 0.5, 0.5, 0.52
    assert sh.tap(20.0) is None and sh.tap(20.4) is None  # 8.5 s later: a new sequence
    assert sh.tap(20.8) == pytest.approx(150.0)


# --------------------------------------------------------------------------------------------
# the engine's side
# --------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def tune():
    from livedance.audio.synth import make_tune
    from livedance.live.engine import SR

    return make_tune(bpm=120, meter=4, bars=14, sr=SR, seed=3)


def _feed(engine, y, script, block=2048):
    """Frames of ``y`` fed in blocks; ``script``: ``{stream time s: [Command…]}`` put into the
    engine's inbox when the analysis reaches that time."""
    from livedance.live.engine import SR

    inbox = ControlInbox()
    engine.attach_control(inbox)
    todo = sorted(script.items())
    out = []
    for i in range(0, len(y), block):
        while todo and todo[0][0] <= i / SR:
            for c in todo.pop(0)[1]:
                inbox.put(c)
        out += engine.process_online(y[i:i + block])
    return out + engine.finish()


def test_an_attached_but_silent_control_leaves_the_frames_identical(model, tune):
    from livedance.live.engine import LiveEngine

    a = LiveEngine(model, fps=30, style="C").process(tune.y)
    b = _feed(LiveEngine(model, fps=30, style="C"), tune.y, {})
    assert len(a) == len(b) and [x.label for x in a] == [y.label for y in b]
    # as the engine's own test of block-by-block against whole-signal frames
    np.testing.assert_allclose([x.angles for x in a], [y.angles for y in b], atol=1e-7)


def test_forced_style_freeze_rest_variation_scenario_and_tap_steer_the_live_dance(model, tune):
    from livedance.live.engine import LiveEngine

    t0 = time.perf_counter()
    taps = [Command("tap", None, t0 + 0.5 * i) for i in range(4)]  # 120 BPM
    eng = LiveEngine(model, fps=30, style="C")
    frames = _feed(eng, tune.y, {
        7.0: [Command("style", "R", 0.0)],
        13.0: [Command("freeze", True, 0.0)], 15.0: [Command("freeze", False, 0.0)],
        18.0: [Command("rest", True, 0.0), Command("variation", 0.0, 0.0)],
        21.0: [Command("rest", False, 0.0), Command("scenario", "likely", 0.0)], 23.0: taps})
    t = np.array([f.time_s for f in frames])
    A = np.array([f.angles for f in frames])
    # the style: C figures first, then R ones (after the C figures decided by 7 s)
    styles = [f.style for f in frames if f.label]
    assert styles[0] == "C" and "R" in styles
    first_r = next(f for f in frames if f.style == "R" and f.label)
    assert first_r.time_s > 7.0 and all(f.style == "R" for f in frames
                                        if f.label and f.time_s > first_r.time_s)
    # on the first bar line the R dance could be ready for (8.0 s): the C one is cut short
    # there (it had decided figures to 11.0 s, and R came at 12.0 s when it danced them out)
    assert first_r.time_s < 7.0 + 0.35 + 0.5 + 2.0 + 0.1, first_r.time_s  # + a beat + a bar
    assert eng.show.forced == "R" and eng.dances[-1].style == "R"
    # freeze: the pose held (after the block boundary it took effect at), then blended back
    held = (t > 13.2) & (t < 14.9)
    assert held.sum() > 40 and np.abs(np.diff(A[held], axis=0)).max() == 0.0
    moving = (t > 15.7) & (t < 17.5)
    assert np.abs(np.diff(A[moving], axis=0)).max() > 1e-3
    step = np.abs(np.diff(A[(t > 14.5) & (t < 16.0)], axis=0)).max()
    assert step < 0.2  # no jump back into the dance: blended over 0.5 s
    # rest: the rest pose (standing, no figure), then dancing again
    rest = (t > 18.7) & (t < 20.9)
    assert all(frames[i].label == "" for i in np.flatnonzero(rest))
    rp = eng.pose.rest_at(A[np.flatnonzero(rest)[0]])
    assert np.abs(A[rest] - rp).max() < 1e-9
    assert any(frames[i].label for i in np.flatnonzero(t > 21.7))
    assert eng.generator.variation == 0.0 and eng.choreography.scenario == "likely"
    # the tap: the tempo hint reached the tracker
    assert eng.show.tap_bpm == pytest.approx(120.0) and eng.show.applied == 11
    assert eng.tracker.transition_.T is not eng.tracker._T_base or eng.time > 23.0 + 8.0


def test_style_auto_gives_the_choice_back_to_the_classifier(model, tune):
    from livedance.live.engine import LiveEngine

    eng = LiveEngine(model, fps=30)
    _feed(eng, tune.y[: 22050 * 12], {3.0: [Command("style", "T", 0.0)],
                                      10.0: [Command("style", "auto", 0.0)]})
    assert eng.show.forced is None and eng.sections[0].style == "T"  # no votes yet against it
    # (a provisional cha-cha may have started before the command: the tango follows it)
    assert eng.dances and eng.dances[-1].style == "T"
    assert eng.sections[0].checks >= 1  # the window at 8 s was skipped while forced


# --------------------------------------------------------------------------------------------
# the flood
# --------------------------------------------------------------------------------------------
FLOOD = textwrap.dedent("""
    import socket, sys, time
    sys.path.insert(0, ".")
    from livedance.sinks.osc import message_element
    def m(a, *x): return message_element(a, list(x))[4:]
    port, rate, seconds = int(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3])
    mix = ([m("/livedance/jump", 1), m("/x/y"), m("/livedance/style", 3),
            m("/livedance/variation", "x"), m("/livedance/freeze", 7), b"\\x01garbage",
            m("/livedance/variation", 0.5), m("/livedance/ping"), m("/livedance/style", "Z"),
            b"#bundle\\x00junk"])
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    n, t0 = 0, time.perf_counter()
    per_tick = rate // 100
    while True:
        now = time.perf_counter() - t0
        if now >= seconds:
            break
        for _ in range(per_tick):
            s.sendto(mix[n % len(mix)], ("127.0.0.1", port))
            n += 1
        time.sleep(max(0.0, (n // per_tick) * 0.01 - (time.perf_counter() - t0)))
    print(n, time.perf_counter() - t0)
""")


def _play_live(model, y, seconds, flood_rate=0, at_us=True):
    """``livedance live`` as in a room for ``seconds``: 512-sample blocks analysed as the
    player needs them (no read-ahead), a control server listening; with ``flood_rate`` a
    separate process floods the server (or, not ``at_us``, a socket nobody reads: the same
    cost of flooding the machine) with that many messages per second."""
    from livedance.live.control import ShowStatus
    from livedance.live.engine import LiveEngine
    from livedance.live.source import EngineSource
    from livedance.sinks.player import Player, WallClock

    eng = LiveEngine(model, fps=60, style="C", threaded=True)
    inbox = ControlInbox()
    status = ShowStatus(eng)
    srv = ControlServer("127.0.0.1", 0, inbox, styles=model.style.styles_,
                        state=status.snapshot, log=lambda line: None)
    eng.attach_control(inbox)
    blocks = (y[i:i + 512] for i in range(0, len(y), 512))
    rec, every = Record(), Record()
    every.every_frame = True  # a recorder: every frame, also those the player skipped
    src = EngineSource(eng, blocks)
    src.frame(0)
    proc = None
    elsewhere = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    elsewhere.bind(("127.0.0.1", 0))
    srv.start()
    try:
        if flood_rate:
            port = srv.address[1] if at_us else elsewhere.getsockname()[1]
            proc = subprocess.Popen([sys.executable, "-c", FLOOD, str(port), str(flood_rate),
                                     str(seconds)], stdout=subprocess.PIPE, text=True)
        st = Player(src, [status, rec, every], WallClock(0.0)).run(
            max_frames=int(seconds * 60))
    finally:
        sent = proc.communicate(30)[0].split() if proc is not None else ["0", "0"]
        srv.stop()
        eng.close()
        elsewhere.close()
    late = np.array([w - f.wall_time for f, w in rec.got])
    beat_late = np.array([w - f.wall_time for f, w in rec.got if f.beat_start is not None])
    rec.every = every.got
    return st, rec, late, beat_late, srv.counts, int(sent[0]), inbox


def _same_timing(a, b, what):
    """Run ``b`` sent as many frames, dropped no more, and was as punctual as run ``a``."""
    st0, _, late0, beat0 = a[:4]
    st1, _, late1, beat1 = b[:4]
    n = st0.sent + st0.dropped
    assert st1.sent >= st0.sent - 6 and st1.dropped <= st0.dropped + 0.02 * n + 6, \
        (what, st0, st1)
    p0, p1 = np.percentile(late0, [50, 99]), np.percentile(late1, [50, 99])
    assert p1[0] < p0[0] + 0.002 and p1[1] < p0[1] + 0.008, (what, p0, p1)
    assert len(beat1) >= 15 and np.percentile(beat1, 95) < np.percentile(beat0, 95) + 0.008, \
        what


def test_a_flood_of_10000_messages_a_second_leaves_frame_rate_and_beat_timing_unchanged(
        model):
    from livedance.audio.synth import make_tune
    from livedance.live.engine import SR

    y = make_tune(bpm=126, meter=4, bars=7, sr=SR, seed=8).y
    base = _play_live(model, y, 10.0)
    aside = _play_live(model, y, 10.0, flood_rate=10000, at_us=False)
    flood = _play_live(model, y, 10.0, flood_rate=10000)
    _, rec1, _, _, counts, n_sent, inbox = flood
    # the flood reached the server: ~100,000 datagrams sent; at most 1000/s were parsed, the
    # rest dropped (by the server, or unread by the kernel), and none changed anything
    assert n_sent > 90000
    parsed = counts.received - counts.flood
    assert 1000 < parsed <= 1000 * 11 + 250 and counts.flood > 0
    assert counts.accepted <= parsed // 5 + 10  # the idempotent variation and ping
    assert counts.pings > 0 and inbox.overflow == 0
    # the dance itself is the same: the same frames, the same beats
    a = {f.index: f for f, _ in base[1].every}
    same = [np.array_equal(f.angles, a[f.index].angles) and f.beat == a[f.index].beat
            for f, _ in rec1.every if f.index in a]
    assert len(same) > 500 and all(same)
    # timing: only where the player keeps up without the flood and with the same flood aimed
    # at a socket nobody reads (the flooding process and the kernel cost the machine as much)
    busy = [(name, r[0]) for name, r in (("no flood", base), ("the flood aimed elsewhere", aside))
            if r[0].dropped > 0.1 * (r[0].sent + r[0].dropped)]
    if busy:
        pytest.skip("the machine is too busy for a timing comparison: " + "; ".join(
            f"with {name} the player dropped {s.dropped} of {s.sent + s.dropped} frames"
            for name, s in busy))
    _same_timing(aside, flood, "flood at the control port vs the same flood elsewhere")
    _same_timing(base, flood, "flood vs no flood")
