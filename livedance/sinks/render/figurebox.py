"""The figure's anti-aliasing box (``AvatarStyle.aa`` ``"msaa"`` / ``"ssaa"``).

The figure is drawn multi-sampled (or at twice the resolution) into a buffer the size of its
bounding box on screen, resolved and blended over the scene (premultiplied alpha):
anti-aliased silhouettes at a fraction of full-screen MSAA's cost on a software rasteriser.
"""

from __future__ import annotations

import math

import moderngl  # light (a few ms): imported by the render sinks only, not by the CLI's --help
import numpy as np

from livedance.sinks.render.glmath import gl_bytes

__all__ = ["FigureBox"]


class FigureBox:
    """Targets, box and drawing of the figure's anti-aliased box.

    Parameters
    ----------
    ctx : moderngl.Context
    size : tuple of int
        ``(width, height)`` of the frame (pixels).
    samples : int
        Samples per pixel of the MSAA buffer (4 with ``ssaa``).
    ssaa : bool
        Super-sample (2x2) instead of multi-sampling.
    """

    def __init__(self, ctx, size: tuple[int, int], samples: int, ssaa: bool):
        self.ctx, self.size, self.samples, self.ssaa = ctx, size, samples, ssaa
        self.cap = (0, 0)  # size of the current buffers (pixels)
        self._fig: tuple | None = None
        self._objs: list = []

    def box(self, inst: np.ndarray, vp: np.ndarray,
            fov: float) -> tuple[int, int, int, int] | None:
        """Pixel box ``(x0, y0, x1, y1)`` (GL rows, bottom-up, clipped) around the primitives
        ``inst`` ``(n, 21)`` seen through ``vp`` ``(4, 4)`` with vertical field of view ``fov``
        (degrees), or ``None`` when part of it is behind the camera (then it is drawn without
        the box)."""
        pts = np.vstack([inst[:, 0:3], inst[:, 3:6]]).astype(np.float64)
        rad = np.concatenate([inst[:, 6:12].max(1), inst[:, 6:12].max(1)])
        X = np.c_[pts, np.ones(len(pts))] @ vp.T
        if np.any(X[:, 3] <= 1e-3):
            return None
        w, h = self.size
        ndc = X[:, :2] / X[:, 3:4]
        f = h / (2.0 * math.tan(math.radians(fov) / 2))
        r_px = rad * f / X[:, 3] + 3.0
        px = (ndc[:, 0] + 1) * 0.5 * w
        py = (ndc[:, 1] + 1) * 0.5 * h
        x0 = int(max(0, math.floor((px - r_px).min())))
        x1 = int(min(w, math.ceil((px + r_px).max())))
        y0 = int(max(0, math.floor((py - r_px).min())))
        y1 = int(min(h, math.ceil((py + r_px).max())))
        return x0, y0, max(x0, x1), max(y0, y1)

    def target(self, bw: int, bh: int):
        """Render fbo, resolve fbo and texture for a figure box of ``bw`` × ``bh`` pixels.

        MSAA: a multisampled fbo resolved into a texture of the box size.  SSAA: a texture of
        twice the box size in each direction, averaged 2x2 by one bilinear fetch per pixel when
        it is blended over the scene.  The buffers grow in steps of 64 pixels and are kept.
        """
        cw, ch = self.cap
        if bw > cw or bh > ch:
            for o in self._objs:
                o.release()
            cw = min(self.size[0], max(cw, (bw + 63) // 64 * 64))
            ch = min(self.size[1], max(ch, (bh + 63) // 64 * 64))
            ctx = self.ctx
            if self.ssaa:
                tex = ctx.texture((2 * cw, 2 * ch), 4)
                tex.filter = (moderngl.LINEAR, moderngl.LINEAR)
                db = ctx.depth_renderbuffer((2 * cw, 2 * ch))
                fb = ctx.framebuffer(color_attachments=[tex], depth_attachment=db)
                self._fig = (fb, fb, tex)
                self._objs = [fb, db, tex]
            else:
                rb = ctx.renderbuffer((cw, ch), 4, samples=self.samples)
                db = ctx.depth_renderbuffer((cw, ch), samples=self.samples)
                ms = ctx.framebuffer(color_attachments=[rb], depth_attachment=db)
                tex = ctx.texture((cw, ch), 4)
                tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
                res = ctx.framebuffer(color_attachments=[tex])
                self._fig = (ms, res, tex)
                self._objs = [ms, res, tex, rb, db]
            self.cap = (cw, ch)
        return self._fig

    def draw(self, target, n: int, vp: np.ndarray, box: tuple[int, int, int, int], flip: bool,
             flipv: float, prog_mesh, vao_mesh, prog_ov, vao_ov) -> None:
        """Draw ``n`` primitives (``vao_mesh`` with ``prog_mesh``, view-projection ``vp``)
        into a target the size of the pixel ``box``, then blend it over ``target`` with the
        overlay quad (``vao_ov``, ``prog_ov``); ``flip`` / ``flipv``: rows top-down."""
        ctx, pm = self.ctx, prog_mesh
        w, h = self.size
        x0, y0, x1, y1 = box
        bw, bh = x1 - x0, y1 - y0
        ms, res, tex = self.target(bw, bh)
        cw, ch = self.cap
        k = 2 if self.ssaa else 1
        # clip-space map of the box (unflipped pixel rows, bottom-up) onto the small
        # target; the shader's flip comes after it, so the small image is flipped like
        # the main one
        sx, sy = w / bw, h / bh
        cx, cy = (x0 + x1) / w - 1.0, (y0 + y1) / h - 1.0
        T = np.array([[sx, 0, 0, -sx * cx], [0, sy, 0, -sy * cy], [0, 0, 1, 0],
                      [0, 0, 0, 1.0]])
        ms.use()
        ctx.viewport = (0, 0, k * bw, k * bh)
        ms.clear(0.0, 0.0, 0.0, 0.0, depth=1.0, viewport=(0, 0, k * bw, k * bh))
        pm["u_vp"].write(gl_bytes(T @ vp))
        pm["u_flip"].value = flipv
        ctx.enable_only(moderngl.DEPTH_TEST | moderngl.CULL_FACE)
        vao_mesh.render(moderngl.TRIANGLES, instances=n)
        if res is not ms:
            ctx.copy_framebuffer(res, ms)
        target.use()
        ctx.viewport = (0, 0, w, h)
        ctx.enable_only(moderngl.BLEND)
        ctx.blend_func = moderngl.ONE, moderngl.ONE_MINUS_SRC_ALPHA
        tex.use(location=3)
        po = prog_ov
        po["u_tex"].value = 3
        po["u_vflip"].value = 1.0 if flip else 0.0
        po["u_uvscale"].value = (bw / cw, bh / ch)
        po["u_rect"].value = (2 * x0 / w - 1, 2 * y0 / h - 1, 2 * x1 / w - 1, 2 * y1 / h - 1)
        po["u_flip"].value = flipv
        vao_ov.render(moderngl.TRIANGLES)

    def release(self) -> None:
        """Free the buffers."""
        for o in self._objs:
            o.release()
        self._objs, self._fig, self.cap = [], None, (0, 0)
