"""The mannequin in an interactive pygame/OpenGL window (needs a display; ``xvfb-run`` or
``SDL_VIDEODRIVER=dummy`` work)."""

from __future__ import annotations

import os
import time
from pathlib import Path

import moderngl  # light (a few ms): imported by the render sinks only, not by the CLI's --help
import numpy as np

from livedance.errors import LivedanceError
from livedance.sinks.render.images import write_png
from livedance.sinks.render.renderer import AvatarRenderer

__all__ = ["AvatarWindow"]


class AvatarWindow:
    """An interactive pygame/OpenGL window showing the mannequin.

    Mouse: left-drag orbit, right- or middle-drag (or shift+left) pan, wheel zoom.
    Keys: arrows orbit, +/- zoom, W/A/S/D pan, F toggles following, R resets the view,
    C or F12 writes ``capture-NNNN.png`` into ``capture_dir``, Space pauses, Esc/Q quits.
    An fps counter is shown in the top-right corner and in the window title.

    Parameters
    ----------
    parents, names :
        The skeleton, as :class:`~livedance.sinks.render.renderer.AvatarRenderer`'s.
    size : tuple of int
        ``(width, height)`` in pixels.
    title : str
    capture_dir : path
        Where captures are written.
    vsync : bool
        Wait for the display's refresh.
    **kw
        Further :class:`~livedance.sinks.render.renderer.AvatarRenderer` arguments.
    """

    def __init__(self, parents, names=None, size=(1280, 720), title="livedance",
                 capture_dir: str | os.PathLike = ".", vsync: bool = False, **kw):
        os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
        # pygame is imported here, when a window opens, not at the top: it is heavy (~0.2 s,
        # and it initialises SDL), and rendering to files must not need a display library
        import pygame

        self.pg = pygame
        try:
            pygame.display.init()
            pygame.display.gl_set_attribute(pygame.GL_CONTEXT_MAJOR_VERSION, 3)
            pygame.display.gl_set_attribute(pygame.GL_CONTEXT_MINOR_VERSION, 3)
            pygame.display.gl_set_attribute(pygame.GL_CONTEXT_PROFILE_MASK,
                                            pygame.GL_CONTEXT_PROFILE_CORE)
            pygame.display.gl_set_attribute(pygame.GL_DEPTH_SIZE, 24)
            flags = pygame.OPENGL | pygame.DOUBLEBUF
            pygame.display.set_mode(size, flags, vsync=1 if vsync else 0)
            ctx = moderngl.create_context()
        except Exception as exc:  # noqa: BLE001 - one line for the user
            raise LivedanceError(f"cannot open an OpenGL window ({exc}); is a display available "
                                 "(DISPLAY / xvfb-run)?") from exc
        pygame.display.set_caption(title)
        self.title = title
        self.renderer = AvatarRenderer(parents, names, size=size, ctx=ctx, **kw)
        self.ctx = ctx
        self.capture_dir = Path(capture_dir)
        self.paused = False
        self.running = True
        self.fps = 0.0
        self._times: list[float] = []
        self._n_capt = 0
        self._drag: int | None = None
        self._fps_text = ""
        self._fps_shown_at = 0.0
        self.captured: list[Path] = []
        self.shown = 0

    # -- drawing -----------------------------------------------------------------------------

    def show(self, positions, caption: str | None = None, dt: float | None = None) -> None:
        """Draw one pose off-screen, add the fps counter, copy it to the window and flip."""
        r = self.renderer
        r.draw(positions, caption, dt=dt, flip=False)
        now = time.perf_counter()
        self._times.append(now)
        self._times = [t for t in self._times if now - t < 1.0]
        if len(self._times) > 1:
            self.fps = (len(self._times) - 1) / (self._times[-1] - self._times[0])
        if now - self._fps_shown_at > 0.25:
            self._fps_text = f"{self.fps:4.0f} fps"
            self._fps_shown_at = now
        r.main_fbo.use()
        r.draw_overlay(self._fps_text, 1.0, corner="tr")
        self.ctx.copy_framebuffer(self.ctx.screen, r.main_fbo)
        self.pg.display.flip()
        self.shown += 1

    def capture(self, path: str | os.PathLike | None = None) -> Path:
        """Write the window's last image (with its fps counter) as a PNG; returns its path
        (default: the next free ``capture-NNNN.png`` in :attr:`capture_dir`)."""
        w, h = self.renderer.size
        buf = self.renderer.main_fbo.read(components=3, alignment=1)
        img = np.frombuffer(buf, dtype=np.uint8).reshape(h, w, 3)[::-1]
        if path is None:
            while True:
                path = self.capture_dir / f"capture-{self._n_capt:04d}.png"
                self._n_capt += 1
                if not Path(path).exists():
                    break
        p = write_png(path, img)
        self.captured.append(p)
        return p

    # -- input -------------------------------------------------------------------------------

    def poll(self) -> bool:
        """Handle pending input events; returns False once the user asked to quit."""
        pg = self.pg
        cam = self.renderer.camera
        s = self.renderer.scale * 1.75
        for ev in pg.event.get():
            if ev.type == pg.QUIT:
                self.running = False
            elif ev.type == pg.KEYDOWN:
                k = ev.key
                if k in (pg.K_ESCAPE, pg.K_q):
                    self.running = False
                elif k in (pg.K_c, pg.K_F12):
                    self.capture()
                elif k == pg.K_SPACE:
                    self.paused = not self.paused
                elif k == pg.K_f:
                    cam.follow = not cam.follow
                elif k == pg.K_r:
                    cam.azimuth, cam.elevation, cam.distance = 18.0, 9.0, 2.1
                    cam.pan = np.zeros(2)
                    cam.follow = True
                elif k == pg.K_LEFT:
                    cam.azimuth -= 10
                elif k == pg.K_RIGHT:
                    cam.azimuth += 10
                elif k == pg.K_UP:
                    cam.elevation = min(85.0, cam.elevation + 5)
                elif k == pg.K_DOWN:
                    cam.elevation = max(-10.0, cam.elevation - 5)
                elif k in (pg.K_PLUS, pg.K_EQUALS, pg.K_KP_PLUS):
                    cam.distance = max(0.4, cam.distance / 1.1)
                elif k in (pg.K_MINUS, pg.K_KP_MINUS):
                    cam.distance = min(20.0, cam.distance * 1.1)
                elif k == pg.K_a:
                    cam.pan = cam.pan + [-0.05 * s, 0]
                elif k == pg.K_d:
                    cam.pan = cam.pan + [0.05 * s, 0]
                elif k == pg.K_w:
                    cam.pan = cam.pan + [0, 0.05 * s]
                elif k == pg.K_s:
                    cam.pan = cam.pan + [0, -0.05 * s]
            elif ev.type == pg.MOUSEBUTTONDOWN and ev.button in (1, 2, 3):
                shift = pg.key.get_mods() & pg.KMOD_SHIFT
                self._drag = 3 if (ev.button in (2, 3) or shift) else 1
            elif ev.type == pg.MOUSEBUTTONUP:
                self._drag = None
            elif ev.type == pg.MOUSEMOTION and self._drag is not None:
                dx, dy = ev.rel
                if self._drag == 1:
                    cam.azimuth -= dx * 0.4
                    cam.elevation = float(np.clip(cam.elevation + dy * 0.3, -10, 85))
                else:
                    k = cam.distance * s / self.renderer.size[1]
                    cam.pan = cam.pan + [-dx * k, dy * k]
            elif ev.type == pg.MOUSEWHEEL:
                cam.distance = float(np.clip(cam.distance * (0.9 ** ev.y), 0.4, 20.0))
        return self.running

    def run(self, poses, fps: float = 60.0, captions=None, loop: bool = True,
            max_frames: int | None = None) -> None:
        """Play ``poses`` (``(T, J, 3)`` array, or a function ``t_seconds -> (J, 3)``) in real
        time until the user quits (or ``max_frames`` frames have been shown).

        ``captions``: list aligned with the frames or a function of the frame index.
        """
        pg = self.pg
        arr = None if callable(poses) else np.asarray(poses, dtype=np.float64)
        if arr is not None and (arr.ndim != 3 or len(arr) == 0):
            raise LivedanceError(f"poses must be (T, J, 3), got shape {arr.shape}")
        t0 = time.perf_counter()
        t_play = 0.0
        last = t0
        shown = 0
        while self.poll():
            now = time.perf_counter()
            if not self.paused:
                t_play += now - last
            dt = now - last
            last = now
            i = int(t_play * fps)
            if arr is not None:
                if i >= len(arr):
                    if not loop:
                        break
                    i %= len(arr)
                P = arr[i]
            else:
                P = poses(t_play)
            cap = captions(i) if callable(captions) else (
                captions[i] if captions is not None and i < len(captions) else None)
            self.show(P, cap, dt=dt)
            pg.display.set_caption(f"{self.title} — {self.fps:.0f} fps")
            shown += 1
            if max_frames is not None and shown >= max_frames:
                break

    def close(self) -> None:
        """Free the renderer and close the window."""
        self.renderer.release()
        self.pg.display.quit()

    def __enter__(self) -> AvatarWindow:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
