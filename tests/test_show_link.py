"""Ableton Link against a second, real Link peer — both in a private network namespace made
by the test (``unshare -n`` as root, ``unshare -rn`` otherwise; loopback up, a multicast route
on it), so Link's multicast never leaves the machine.  Skipped, with the reason, where the
namespace cannot be made; never run on the host's network."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
NETNS_SETUP = "ip link set lo up && ip route add 224.0.0.0/4 dev lo"

#: a second Link peer: samples (wall time, tempo, beat, phase at quantum 4, peers) every
#: 10 ms until the file argv[2] exists (90 s at most); with LEAD_BPM set it leads the session
#: at that tempo
PEER = textwrap.dedent("""
    import json, os, sys, time
    import link
    out, stop = sys.argv[1], sys.argv[2]
    lead = float(os.environ.get("LEAD_BPM", "0"))
    L = link.Link(lead or 97.0)
    L.enabled = True
    clk = L.clock()
    rows = []
    t_end = time.time() + 90.0
    while time.time() < t_end and not os.path.exists(stop):
        st = L.captureAppSessionState()
        if lead and abs(st.tempo() - lead) > 1e-6:
            st.setTempo(lead, clk.micros())
            L.commitAppSessionState(st)
        a = time.time(); m = clk.micros(); b = time.time()
        rows.append([0.5 * (a + b), st.tempo(), st.beatAtTime(m, 4.0),
                     st.phaseAtTime(m, 4.0), L.numPeers()])
        time.sleep(0.01)
    json.dump(rows, open(out, "w"))
""")


def _netns() -> list[str]:
    """The command prefix that runs ``sh -c`` in a fresh private network namespace, or skip."""
    base = ["unshare", "-n"] if os.geteuid() == 0 else ["unshare", "-rn"]
    try:
        r = subprocess.run([*base, "sh", "-c", NETNS_SETUP], capture_output=True, text=True,
                           timeout=20)
    except (FileNotFoundError, subprocess.TimeoutExpired) as exc:
        pytest.skip(f"cannot make a private network namespace: {exc}")
    if r.returncode != 0:
        pytest.skip("cannot make a private network namespace for the Link peers "
                    f"({' '.join(base)}: {r.stderr.strip() or r.returncode})")
    return base


def _in_netns(script: str, tmp_path: Path, timeout: float = 120) -> subprocess.CompletedProcess:
    """Run the shell ``script`` (after the namespace set-up) in a private network namespace."""
    base = _netns()
    env = dict(os.environ, PYTHONPATH=str(ROOT), OPENBLAS_NUM_THREADS="1")
    return subprocess.run([*base, "sh", "-c", f"{NETNS_SETUP} && {script}"], cwd=ROOT,
                          env=env, capture_output=True, text=True, timeout=timeout)


DRIVER = textwrap.dedent("""
    import json, sys, time
    sys.path.insert(0, "tests")
    import numpy as np
    from _show import GridSource, Record
    from livedance.sinks.link import LinkSink
    from livedance.sinks.player import Player, WallClock
    time.sleep(1.0)  # the peer is up
    # 120 BPM, sped up to 132 BPM over 8 beats, then held; 9 s
    iv = np.concatenate([np.full(8, 0.5), np.linspace(0.5, 60 / 132, 8), np.full(16, 60 / 132)])
    times = 0.4 + np.concatenate([[0.0], np.cumsum(iv)])
    src = GridSource(times, 9.0)
    rec, ls = Record(), LinkSink()
    Player(src, [ls, rec], WallClock(0.0)).run()
    rows = [[f.wall_time, f.beat, f.bar_phase, f.bpm, f.meter] for f, _ in rec.got if f.has_beat]
    json.dump({"frames": rows, "peers": ls.peers, "corr": ls.corrections,
               "lim": [x if x < 1e9 else None for x in ls.limits], "relocks": ls.relocks},
              open(sys.argv[1], "w"))
