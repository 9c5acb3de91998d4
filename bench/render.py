"""Avatar rendering and video-export speed, against baselines measured in the same run.

    python bench/render.py [--frames 240] [--no-window]

Prints, for 1280x720 (and 960x540):

* baselines: a bare ``glClear`` + read-back loop (the floor of any GL renderer here) and a
  cv2 stick figure of the same skeleton (lines + circles on a numpy image);
* headless mannequin rendering (EGL) in frames/s for each anti-aliasing setting, and its ratio
  to the baselines;
* video export (render + H.264 + AAC, muxed) as multiples of real time at 60 fps, next to the
  same export of the cv2 stick figure;
* window mode (pygame under the current DISPLAY, or an Xvfb started here) in frames/s.

CPU milliseconds per frame are printed too: the machine is shared, wall-clock rates move with
the load (printed), CPU time much less.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from livedance.sinks import render as avatar  # noqa: E402
from livedance.sinks import testfigure as tf  # noqa: E402
from livedance.sinks.video import write_video  # noqa: E402

FPS = 60.0


def timed(fn, n):
    """(wall s, cpu s) of ``n`` calls after one warm-up call."""
    fn(0)
    w, c = time.perf_counter(), time.process_time()
    for i in range(n):
        fn(i)
    return time.perf_counter() - w, time.process_time() - c


def gl_baseline(size, n):
    import moderngl

    ctx = moderngl.create_standalone_context(backend="egl")
    fbo = ctx.simple_framebuffer(size)
    buf = np.empty((size[1], size[0], 3), np.uint8)
    fbo.use()

    def step(i):
        fbo.clear(0.3, 0.4, 0.5 + 0.001 * (i % 100))
        fbo.read_into(buf, components=3)

    r = timed(step, n)
    ctx.release()
    return r


class StickFigure:
    """cv2 line drawing of the skeleton through the renderer's camera (the naive display)."""

    def __init__(self, size, cam_renderer):
        self.size, self.r = size, cam_renderer
        self.img = np.empty((size[1], size[0], 3), np.uint8)

    def __call__(self, P):
        import cv2

        self.img[:] = (200, 200, 205)
        px = self.r.project(P).astype(np.int32)
        for j, p in enumerate(tf.PARENTS):
            if p >= 0:
                cv2.line(self.img, tuple(px[p]), tuple(px[j]), (40, 70, 160), 6, cv2.LINE_AA)
        for q in px:
            cv2.circle(self.img, tuple(q), 6, (230, 200, 170), -1, cv2.LINE_AA)
        return self.img


