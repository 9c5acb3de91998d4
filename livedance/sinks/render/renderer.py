"""The mannequin renderer (moderngl): a skeleton's poses as a shaded figure, to RGB arrays or
a window's screen.

Geometry is one instanced unit-sphere mesh split at its equator: each instance is a tapered
capsule with an elliptical cross-section (bones, joint balls, torso, head, nose; see
:mod:`livedance.sinks.render.body`), so the whole figure is one draw call (plus one for its
shadow pass); the floor is one grid, the sky one strip, the shadow and the contact cues one
quad each.  No per-vertex Python: per frame the CPU computes ``(n_instances, 21)`` floats with
a few matrix products.

Rendering, tuned for a software rasteriser (Mesa llvmpipe): soft key/fill/rim lighting with a
hemispheric ambient and gentle tone mapping; a box-filtered (anti-aliased) checker floor with
fog into a sky gradient; a soft floor shadow of the key light (a low-resolution coverage mask
of the body seen from the light, tent-filtered); a contact glow and darkening under planted
feet; silhouette anti-aliasing (``AvatarStyle.aa``: ``"edge"`` fades the silhouette over
~1.5 px with the figure drawn far to near, ``"msaa"``/``"ssaa"`` multi/super-sample a box around
the figure); a camera that orbits a target following the dancer with exponential smoothing.
There is no self-shadowing on the body.

Headless rendering uses an EGL context (``libegl1``, ``libgl1-mesa-dri`` on Debian/Ubuntu,
:func:`create_headless_context`).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Iterable, Iterator, Sequence
from pathlib import Path

import moderngl  # light (a few ms): imported by the render sinks only, not by the CLI's --help
import numpy as np

from livedance.errors import LivedanceError
from livedance.sinks.render import shaders
from livedance.sinks.render.body import AvatarStyle, BodyLayout, build_layout, linear_rgb
from livedance.sinks.render.figurebox import FigureBox
from livedance.sinks.render.glmath import Camera, capsule_mesh, gl_bytes
from livedance.sinks.render.images import text_image, write_png
from livedance.sinks.render.scene import (
    FootContact,
    key_light_view,
    light_directions,
    view_projection,
)

__all__ = ["AvatarRenderer", "create_headless_context"]


def _set(prog, name: str, value) -> None:
    """Set a uniform if the compiled program kept it."""
    if name in prog:
        prog[name].value = value


def create_headless_context():
    """A standalone OpenGL 3.3+ context through EGL (falls back to the default backend).

    Raises :class:`LivedanceError` naming the missing system packages when neither works.
    """
    errors = []
    for kw in ({"backend": "egl"}, {}):
        try:
            return moderngl.create_standalone_context(require=330, **kw)
        except Exception as exc:  # noqa: BLE001 - report every backend's reason
            errors.append(f"{kw.get('backend', 'default')}: {exc}")
    raise LivedanceError(
        "cannot create an OpenGL context for headless rendering ("
        + "; ".join(errors)
        + "); install the EGL/Mesa drivers, e.g. apt-get install libegl1 libgl1-mesa-dri"
    )


class AvatarRenderer:
    """Render a skeleton's poses as a shaded mannequin to RGB arrays (or a window's screen).

    Parameters
    ----------
    parents : array_like, shape (J,), int
        Parent index of every joint, −1 for the root.
    names : sequence of J str, optional
        Joint names (body-part recognition; see
        :func:`~livedance.sinks.render.body.classify_joints`).
    size : tuple of int
        ``(width, height)`` in pixels.
    rest : ndarray, shape (J, 3), metres, optional
        Pose to size the body from; default the first rendered pose.
    floor_y : float or None
        Height of the floor (m); ``None`` puts it under the lowest foot of the first pose.
    style : AvatarStyle, optional
    camera : Camera, optional
    ctx : moderngl.Context, optional
        An existing context (a window's); default a headless EGL context.
    scale : float, optional
        Body scale (1 = a 1.75 m person) for the part radii and the camera distance; default
        estimated from the head-to-foot path through the skeleton in ``rest``.
    """

    def __init__(
        self,
        parents: Sequence[int] | np.ndarray,
        names: Sequence[str] | None = None,
        size: tuple[int, int] = (1280, 720),
        rest: np.ndarray | None = None,
        floor_y: float | None = 0.0,
        style: AvatarStyle | None = None,
        camera: Camera | None = None,
        ctx=None,
        scale: float | None = None,
    ):
        self.parents = np.asarray(parents, dtype=np.int64).reshape(-1)
        J = len(self.parents)
        if J == 0:
            raise LivedanceError("skeleton has no joints")
        if np.any(self.parents >= J) or np.any(self.parents < -1) or not np.any(self.parents < 0):
            raise LivedanceError("skeleton parents must be joint indices with -1 for the root")
        if np.any(self.parents >= np.arange(J)) and not self._is_tree(self.parents):
            raise LivedanceError("skeleton parents do not form a tree")
        if names is not None and len(names) != J:
            raise LivedanceError(f"skeleton has {J} joints but {len(names)} names")
        w, h = int(size[0]), int(size[1])
        if not (16 <= w <= 8192 and 16 <= h <= 8192):
            raise LivedanceError(f"render size {w}x{h} out of range (16..8192)")
        self.names = list(names) if names is not None else None
        self.size = (w, h)
        self.style = style or AvatarStyle()
        self.camera = camera or Camera()
        self.floor_y = floor_y
        self._scale = scale
        self.layout: BodyLayout | None = None
        self._contact = FootContact()
        self._overlays: dict = {}
        self._az_base: float | None = None
        if rest is not None:
            self._make_layout(self._check_pose(rest))

        self._own_ctx = ctx is None
        self.ctx = create_headless_context() if ctx is None else ctx
        with self.ctx:
            self._init_gl()

    @staticmethod
    def _is_tree(parents: np.ndarray) -> bool:
        for j in range(len(parents)):
            k, steps = j, 0
            while parents[k] >= 0:
                k = parents[k]
                steps += 1
                if steps > len(parents):
                    return False
        return True

    # -- setup -------------------------------------------------------------------------------

    def _init_gl(self) -> None:
        ctx, st = self.ctx, self.style
        w, h = self.size
        if st.aa not in ("edge", "msaa", "ssaa", "none"):
            raise LivedanceError(f"unknown anti-aliasing mode {st.aa!r} (edge, msaa, ssaa, none)")
        self._samples = int(min(max(st.samples, 0), ctx.max_samples)) if st.aa == "msaa" else 0
        if st.aa == "ssaa":
            self._samples = 4
        elif self._samples < 2:
            self._samples = 0
        self._ssaa = st.aa == "ssaa"
        self._edge_aa = st.aa == "edge"
        self._objs: list = []

        def keep(o):
            self._objs.append(o)
            return o

        def prog(vs, fs):
            return keep(ctx.program(vertex_shader=vs, fragment_shader=fs))

        self.prog_mesh = prog(shaders.MESH_VS, shaders.MESH_FS)
        self.prog_depth = prog(shaders.MESH_VS, shaders.DEPTH_FS)
        self.prog_floor = prog(shaders.FLOOR_VS, shaders.FLOOR_FS)
        self.prog_shadow = prog(shaders.SHADOW_VS, shaders.SHADOW_FS)
        self.prog_decal = prog(shaders.DECAL_VS, shaders.DECAL_FS)
        self.prog_bg = prog(shaders.BG_VS, shaders.BG_FS)
        self.prog_ov = prog(shaders.OVERLAY_VS, shaders.OVERLAY_FS)

        # the figure: one instanced unit-sphere mesh, one draw call
        verts, idx = capsule_mesh(st.segments, st.rings)
        self.n_triangles_per_instance = len(idx) // 3
        vbo, ibo = keep(ctx.buffer(verts.tobytes())), keep(ctx.buffer(idx.tobytes()))
        self._inst = keep(ctx.buffer(reserve=256 * 21 * 4, dynamic=True))
        names_i = ["i_a", "i_b", "i_ra", "i_rb", "i_sa", "i_sb", "i_col"]
        self.vao_mesh = keep(ctx.vertex_array(
            self.prog_mesh,
            [(vbo, "3f 1f", "in_p", "in_e"), (self._inst, "3f 3f 3f 3f 3f 3f 3f/i", *names_i)],
            ibo))
        # the shadow mask is low-resolution: a coarser mesh is enough there
        sv, si = capsule_mesh(8, 3)
        svbo, sibo = keep(ctx.buffer(sv.tobytes())), keep(ctx.buffer(si.tobytes()))
        self.vao_depth = keep(ctx.vertex_array(
            self.prog_depth,
            [(svbo, "3f 1f", "in_p", "in_e"),
             (self._inst, "3f 3f 3f 3f 3f 3f 12x/i", *names_i[:6])], sibo))
        quad = keep(ctx.buffer(np.array([-1, -1, 1, -1, 1, 1, -1, -1, 1, 1, -1, 1],
                                        dtype=np.float32).tobytes()))
        uv = keep(ctx.buffer(np.array([0, 0, 1, 0, 1, 1, 0, 0, 1, 1, 0, 1],
                                      dtype=np.float32).tobytes()))
        self.vao_ov = keep(ctx.vertex_array(self.prog_ov, [(uv, "2f", "in_uv")]))
        self.vao_shadow = keep(ctx.vertex_array(self.prog_shadow, [(quad, "2f", "in_xz")]))
        self._decal_buf = keep(ctx.buffer(reserve=4 * 4 * 4, dynamic=True))
        self.vao_decal = keep(ctx.vertex_array(
            self.prog_decal, [(quad, "2f", "in_xz"), (self._decal_buf, "4f/i", "i_foot")]))
        # floor: a grid (fog and checker filter width are per vertex)
        g = np.linspace(-1.0, 1.0, 33, dtype=np.float32)
        gx, gz = np.meshgrid(g, g, indexing="xy")
        grid = keep(ctx.buffer(np.stack([gx, gz], -1).reshape(-1, 2).tobytes()))
        i, k = np.meshgrid(np.arange(32), np.arange(32), indexing="ij")
        v0 = i * 33 + k
        gidx = np.stack([v0, v0 + 33, v0 + 1, v0 + 1, v0 + 33, v0 + 34], -1).astype(np.int32)
        self.vao_floor = keep(ctx.vertex_array(self.prog_floor, [(grid, "2f", "in_xz")],
                                               keep(ctx.buffer(gidx.tobytes()))))
        # sky: a strip of 32 rows, colour per vertex
        yy = np.linspace(-1.0, 1.0, 33, dtype=np.float32)
        strip = np.stack([np.stack([-np.ones_like(yy), yy], -1),
                          np.stack([np.ones_like(yy), yy], -1)], 1).reshape(-1, 2)
        self._bg_n = len(strip)
        self.vao_bg = keep(ctx.vertex_array(self.prog_bg,
                                            [(keep(ctx.buffer(strip.tobytes())), "2f", "in_xy")]))

        # shadow: a low-resolution coverage mask of the body seen from the key light; bilinear
        # sampling gives the floor shadow its soft edge
        n = st.shadow_size
        self.mask_tex = keep(ctx.texture((n, n), 1))
        self.mask_tex.repeat_x = self.mask_tex.repeat_y = False
        self.mask_tex.filter = (moderngl.LINEAR, moderngl.LINEAR)
        self.shadow_fbo = keep(ctx.framebuffer(color_attachments=[self.mask_tex]))

        # cached floor + sky for the current camera
        self.bg_fbo = keep(ctx.framebuffer(color_attachments=[keep(ctx.renderbuffer((w, h), 4))]))
        self._bg_key = None
        # main off-screen target (no MSAA: floor and sky are smooth, the checker is filtered)
        self.main_fbo = keep(ctx.framebuffer(
            color_attachments=[keep(ctx.renderbuffer((w, h), 4))],
            depth_attachment=keep(ctx.depth_renderbuffer((w, h)))))
        # the figure is drawn with MSAA into a buffer the size of its bounding box, resolved and
        # blended over the scene (premultiplied alpha): anti-aliased silhouettes at a fraction
        # of full-screen MSAA's cost on a software rasteriser
        self._box = FigureBox(ctx, self.size, self._samples, self._ssaa)
        self._frame = np.empty((h, w, 3), dtype=np.uint8)
        self._set_static_uniforms()

    def _set_static_uniforms(self) -> None:
        st = self.style
        lin = linear_rgb
        vals = {
            "u_key_col": lin((1.0, 0.95, 0.88)) * st.key,
            "u_fill_col": lin((0.75, 0.82, 1.0)) * st.fill,
            "u_rim_col": lin((1.0, 0.97, 0.92)) * st.rim,
            "u_sky": lin((0.70, 0.76, 0.88)) * st.ambient,
            "u_ground": lin((0.55, 0.50, 0.45)) * st.ambient * 0.6,
            "u_fog_col": np.asarray(st.bg_bottom, dtype=np.float64),
            "u_bg_top": np.asarray(st.bg_top, dtype=np.float64),
            "u_contact_col": np.asarray(st.contact, dtype=np.float64),
        }
        for prog in (self.prog_mesh, self.prog_floor, self.prog_bg, self.prog_decal):
            for k, v in vals.items():
                _set(prog, k, tuple(float(x) for x in v))
        _set(self.prog_floor, "u_tile", float(st.tile))
        _set(self.prog_shadow, "u_shadow_mask", 1)
        _set(self.prog_shadow, "u_texel", (1.0 / st.shadow_size, 1.0 / st.shadow_size))
        # the floor's lighting is constant: final colours of its squares, lit and shadowed
        sky = lin((0.70, 0.76, 0.88)) * st.ambient * 0.9
        key = lin((1.0, 0.95, 0.88)) * st.key * 0.80
        lit = []
        for name, base in (("a", st.floor_a), ("b", st.floor_b)):
            out = []
            for k in (1.0, 0.2):
                c = lin(base) * (sky + key * k)
                out.append(np.sqrt(np.clip(c / (1.0 + 0.2 * c), 0.0, 1.0)))
            _set(self.prog_floor, f"u_lit_{name}", tuple(float(x) for x in out[0]))
            lit.append(out[1].mean() / out[0].mean())
        _set(self.prog_shadow, "u_strength", float(1.0 - np.mean(lit)))

    def _make_layout(self, P: np.ndarray) -> None:
        self.layout = build_layout(self.parents, self.names, P, self.style, self._scale)
        if self.layout.n > 256:
            raise LivedanceError(f"skeleton too large to draw ({self.layout.n} primitives > 256)")
        if self.floor_y is None:
            feet = [j for f in self.layout.feet for j in f] or list(range(len(P)))
            self.floor_y = float(P[feet, 1].min() - 0.03 * self.layout.scale)

    def _check_pose(self, P) -> np.ndarray:
        P = np.asarray(P, dtype=np.float64)
        J = len(self.parents)
        if P.shape != (J, 3):
            raise LivedanceError(f"pose has shape {P.shape}, expected ({J}, 3) joint positions")
        if not np.all(np.isfinite(P)):
            raise LivedanceError("pose contains NaN or infinite joint positions")
        return P

    @property
    def scale(self) -> float:
        """Body scale (1 ≈ a 1.75 m person), known after the first pose."""
        return self.layout.scale if self.layout is not None else 1.0

    # -- per frame ---------------------------------------------------------------------------

    def reset(self) -> None:
        """Forget the camera's smoothed target and the contact state (start of a new clip)."""
        self.camera.reset()
        self._contact.reset()

    def _update_scene(self, P: np.ndarray, dt: float):
        """Camera, lights, shadow view and foot contact for pose ``P`` ``(J, 3)``, ``dt`` s
        after the previous one: ``(vp, light vp, eye, target, (key, fill, rim), feet)``."""
        lay = self.layout
        s = lay.scale
        # camera target: root over the floor, at ~55 % of the body height
        desired = np.array([P[lay.root, 0], self.floor_y + 0.93 * s, P[lay.root, 2]])
        if self.camera.target is None and self.camera.relative_to_facing:
            # first frame of a clip: orbit angle counted from where the dancer faces
            if self._az_base is None:
                self._az_base = self.camera.azimuth
            f = lay.facing(P)
            self.camera.azimuth = self._az_base + math.degrees(math.atan2(f[0], f[2]))
        self.camera.update(desired, dt, s)
        eye, tgt = self.camera.eye_and_target(s)
        w, h = self.size
        vp = view_projection(eye, tgt, self.camera.fov, w / h, s)
        key, fill, rim = light_directions(self.camera.azimuth)
        lvp = key_light_view(tgt, self.floor_y, key, s)
        feet = self._contact.update(P, lay.feet, self.floor_y, s, dt)
        return vp, lvp, eye, tgt, (key, fill, rim), feet

    def draw(self, positions, caption: str | None = None, dt: float | None = None,
             fbo=None, flip: bool = True) -> None:
        """Draw one pose into ``fbo`` (default: the off-screen target; a window passes its screen).

        ``dt``: seconds since the previous pose (camera smoothing, contact speed); ``None``
        uses 1/60.  ``flip`` renders upside-down so that reading the pixels gives top-down rows.
        """
        P = self._check_pose(positions)
        with self.ctx:  # make this renderer's context current (several may exist)
            self._draw(P, caption, dt, fbo, flip)

    def _draw(self, P, caption, dt, fbo, flip) -> None:
        """One frame in four steps: the shadow mask, the scene (floor, sky, shadow, contact
        decals), the figure, the caption."""
        if self.layout is None:
            self._make_layout(P)
        dt = 1.0 / 60.0 if dt is None else float(dt)
        vp, lvp, eye, tgt, lights, feet = self._update_scene(P, dt)
        self._last_vp = vp
        inst = self.layout.instances(P)
        self._inst.write(inst.tobytes())
        flipv = -1.0 if flip else 1.0
        target = fbo if fbo is not None else self.main_fbo
        self._draw_shadow_mask(lvp, len(inst))
        self._draw_scene(target, P, vp, lvp, eye, tgt, lights[0], feet, flip, flipv)
        self._draw_figure(target, inst, vp, eye, tgt, lights, flip, flipv)
        if caption:
            self.draw_overlay(caption, flipv)

    def _draw_shadow_mask(self, lvp: np.ndarray, n: int) -> None:
        """1. The coverage mask of the ``n`` primitives seen from the key light (``lvp``)."""
        ctx = self.ctx
        self.shadow_fbo.use()
        self.shadow_fbo.clear(0.0, 0.0, 0.0, 0.0)
        ctx.enable_only(moderngl.NOTHING)
        self.prog_depth["u_vp"].write(gl_bytes(lvp))
        self.prog_depth["u_flip"].value = 1.0
        self.vao_depth.render(moderngl.TRIANGLES, instances=n)

    def _draw_scene(self, target, P, vp, lvp, eye, tgt, key, feet, flip, flipv) -> None:
        """2. The scene into ``target``: floor and sky (where nothing was drawn), the floor
        shadow of pose ``P`` along the key light ``key``, the contact decals of ``feet``."""
        ctx = self.ctx
        s = self.layout.scale
        w, h = self.size
        fy = float(self.floor_y)
        target.use()
        ctx.viewport = (0, 0, w, h)
        # floor and sky depend on the camera only: re-drawn into a cached image when it moves
        key_bg = (tuple(np.round(eye, 7)), tuple(np.round(tgt, 7)), flip, fy)
        if key_bg != self._bg_key:
            self._draw_background(vp, eye, tgt, flipv, fy, s)
            self._bg_key = key_bg
        target.use()
        ctx.viewport = (0, 0, w, h)
        target.clear(depth=1.0)
        ctx.copy_framebuffer(target, self.bg_fbo)  # colour only: the depth stays cleared
        target.use()
        ctx.enable_only(moderngl.BLEND)
        ctx.blend_func = moderngl.ONE, moderngl.ONE_MINUS_SRC_ALPHA
        # shadow rectangle: the body's footprint cast along the key light onto the floor
        cast = P - np.outer((P[:, 1] - fy) / max(key[1], 0.2), key)
        pts = np.vstack([P, cast])[:, [0, 2]]
        lo, hi = pts.min(0) - 0.3 * s, pts.max(0) + 0.3 * s
        self.mask_tex.use(location=1)
        ps = self.prog_shadow
        ps["u_vp"].write(gl_bytes(vp))
        ps["u_light_vp"].write(gl_bytes(lvp))
        ps["u_flip"].value = flipv
        ps["u_rect"].value = (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))
        ps["u_floor_y"].value = fy
        self.vao_shadow.render(moderngl.TRIANGLES)
        nf = int(np.count_nonzero(feet[:, 2] > 0))
        if nf:
            self._decal_buf.write(np.ascontiguousarray(feet[feet[:, 2] > 0], np.float32).tobytes())
            pd = self.prog_decal
            pd["u_vp"].write(gl_bytes(vp))
            pd["u_flip"].value = flipv
            pd["u_floor_y"].value = fy
            self.vao_decal.render(moderngl.TRIANGLES, instances=nf)
        ctx.enable_only(moderngl.DEPTH_TEST)

    def _draw_figure(self, target, inst, vp, eye, tgt, lights, flip, flipv) -> None:
        """3. The figure's primitives ``inst`` ``(n, 21)``: straight into ``target`` (edge
        anti-aliasing: far to near, blended), or multi/super-sampled in a box around it and
        blended over the scene."""
        ctx = self.ctx
        s = self.layout.scale
        key, fill, rim = lights
        pm = self.prog_mesh
        for k, v in (("u_eye", tuple(float(x) for x in eye)), ("u_key_dir", tuple(key)),
                     ("u_fill_dir", tuple(fill)), ("u_rim_dir", tuple(rim)),
                     ("u_target", tuple(float(x) for x in tgt)), ("u_fog_near", 4.0 * s),
                     ("u_fog_far", 14.0 * s)):
            _set(pm, k, v)
        ctx.front_face = "cw" if flip else "ccw"
        box = self._box.box(inst, vp, self.camera.fov) if self._samples else None
        _set(pm, "u_edge_aa", 1.0 if self._edge_aa else 0.0)
        if box is None:
            self._draw_figure_direct(inst, vp, eye, flipv)
        elif box[2] > box[0] and box[3] > box[1]:
            self._box.draw(target, len(inst), vp, box, flip, flipv, self.prog_mesh,
                           self.vao_mesh, self.prog_ov, self.vao_ov)
        ctx.enable_only(moderngl.NOTHING)

    def _draw_figure_direct(self, inst, vp, eye, flipv) -> None:
        """The figure drawn into the current target (edge anti-aliasing or none)."""
        ctx, pm = self.ctx, self.prog_mesh
        pm["u_vp"].write(gl_bytes(vp))
        pm["u_flip"].value = flipv
        if self._edge_aa:
            # silhouettes blend over what is behind them: draw far to near
            c = 0.5 * (inst[:, 0:3] + inst[:, 3:6])
            order = np.argsort(-np.linalg.norm(c - eye, axis=1), kind="stable")
            self._inst.write(inst[order].tobytes())
            ctx.enable_only(moderngl.DEPTH_TEST | moderngl.CULL_FACE | moderngl.BLEND)
            ctx.blend_func = moderngl.SRC_ALPHA, moderngl.ONE_MINUS_SRC_ALPHA
        else:
            ctx.enable_only(moderngl.DEPTH_TEST | moderngl.CULL_FACE)
        self.vao_mesh.render(moderngl.TRIANGLES, instances=len(inst))

    def _draw_background(self, vp, eye, tgt, flipv, fy, s) -> None:
        """Sky (above the horizon only) and floor into :attr:`bg_fbo`."""
        ctx = self.ctx
        w, h = self.size
        self.bg_fbo.use()
        ctx.viewport = (0, 0, w, h)
        fog = self.style.bg_bottom
        self.bg_fbo.clear(fog[0], fog[1], fog[2], 1.0)
        # a software rasteriser pays for every covered pixel: no overdraw between sky and floor
        fwd = tgt - eye
        fwd_h = np.array([fwd[0], 0.0, fwd[2]])
        fwd_h /= max(np.linalg.norm(fwd_h), 1e-9)
        hz = vp @ np.r_[eye + fwd_h * 30.0 * s, 1.0]
        ylo = float(np.clip(hz[1] / hz[3] - 0.02, -1.0, 1.0)) if hz[3] > 0 else -1.0
        ctx.enable_only(moderngl.NOTHING)
        pb = self.prog_bg
        pb["u_flip"].value = flipv
        pb["u_eye"].value = tuple(float(x) for x in eye)
        pb["u_inv_vp"].write(gl_bytes(np.linalg.inv(vp)))
        _set(pb, "u_ylo", ylo)
        if ylo < 1.0:
            self.vao_bg.render(moderngl.TRIANGLE_STRIP, vertices=self._bg_n)
        pf = self.prog_floor
        pf["u_vp"].write(gl_bytes(vp))
        pix = 2.0 * math.tan(math.radians(self.camera.fov) / 2) / h
        for k, v in (("u_flip", flipv), ("u_center", (float(tgt[0]), fy, float(tgt[2]))),
                     ("u_eye", tuple(float(x) for x in eye)), ("u_half", 20.0 * s),
                     ("u_fog_near", 4.0 * s), ("u_fog_far", 14.0 * s), ("u_pix", pix)):
            _set(pf, k, v)
        self.vao_floor.render(moderngl.TRIANGLES)

    def draw_overlay(self, text: str, flipv: float, corner: str = "tl") -> None:
        """Blend ``text`` in a corner (``'tl'`` or ``'tr'``); textures are cached per corner."""
        cached = self._overlays.get(corner)
        if cached is None or cached[0] != text:
            img = text_image(text, max(14, self.size[1] // 28))
            if cached is not None:
                cached[1].release()
            th, tw = img.shape[:2]
            tex = self.ctx.texture((tw, th), 4, img.tobytes())
            tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
            cached = (text, tex, (tw, th))
            self._overlays[corner] = cached
        _, tex, (tw, th) = cached
        w, h = self.size
        m = max(8, h // 60)
        x0 = -1 + 2 * m / w if corner == "tl" else 1 - 2 * (m + tw) / w
        y1 = 1 - 2 * m / h
        rect = (x0, y1 - 2 * th / h, x0 + 2 * tw / w, y1)
        self.ctx.enable_only(moderngl.BLEND)
        self.ctx.blend_func = moderngl.SRC_ALPHA, moderngl.ONE_MINUS_SRC_ALPHA
        tex.use(location=1)
        self.prog_ov["u_tex"].value = 1
        self.prog_ov["u_rect"].value = rect
        self.prog_ov["u_flip"].value = flipv
        self.prog_ov["u_vflip"].value = 1.0
        self.prog_ov["u_uvscale"].value = (1.0, 1.0)
        self.vao_ov.render(moderngl.TRIANGLES)
        self.ctx.disable(moderngl.BLEND)

    def render(self, positions, caption: str | None = None, dt: float | None = None
               ) -> np.ndarray:
        """Render one pose ``(J, 3)`` (m, Y up) → RGB ``(H, W, 3)`` uint8, rows top-down.

        The returned array is reused by the next call: copy it to keep it.
        """
        self.draw(positions, caption, dt)
        with self.ctx:
            self.main_fbo.read_into(self._frame, components=3, alignment=1)
        return self._frame

    def render_sequence(self, poses: Iterable[np.ndarray], fps: float = 60.0,
                        captions: Iterable[str | None] | Callable[[int], str | None] | None = None,
                        copy: bool = False) -> Iterator[np.ndarray]:
        """Yield an RGB frame per pose at ``fps`` (camera smoothing uses dt = 1/fps).

        ``captions``: an iterable aligned with ``poses`` or a function of the frame index.
        Frames are the renderer's reused buffer unless ``copy`` (the video writer copies).
        """
        if fps <= 0:
            raise LivedanceError(f"fps must be positive, got {fps}")
        self.reset()
        cap_it = iter(captions) if captions is not None and not callable(captions) else None
        for i, P in enumerate(poses):
            if callable(captions):
                cap = captions(i)
            elif cap_it is not None:
                cap = next(cap_it, None)
            else:
                cap = None
            fr = self.render(P, cap, dt=1.0 / fps)
            yield fr.copy() if copy else fr

    def project(self, points: np.ndarray) -> np.ndarray:
        """Pixel coordinates ``(n, 2)`` (x right, y down) of world points ``(n, 3)`` in the
        last rendered frame's camera (for tests and overlays)."""
        if self.layout is None:
            raise LivedanceError("project() needs a rendered pose first")
        eye, tgt = self.camera.eye_and_target(self.layout.scale)
        w, h = self.size
        vp = view_projection(eye, tgt, self.camera.fov, w / h, self.layout.scale)
        X = np.c_[np.asarray(points, float), np.ones(len(points))] @ vp.T
        ndc = X[:, :2] / X[:, 3:4]
        return np.c_[(ndc[:, 0] + 1) * 0.5 * w, (1 - ndc[:, 1]) * 0.5 * h]

    def save_png(self, path: str | os.PathLike, frame: np.ndarray | None = None,
                 force: bool = False) -> Path:
        """Write ``frame`` ``(H, W, 3)`` RGB (default: the last rendered one) as a PNG,
        atomically; refuses to overwrite without ``force``."""
        return write_png(path, self._frame if frame is None else frame, force=force)

    def release(self) -> None:
        """Free the GL objects (and the context if the renderer made it)."""
        with self.ctx:
            self._release()
        if self._own_ctx:
            self.ctx.release()

    def _release(self) -> None:
        for obj in reversed(self._objs):
            obj.release()
        self._objs = []
        self._box.release()
        for _, tex, _ in self._overlays.values():
            tex.release()
        self._overlays = {}

    def __enter__(self) -> AvatarRenderer:
        return self

    def __exit__(self, *exc) -> None:
        self.release()