""")


def test_a_second_link_peer_sees_livedance_tempo_and_bar_phase(tmp_path):
    (tmp_path / "peer.py").write_text(PEER)
    (tmp_path / "drive.py").write_text(DRIVER)
    stop = tmp_path / "stop"
    r = _in_netns(f"{sys.executable} {tmp_path / 'peer.py'} {tmp_path / 'b.json'} {stop} & "
                  f"{sys.executable} {tmp_path / 'drive.py'} {tmp_path / 'a.json'}; "
                  f"touch {stop}; wait", tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    a = json.loads((tmp_path / "a.json").read_text())
    b = np.array(json.loads((tmp_path / "b.json").read_text()))
    assert a["peers"] == 1  # livedance saw the other peer (to its last frame)
    fr = np.array(a["frames"])
    w, beat, bpm = fr[:, 0], fr[:, 1], fr[:, 3]
    # the peer's samples while livedance leads (after its first half second)
    m = (b[:, 0] > w[0] + 0.5) & (b[:, 0] < w[-1]) & (b[:, 4] >= 1)
    assert m.sum() > 300
    ws, tempo, phase = b[m, 0], b[m, 1], b[m, 3]
    want_phase = np.interp(ws, w, beat) % 4.0  # beat 0 is a downbeat: bar position = beat mod 4
    want_bpm = np.interp(ws, w, bpm)
    err = (phase - want_phase + 2.0) % 4.0 - 2.0  # beats
    err_ms = err * 60.0 / want_bpm * 1000.0
    # the peer's bar phase is livedance's within a few ms, its tempo livedance's tempo
    assert np.median(np.abs(err_ms)) < 3.0 and np.percentile(np.abs(err_ms), 95) < 10.0, \
        np.percentile(np.abs(err_ms), [50, 95, 100])
    assert np.percentile(np.abs(tempo - want_bpm), 95) < 0.5
    assert tempo.min() < 121 and tempo.max() > 131  # it followed the speed-up
    # the pull on the timeline never exceeded the dance clock's own correction + 0.001 beat,
    # but where it was placed at once: the first frame, and when the peers met (the
    # session's timeline, older, replaced livedance's)
    corr = np.abs(np.array(a["corr"][1:]))
    lim = np.array([np.inf if x is None else x for x in a["lim"][1:]])
    own = np.abs(np.diff(beat) - bpm[:-1] / 60.0 * (1 / 60.0))
    held = np.isfinite(lim)
    assert a["relocks"] <= 2 and np.sum(~held) == a["relocks"]
    assert np.all(corr[held] <= np.maximum(own[: len(corr)][held], 1e-3) + 1e-9)


def test_link_follow_dances_on_the_session_leaders_tempo_and_beats(tmp_path, shipped):

    from livedance.audio.io import write_audio
    from livedance.audio.synth import make_tune

    t = make_tune(bpm=120, meter=4, bars=9, sr=22050, seed=6)
    write_audio(tmp_path / "t.wav", t.y, t.sr)
    (tmp_path / "peer.py").write_text(PEER)
    ev = tmp_path / "ev.jsonl"
    stop = tmp_path / "stop"
    r = _in_netns(f"LEAD_BPM=126 {sys.executable} {tmp_path / 'peer.py'} {tmp_path / 'b.json'} "
                  f"{stop} & sleep 1; {sys.executable} -m livedance live {tmp_path / 't.wav'} "
                  f"--no-audio --style C --link-follow --quiet --events {ev} --duration 15; "
                  f"touch {stop}; wait", tmp_path, timeout=180)
    assert r.returncode == 0, r.stderr[-3000:]
    b = np.array(json.loads((tmp_path / "b.json").read_text()))
    beats = [json.loads(x) for x in ev.read_text().splitlines()]
    beats = [e for e in beats if e["event"] == "beat"]
    assert len(beats) > 15
    bpm = np.array([e["bpm"] for e in beats])
    # the dancer's tempo is the leader's 126 BPM, not the music's 120
    assert abs(np.median(bpm[5:]) - 126.0) < 0.5, bpm
    # and its beats fall on the leader's beats (its beat position there is a whole number)
    heard = np.array([e["heard_at"] for e in beats[5:]])
    lead_beat = np.interp(heard, b[:, 0], b[:, 2])
    off = lead_beat - np.round(lead_beat)
    assert np.median(np.abs(off)) < 0.05, off
    # the bar lines too: livedance's downbeats are the leader's phase 0 (quantum 4)
    bib = np.array([e["beat_in_bar"] for e in beats[5:]])
    assert np.all(np.round(lead_beat[bib == 1]) % 4 == 0)