def window_fps(size, n):
    """Frames/s of AvatarWindow (vsync off) in a subprocess; None (and why) if no display."""
    env = dict(os.environ, PYTHONPATH=str(ROOT), PYGAME_HIDE_SUPPORT_PROMPT="1")
    xvfb = None
    if not env.get("DISPLAY"):
        if shutil.which("Xvfb") is None:
            return None, "no DISPLAY and no Xvfb"
        num = next(k for k in range(150, 200) if not Path(f"/tmp/.X11-unix/X{k}").exists())
        xvfb = subprocess.Popen(["Xvfb", f":{num}", "-screen", "0", f"{size[0]}x{size[1]}x24",
                                 "-nolisten", "tcp"], stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)
        env["DISPLAY"] = f":{num}"
        for _ in range(50):
            if Path(f"/tmp/.X11-unix/X{num}").exists():
                break
            time.sleep(0.1)
    code = f"""
import json, time
from livedance.sinks import render as avatar, testfigure as tf
P = tf.poses(60, {FPS})
win = avatar.AvatarWindow(tf.PARENTS, tf.NAMES, size={tuple(size)})
win.show(P[0])
w, c = time.perf_counter(), time.process_time()
for i in range({n}):
    win.poll()
    win.show(P[i % 60], dt=1 / {FPS})
win.ctx.finish()
print(json.dumps([time.perf_counter() - w, time.process_time() - c]))
win.close()
"""
    try:
        res = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                             text=True, timeout=600)
    finally:
        if xvfb is not None:
            xvfb.terminate()
            xvfb.wait(10)
    if res.returncode != 0:
        return None, res.stderr.strip().splitlines()[-1] if res.stderr.strip() else "failed"
    wall, cpu = json.loads(res.stdout.strip().splitlines()[-1])
    return (wall, cpu), ("DISPLAY " + env["DISPLAY"] + (" (Xvfb)" if xvfb else ""))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frames", type=int, default=240, help="frames per measurement (240)")
    ap.add_argument("--no-window", action="store_true", help="skip the window measurement")
    args = ap.parse_args(argv)
    n = args.frames
    P = tf.poses(n + 1, FPS)
    print(f"load average at start: {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs")
    sr = 44100
    song = (0.2 * np.sin(2 * np.pi * 220 * np.arange(int(sr * (n / FPS + 1))) / sr)).astype(
        np.float32)

    def line(label, wall, cpu, base=None):
        fps = n / wall
        s = f"  {label:<44s} {fps:7.1f} fps   cpu {1000 * cpu / n:6.1f} ms/frame"
        if base is not None:
            s += f"   = {fps / base:5.2f}x"
        print(s, flush=True)
        return fps

    for size in ((1280, 720), (960, 540)):
        print(f"\n== {size[0]}x{size[1]}, {n} frames of the 22-joint test dancer ==")
        print("headless rendering (EGL, Mesa llvmpipe):")
        gw, gc = gl_baseline(size, n)
        f_gl = line("baseline: glClear + read-back", gw, gc)
        cam = avatar.AvatarRenderer(tf.PARENTS, tf.NAMES, size=size)
        cam.render(P[0])
        stick = StickFigure(size, cam)
        sw, sc = timed(lambda i, stick=stick: stick(P[i]), n)
        f_cv = line("baseline: cv2 stick figure", sw, sc)
        cam.release()
        results = {}
        for label, style in (("mannequin, edge AA (default)", avatar.AvatarStyle()),
                             ("mannequin, 4x MSAA figure box", avatar.AvatarStyle(aa="msaa")),
                             ("mannequin, no anti-aliasing", avatar.AvatarStyle(aa="none"))):
            r = avatar.AvatarRenderer(tf.PARENTS, tf.NAMES, size=size, style=style)
            w, c = timed(lambda i, r=r: r.render(P[i], caption=f"beat {i // 30}", dt=1 / FPS), n)
            results[label] = line(label, w, c, base=f_gl)
            r.release()
        f_def = results["mannequin, edge AA (default)"]
        print(f"  ratios: mannequin/glClear {f_def / f_gl:.2f}, mannequin/cv2 stick "
              f"{f_def / f_cv:.2f}, 60 fps target: {f_def / FPS:.2f}x")

        print("video export (render + libx264 superfast crf 20 + AAC), x real time at 60 fps:")
        with tempfile.TemporaryDirectory() as td:
            cam = avatar.AvatarRenderer(tf.PARENTS, tf.NAMES, size=size)
            cam.render(P[0])
            stick = StickFigure(size, cam)
            w0, c0 = time.perf_counter(), time.process_time()
            write_video(Path(td) / "stick.mp4", (stick(P[i]) for i in range(n)), FPS,
                        audio=song, audio_rate=sr)
            ws, cs = time.perf_counter() - w0, time.process_time() - c0
            cam.release()
            rt_stick = (n / FPS) / ws
            print(f"  {'baseline: cv2 stick figure export':<44s} {rt_stick:6.2f}x real time"
                  f"   cpu {1000 * cs / n:6.1f} ms/frame")
            for label, style, preset in (
                    ("mannequin export, edge AA (default)", avatar.AvatarStyle(), "superfast"),
                    ("mannequin export, edge AA, x264 ultrafast", avatar.AvatarStyle(),
                     "ultrafast"),
                    ("mannequin export, 4x MSAA", avatar.AvatarStyle(aa="msaa"), "superfast")):
                r = avatar.AvatarRenderer(tf.PARENTS, tf.NAMES, size=size, style=style)
                r.render(P[0])
                w0, c0 = time.perf_counter(), time.process_time()
                write_video(Path(td) / "m.mp4", r.render_sequence(P[:n], FPS), FPS,
                            audio=song, audio_rate=sr, force=True, preset=preset)
                wm, cm = time.perf_counter() - w0, time.process_time() - c0
                r.release()
                rt = (n / FPS) / wm
                print(f"  {label:<44s} {rt:6.2f}x real time   cpu {1000 * cm / n:6.1f} "
                      f"ms/frame   = {rt / rt_stick:.2f}x the stick-figure export")

        if not args.no_window and size == (1280, 720):
            res, where = window_fps(size, n)
            if res is None:
                print(f"window mode: skipped ({where})")
            else:
                print(f"window mode ({where}, vsync off):")
                line("AvatarWindow (edge AA) + fps counter", res[0], res[1], base=f_gl)
    print(f"\nload average at end: {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
