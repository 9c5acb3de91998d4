"""``livedance capture track / review`` end to end on a tiny take, its one-line errors, and the
label click window."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import warnings

import numpy as np
import pytest
from _capture_scene import COLOURS, labels_for, render, ring_rig, trajectories

from livedance.capture.calib import write_calibration
from livedance.capture.io import read_report_csv
from livedance.capture.labels import labels_document, read_labels, write_labels
from livedance.capture.tracker import TRACKED
from livedance.capture.video import write_bgr_video
from livedance.cli import main
from livedance.data.c3d import ZUP_TO_YUP, read_c3d

NAMES = ["knee", "wrist", "head"]
COLS = [COLOURS["red"], COLOURS["green"], COLOURS["blue"]]
T = 30


@pytest.fixture(scope="module")
def take(tmp_path_factory):
    d = tmp_path_factory.mktemp("take")
    calib = ring_rig(3)
    X = trajectories(T, 3, seed=4)
    frames = [render(calib, X[k], COLS, noise=2.0, rng=np.random.default_rng(k))
              for k in range(T)]
    vids = []
    for v in range(3):
        p = d / f"cam{v}.mp4"
        write_bgr_video(p, [f[v] for f in frames], fps=30)
        vids.append(str(p))
    write_calibration(d / "cams.yaml", calib)
    write_labels(d / "labels.json", labels_for(calib, X[0], NAMES))
    (d / "map.json").write_text(json.dumps({"knee": "LKNE", "wrist": "LWRA", "head": "HEAD"}))
    return {"dir": d, "videos": vids, "calib": calib, "X": X, "frames": frames}


def _run(*args):
    env = dict(os.environ, LIVEDANCE_DEBUG="0")
    return subprocess.run([sys.executable, "-m", "livedance", *map(str, args)],
                          capture_output=True, text=True, env=env, timeout=300)


def test_capture_track_writes_a_c3d_the_corpus_reader_reads_and_a_report(take, tmp_path):
    d = take["dir"]
    out = tmp_path / "take.c3d"
    args = ["capture", "track", *take["videos"], "--calib", d / "cams.yaml", "--labels",
            d / "labels.json", "-o", out, "--csv", "--markers", d / "map.json"]
    r = _run(*args)
    assert r.returncode == 0, r.stderr
    assert "100.0 % of marker-frames tracked" in r.stdout
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = read_c3d(out)
    assert m.labels == ["LKNE", "LWRA", "HEAD"] and m.fps == 30 and m.n_frames == T
    truth = take["X"] @ ZUP_TO_YUP.T                 # the calibration's world is Z up
    err = np.linalg.norm(m.xyz - truth, axis=-1)
    assert np.sqrt(np.mean(err ** 2)) < 0.008
    rep = read_report_csv(tmp_path / "take.report.csv")
    assert rep["names"] == ["LKNE", "LWRA", "HEAD"]
    assert (rep["state"] == TRACKED).all() and (rep["n_views"] >= 2).all()
    assert np.nanmax(rep["residual_px"]) < 3.0
    assert np.allclose(rep["xyz"], take["X"], atol=0.03)
    assert "flagged" in r.stdout and not rep["flagged"].any()
    rows = (tmp_path / "take.csv").read_text().splitlines()
    assert rows[0].startswith("frame,time_s,LKNE_x") and len(rows) == T + 1
    r = _run(*args)
    assert r.returncode == 2 and "already exists" in r.stderr
    assert len([ln for ln in r.stderr.splitlines() if ln.strip()]) == 1


def test_capture_review_writes_the_overlays_of_every_view(take, tmp_path):
    from livedance.sinks.video import probe_video

    d = take["dir"]
    out = tmp_path / "review.mp4"
    code = main(["capture", "review", *take["videos"], "--calib", str(d / "cams.yaml"),
                 "--labels", str(d / "labels.json"), "-o", str(out)])
    assert code == 0
    info = probe_video(out, decode_audio=False)
    assert info.n_frames == T and (info.width, info.height) == (640, 480)
    from livedance.capture.labels import read_labels as rl
    from livedance.capture.review import review_frame, tile
    from livedance.capture.tracker import MarkerTracker
    from livedance.capture.video import read_frames

    decoded = next(read_frames(out))
    raw = [next(read_frames(p)) for p in take["videos"]]
    fr = MarkerTracker(take["calib"], rl(d / "labels.json"), 30.0,
                       keep_masks=True).process_online(raw)
    drawn = review_frame(raw, fr, take["calib"], NAMES).astype(float)
    plain = tile(raw).astype(float)
    ink = np.abs(drawn - plain).max(axis=2) > 40                  # the overlay's pixels
    assert ink.sum() > 200
    err_drawn = np.abs(decoded - drawn)[ink].mean()
    err_plain = np.abs(decoded - plain)[ink].mean()
    assert err_drawn < 0.5 * err_plain                            # the video shows the overlay


def _one_line_error(capsys, code, *needles):
    err = capsys.readouterr().err
    assert code == 2, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    for n in needles:
        assert n in lines[0], (n, lines[0])


def _bad_take(take, tmp_path, kind):
    """(videos, calibration path, labels path, needles) for one kind of bad input."""
    d = take["dir"]
    vids, cal, lab = list(take["videos"]), d / "cams.yaml", d / "labels.json"
    frames = take["frames"]
    if kind == "length":
        p = tmp_path / "short.mp4"
        write_bgr_video(p, [f[2] for f in frames[:T - 5]], fps=30)
        vids[2] = str(p)
        return vids, cal, lab, ["short.mp4", "frames", "same length"]
    if kind == "rate":
        p = tmp_path / "slow.mp4"
        write_bgr_video(p, [f[1] for f in frames], fps=25)
        vids[1] = str(p)
        return vids, cal, lab, ["slow.mp4", "25", "same frame rate"]
    if kind == "cameras":
        c = take["calib"]
        c2 = type(c)(c.cameras[:2], c.up)
        cal = write_calibration(tmp_path / "two.yaml", c2)
        return vids, cal, lab, ["two.yaml", "2 camera(s) but 3 video(s)"]
    if kind == "size":
        c = take["calib"]
        cams = [type(x)(x.name, (640, 480), x.K, x.dist, x.R, x.t) for x in c.cameras]
        cal = write_calibration(tmp_path / "big.json", type(c)(cams, c.up))
        return vids, cal, lab, ["big.json", "640x480", "320x240"]
    doc = labels_document(read_labels(lab))
    if kind == "outside":
        doc["frames"][0]["markers"]["wrist"][1] = [400.0, 20.0]
        needles = ["wrist", "outside the 320x240 image"]
    elif kind == "one_view":
        doc["frames"][0]["markers"]["head"] = [None, None, [100.0, 100.0]]
        needles = ["head", "1 view(s)", "at least two"]
    elif kind == "apart":
        doc["frames"][0]["markers"]["knee"][0] = [20.0, 20.0]
        needles = ["knee", "view 0", "does not meet the other views' in 3D"]
    elif kind == "unreadable":
        p = tmp_path / "text.mp4"
        p.write_text("not a video\n" * 100)
        vids[0] = str(p)
        return vids, cal, lab, ["text.mp4", "not a readable video"]
    lab = tmp_path / "labels.json"
    lab.write_text(json.dumps(doc))
    return vids, cal, lab, ["labels.json"] + needles


@pytest.mark.parametrize("kind", ["length", "rate", "cameras", "size", "outside", "one_view",
                                  "apart", "unreadable"])
def test_bad_input_gives_one_line_naming_the_problem_and_exit_2(take, tmp_path, capsys, kind):
    vids, cal, lab, needles = _bad_take(take, tmp_path, kind)
    out = tmp_path / "take.c3d"
    code = main(["capture", "track", *vids, "--calib", str(cal), "--labels", str(lab),
                 "-o", str(out)])
    _one_line_error(capsys, code, *needles)
    assert not out.exists() and not (tmp_path / "take.report.csv").exists()


def test_a_negative_segment_tolerance_is_an_error(take, tmp_path, capsys):
    d = take["dir"]
    out = tmp_path / "take.c3d"
    code = main(["capture", "track", *take["videos"], "--calib", str(d / "cams.yaml"),
                 "--labels", str(d / "labels.json"), "-o", str(out), "--segment-tol", "-1"])
    _one_line_error(capsys, code, "--segment-tol")
    assert not out.exists()


def test_a_marker_never_seen_in_two_views_is_an_error_and_writes_nothing(take, tmp_path, capsys):
    d = take["dir"]
    doc = labels_document(read_labels(d / "labels.json"))
    # the head's clicks moved onto bare background in two views (consistent in 3D, no marker):
    X0 = take["X"][0, 2] + np.array([0.0, 0.0, 0.45])
    uv = [take["calib"][v].project(X0[None])[0].tolist() for v in range(3)]
    doc["frames"][0]["markers"]["head"] = uv
    (tmp_path / "l.json").write_text(json.dumps(doc))
    out = tmp_path / "t.c3d"
    code = main(["capture", "track", *take["videos"], "--calib", str(d / "cams.yaml"),
                 "--labels", str(tmp_path / "l.json"), "-o", str(out), "--threshold", "1.5"])
    if code == 0:  # background learnt as the head's colour is found again: not this test's case
        pytest.fail("a marker labelled on bare background was tracked")
    _one_line_error(capsys, code, "head", "never seen in two views")
    assert not out.exists()


def test_the_label_window_returns_the_clicked_pixels(monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    pygame = pytest.importorskip("pygame")
    from livedance.capture.labels import click_labels

    imgs = [np.full((240, 320, 3), 100, np.uint8) for _ in range(2)]

    def click(x, y, button=1):
        return pygame.event.Event(pygame.MOUSEBUTTONDOWN, button=button, pos=(x, y + 40))

    events = [click(10, 20), click(30, 40),                      # view 1: a, b
              click(50, 60), pygame.event.Event(pygame.KEYDOWN, key=pygame.K_BACKSPACE),
              click(55, 65), click(0, 0, button=3)]              # view 2: a (redone), b hidden
    s = click_labels(imgs, ["a", "b"], frame=3, events=events)
    assert s.frame == 3
    assert np.allclose(s.pixels["a"], [[10, 20], [55, 65]])
    assert np.allclose(s.pixels["b"][0], [30, 40]) and np.isnan(s.pixels["b"][1]).all()
    from livedance.errors import LivedanceError

    with pytest.raises(LivedanceError, match="label window"):
        click_labels(imgs, ["a"], events=[pygame.event.Event(pygame.KEYDOWN,
                                                            key=pygame.K_ESCAPE)])


def test_review_correct_saves_the_clicked_markers_as_a_correction(take, tmp_path, monkeypatch):
    import livedance.cli.capture as capture_cli
    from livedance.capture.labels import LabelSet

    seen = {}

    def fake_click(images, names, frame=0, overlays=None, **kw):
        seen["frame"], seen["n"] = frame, len(overlays)
        px = take["calib"][0].project(take["X"][frame, 1][None])[0]
        pix = {n: np.full((3, 2), np.nan) for n in names}
        pix["wrist"][0] = px
        pix["wrist"][2] = take["calib"][2].project(take["X"][frame, 1][None])[0]
        return LabelSet(frame, pix)

    monkeypatch.setattr(capture_cli, "click_labels", fake_click)
    d = take["dir"]
    out = tmp_path / "fixed.json"
    code = main(["capture", "review", *take["videos"], "--calib", str(d / "cams.yaml"),
                 "--labels", str(d / "labels.json"), "--correct", "12", "--labels-out",
                 str(out)])
    assert code == 0 and seen == {"frame": 12, "n": 3}
    lab = read_labels(out)
    assert [s.frame for s in lab.sets] == [0, 12]
    assert list(lab.corrections[12].pixels) == ["wrist"]          # only the clicked marker
    r = _run("capture", "track", *take["videos"], "--calib", d / "cams.yaml", "--labels", out,
             "-o", tmp_path / "t.c3d")
    assert r.returncode == 0, r.stderr
