"""The validation renderer for ``bench/capture.py`` (not part of the product).

Real marker trajectories (the ChoreoNet Vicon captures, 41 Plug-in-Gait markers at 80 Hz) are
reduced to the 17-marker joint set of :mod:`livedance.capture.markers` and rendered as coloured
spheres on a dancer-sized body of capsules (bones between the joint centres the corpus solver
computes from the full marker set, so the body occludes the markers as a real one would), with
moderngl on a headless EGL context, from N virtual cameras with known OpenCV calibration
(pinhole + radial distortion) around a 4 m floor.  Trouble is added on request: sensor noise,
motion blur (sub-frame renders averaged over the exposure), a per-view lighting change (gain and
white balance), compression (H.264 or Motion JPEG through the encoder), a second, marker-less
body moving around the dancer (occlusion), and two markers of similar colour.

World frame: the lab's, Z up, metres (the C3D's own frame).
"""

from __future__ import annotations

import sys
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from livedance.capture.calib import Calibration, Camera  # noqa: E402
from livedance.capture.markers import JOINT_SET  # noqa: E402
from livedance.corpus.joints import joint_markers_from_plug_in_gait  # noqa: E402
from livedance.data.c3d import ZUP_TO_YUP, read_c3d  # noqa: E402
from livedance.motion.mocap import joint_centres  # noqa: E402
from livedance.sinks.render import capsule_mesh, create_headless_context  # noqa: E402

#: Saturated marker paints (linear RGB albedo).
PAINTS = {
    "red": (0.80, 0.06, 0.05), "green": (0.08, 0.62, 0.10), "blue": (0.07, 0.18, 0.85),
    "yellow": (0.85, 0.75, 0.05), "magenta": (0.70, 0.06, 0.62), "cyan": (0.05, 0.62, 0.72),
}
SUIT = (0.10, 0.10, 0.10)
SKIN = (0.72, 0.52, 0.42)
FLOOR = (0.42, 0.33, 0.24)      # a warm wooden floor: its chroma is near red/yellow paint
BACKDROP = (0.30, 0.31, 0.34)

#: Body capsules: (joint a, joint b, radius at a, radius at b, colour), joint-centre names of
#: livedance's skeleton.
BODY = [
    ("LeftUpLeg", "RightUpLeg", 0.105, 0.105, SUIT),
    ("Spine", "Spine1", 0.115, 0.125, SUIT), ("Spine1", "Neck", 0.125, 0.085, SUIT),
    ("LeftArm", "RightArm", 0.055, 0.055, SUIT), ("Neck", "Head", 0.05, 0.05, SKIN),
    ("Head", "Head", 0.085, 0.085, SKIN),
    ("LeftArm", "LeftForeArm", 0.045, 0.038, SUIT), ("LeftForeArm", "LeftHand", 0.035, 0.027, SUIT),
    ("LeftHand", "LeftHandEnd", 0.028, 0.022, SKIN),
    ("RightArm", "RightForeArm", 0.045, 0.038, SUIT),
    ("RightForeArm", "RightHand", 0.035, 0.027, SUIT),
    ("RightHand", "RightHandEnd", 0.028, 0.022, SKIN),
    ("LeftUpLeg", "LeftLeg", 0.075, 0.052, SUIT), ("LeftLeg", "LeftFoot", 0.05, 0.036, SUIT),
    ("LeftFoot", "LeftToe", 0.038, 0.03, (0.05, 0.05, 0.05)),
    ("RightUpLeg", "RightLeg", 0.075, 0.052, SUIT), ("RightLeg", "RightFoot", 0.05, 0.036, SUIT),
    ("RightFoot", "RightToe", 0.038, 0.03, (0.05, 0.05, 0.05)),
]

VS = """
#version 330
uniform mat4 u_vp;
in vec3 in_p; in float in_e;
in vec3 i_a; in vec3 i_b; in vec2 i_r; in vec3 i_col;
out vec3 v_n; out vec3 v_col;
void main() {
    vec3 d = i_b - i_a;
    float L = length(d);
    vec3 ax = L > 1e-6 ? d / L : vec3(0.0, 0.0, 1.0);
    vec3 t = abs(ax.z) < 0.9 ? vec3(0.0, 0.0, 1.0) : vec3(1.0, 0.0, 0.0);
    vec3 u = normalize(cross(ax, t));
    vec3 w = cross(ax, u);
    vec3 n = u * in_p.x + ax * in_p.y + w * in_p.z;
    vec3 p = mix(i_a, i_b, in_e) + mix(i_r.x, i_r.y, in_e) * n;
    v_n = n; v_col = i_col;
    gl_Position = u_vp * vec4(p, 1.0);
}
"""
FS = """
#version 330
uniform vec3 u_key; uniform vec3 u_fill;
in vec3 v_n; in vec3 v_col;
out vec4 f_col;
void main() {
    vec3 n = normalize(v_n);
    float k = 0.42 + 0.50 * max(dot(n, u_key), 0.0) + 0.18 * max(dot(n, u_fill), 0.0);
    f_col = vec4(v_col * k, 1.0);
}
"""
FLOOR_VS = """
#version 330
uniform mat4 u_vp;
in vec2 in_xy;
out vec2 v_xy;
void main() { v_xy = in_xy; gl_Position = u_vp * vec4(in_xy, 0.0, 1.0); }
"""
FLOOR_FS = """
#version 330
uniform vec3 u_col;
in vec2 v_xy;
out vec4 f_col;
void main() {
    // planks 0.15 m wide with a faint grain and darker joints
    float plank = floor(v_xy.y / 0.15);
    float shade = 0.9 + 0.1 * fract(sin(plank * 12.9898) * 43758.5453);
    float joint = smoothstep(0.0, 0.006, abs(fract(v_xy.y / 0.15) - 0.5) * 0.15 - 0.07);
    float grain = 0.96 + 0.04 * sin(v_xy.x * 41.0 + plank * 3.0);
    f_col = vec4(u_col * shade * grain * (0.75 + 0.25 * joint) * 0.95, 1.0);
}
"""


def ring_cameras(n: int = 4, size=(640, 480), radius: float = 3.6, hfov_deg: float = 72.0,
                 seed: int = 0) -> Calibration:
    """N cameras around a 4 m floor (centre at the origin), aimed at 0.9 m above its centre,
    at 2.4 m high (every other one at 1.5 m when there are more than 4), with a little radial
    distortion each (k1 in -0.14..-0.06)."""
    rng = np.random.default_rng(seed)
    w, h = size
    f = (w / 2) / np.tan(np.radians(hfov_deg / 2))
    cams = []
    for i in range(n):
        a = np.pi / 4 + 2 * np.pi * i / n
        height = 2.4 if (n <= 4 or i % 2 == 0) else 1.5
        eye = np.array([radius * np.cos(a), radius * np.sin(a), height])
        tgt = np.array([0.0, 0.0, 0.9]) + rng.normal(0, 0.1, 3)
        z = (tgt - eye) / np.linalg.norm(tgt - eye)
        x = np.cross(z, [0.0, 0.0, 1.0])
        x /= np.linalg.norm(x)
        y = np.cross(z, x)
        R = np.stack([x, y, z])
        K = np.array([[f * (1 + rng.normal(0, 0.01)), 0, w / 2 - 0.5 + rng.normal(0, 3)],
                      [0, f * (1 + rng.normal(0, 0.01)), h / 2 - 0.5 + rng.normal(0, 3)],
                      [0, 0, 1]])
        dist = np.array([rng.uniform(-0.14, -0.06), rng.uniform(0.0, 0.03), 0.0, 0.0, 0.0])
        cams.append(Camera(f"cam{i}", size, K, dist, R, -R @ eye))
    return Calibration(cams, "+z")


# ---------------------------------------------------------------------------------------------
# scenes from the corpus


@dataclass
class Clip:
    """A stretch of a capture: joint-set markers and joint centres at 80 Hz (Z up, m, re-centred
    on the floor), sampled at any time by linear interpolation."""

    name: str
    markers: np.ndarray       # (n80, 17, 3)
    joints: np.ndarray        # (n80, 24, 3)
    joint_names: list[str]
    rate: float = 80.0
    names: list[str] = field(default_factory=lambda: list(JOINT_SET))

    @property
    def duration(self) -> float:
        return (len(self.markers) - 1) / self.rate

    def _at(self, a: np.ndarray, t: np.ndarray) -> np.ndarray:
        x = np.clip(np.asarray(t, float) * self.rate, 0, len(a) - 1)
        i = np.minimum(np.floor(x).astype(int), len(a) - 2)
        w = (x - i)[..., None, None]
        return a[i] * (1 - w) + a[i + 1] * w

    def markers_at(self, t) -> np.ndarray:
        return self._at(self.markers, t)

    def joints_at(self, t) -> np.ndarray:
        return self._at(self.joints, t)


_MARKER_CACHE: dict = {}


def load_clip(c3d: Path, start: int, end: int, name: str = "") -> Clip:
    """Frames ``[start, end)`` (80 Hz) of a C3D capture as a :class:`Clip`, moved so that the
    pelvis' mean position is over the floor's centre."""
    key = str(c3d)
    if key not in _MARKER_CACHE:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            m = read_c3d(c3d)
            jc = joint_centres(m)
        jm = joint_markers_from_plug_in_gait(m)
        _MARKER_CACHE[key] = (jm.xyz @ ZUP_TO_YUP, jc.pos @ ZUP_TO_YUP, jc.names)  # Y up -> Z up
    mk, jp, names = _MARKER_CACHE[key]
    mk, jp = mk[start:end].copy(), jp[start:end].copy()
    off = np.array([*jp[:, 0, :2].mean(axis=0), 0.0])
    return Clip(name or f"{Path(c3d).stem}[{start}:{end}]", mk - off, jp - off, list(names))


# ---------------------------------------------------------------------------------------------
# colours


def assign_colours(clips: list[Clip], paints: list[str] | None = None) -> list[str]:
    """One paint per marker such that markers sharing a paint stay far apart (what a user does
    by eye: no two neighbours alike): minimise, over the clips, the sum over same-paint pairs
    of exp(-d / 0.25 m), d their 2nd-percentile distance; greedy, then single-marker moves."""
    paints = paints or list(PAINTS)
    X = np.concatenate([c.markers[::4] for c in clips])
    d = np.linalg.norm(X[:, :, None] - X[:, None, :], axis=-1)
    pen = np.exp(-np.percentile(d, 2, axis=0) / 0.25)
    M = pen.shape[0]
    np.fill_diagonal(pen, 0.0)

    def cost(a):
        a = np.asarray(a)
        return float(pen[a[:, None] == a[None, :]].sum())

    a = [-1] * M
    for i in np.argsort(-pen.sum(axis=1)):
        a[i] = min(range(len(paints)), key=lambda p: (cost([*a[:i], p, *a[i + 1:]]), p))
    improved = True
    while improved:
        improved = False
        for i in range(M):
            for p in range(len(paints)):
                b = [*a[:i], p, *a[i + 1:]]
                if cost(b) < cost(a) - 1e-12:
                    a, improved = b, True
    return [paints[k] for k in a]


def closest_pair(clips: list[Clip], colours: list[str]) -> tuple[int, int]:
    """The two differently painted markers that come closest (1st percentile distance): the
    pair the similar-colour trouble paints alike."""
    X = np.concatenate([c.markers[::4] for c in clips])
    d = np.percentile(np.linalg.norm(X[:, :, None] - X[:, None, :], axis=-1), 1, axis=0)
    M = d.shape[0]
    best, pair = np.inf, (0, 1)
    for i in range(M):
        for j in range(i + 1, M):
            if colours[i] != colours[j] and d[i, j] < best and d[i, j] > 0.05:
                best, pair = d[i, j], (i, j)
    return pair


# ---------------------------------------------------------------------------------------------
# the renderer


def _gl(m: np.ndarray) -> bytes:
    return np.ascontiguousarray(m.T, dtype=np.float32).tobytes()


def gl_matrices(cam: Camera, pad: int, near: float = 0.1, far: float = 30.0,
                crop: tuple[int, int, int, int] | None = None) -> np.ndarray:
    """OpenGL view-projection of ``cam``'s pinhole (no distortion) rendered into an image padded
    by ``pad`` pixels on every side, such that GL pixel centres land where OpenCV's
    ``projectPoints`` (pixel centres at integers) puts them, image row 0 at the top.
    ``crop`` = ``(x0, y0, w, h)``: render only that window of the padded image (into a
    ``w`` x ``h`` target)."""
    w, h = cam.image_size[0] + 2 * pad, cam.image_size[1] + 2 * pad
    fx, fy = cam.K[0, 0], cam.K[1, 1]
    cx, cy = cam.K[0, 2] + pad, cam.K[1, 2] + pad
    if crop is not None:
        cx, cy, w, h = cx - crop[0], cy - crop[1], crop[2], crop[3]
    view = np.eye(4)
    view[:3, :3] = np.diag([1.0, -1.0, -1.0]) @ cam.R       # OpenCV camera -> GL eye
    view[:3, 3] = np.diag([1.0, -1.0, -1.0]) @ cam.t
    P = np.zeros((4, 4))
    P[0, 0], P[0, 2] = 2 * fx / w, 1 - 2 * (cx + 0.5) / w
    P[1, 1], P[1, 2] = 2 * fy / h, 2 * (cy + 0.5) / h - 1
    P[2, 2], P[2, 3] = -(far + near) / (far - near), -2 * far * near / (far - near)
    P[3, 2] = -1.0
    return P @ view


class CaptureRenderer:
    """Render marker spheres on a capsule body (and an optional second body) for each camera.

    Parameters
    ----------
    calib : the cameras
    marker_rgb : ndarray, shape (M, 3), linear RGB paint of each marker
    marker_radius : m
    samples : MSAA samples (4)
    """

    def __init__(self, calib: Calibration, marker_rgb: np.ndarray, marker_radius: float = 0.025,
                 samples: int = 4):
        self.calib = calib
        self.marker_rgb = np.asarray(marker_rgb, float)
        self.marker_radius = marker_radius
        self.ctx = create_headless_context()
        ctx = self.ctx
        self.prog = ctx.program(vertex_shader=VS, fragment_shader=FS)
        self.prog_floor = ctx.program(vertex_shader=FLOOR_VS, fragment_shader=FLOOR_FS)
        self.insts, self.vaos = [], []
        for seg, rings in ((12, 4), (18, 7)):    # the bodies' capsules, the marker spheres
            verts, idx = capsule_mesh(seg, rings)
            buf = ctx.buffer(reserve=128 * 11 * 4, dynamic=True)
            self.insts.append(buf)
            self.vaos.append(ctx.vertex_array(
                self.prog, [(ctx.buffer(verts.tobytes()), "3f 1f", "in_p", "in_e"),
                            (buf, "3f 3f 2f 3f/i", "i_a", "i_b", "i_r", "i_col")],
                ctx.buffer(idx.tobytes())))
        quad = np.array([[-6, -6], [6, -6], [6, 6], [-6, -6], [6, 6], [-6, 6]], np.float32)
        self.vao_floor = ctx.vertex_array(self.prog_floor,
                                          [(ctx.buffer(quad.tobytes()), "2f", "in_xy")])
        key = np.array([0.35, -0.45, 0.82])
        fill = np.array([-0.6, 0.5, 0.3])
        self.prog["u_key"].value = tuple(key / np.linalg.norm(key))
        self.prog["u_fill"].value = tuple(fill / np.linalg.norm(fill))
        self.prog_floor["u_col"].value = FLOOR
        self.samples = min(samples, ctx.max_samples)
        self._targets: dict = {}
        self._bg: dict = {}
        self.pad = {}
        self.maps = {}
        for v, cam in enumerate(calib):
            w, h = cam.image_size
            # render a pinhole image wide enough to cover the distorted view, then remap
            ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
            pts = np.stack([xs.ravel(), ys.ravel()], 1)
            und = cv2.undistortPoints(pts.reshape(-1, 1, 2), cam.K, cam.dist, P=cam.K)
            und = und.reshape(h, w, 2)
            pad = int(np.ceil(max(0.0, -und[..., 0].min(), und[..., 0].max() - (w - 1),
                                  -und[..., 1].min(), und[..., 1].max() - (h - 1)))) + 2
            self.pad[v] = pad
            self.maps[v] = (und[..., 0] + pad, und[..., 1] + pad)

    def _target(self, w: int, h: int):
        if (w, h) not in self._targets:
            ctx = self.ctx
            ms = ctx.framebuffer(
                color_attachments=[ctx.renderbuffer((w, h), 4, samples=self.samples)],
                depth_attachment=ctx.depth_renderbuffer((w, h), samples=self.samples))
            res = ctx.framebuffer(color_attachments=[ctx.renderbuffer((w, h), 4)])
            self._targets[(w, h)] = (ms, res)
        return self._targets[(w, h)]

    @staticmethod
    def body(joints: np.ndarray, joint_names: list[str], radii_scale: np.ndarray | None = None
             ) -> np.ndarray:
        """Instance rows ``(18, 11)`` of a body's capsules (radii scaled per capsule)."""
        ix = {n: i for i, n in enumerate(joint_names)}
        a = joints[[ix[b[0]] for b in BODY]]
        b = joints[[ix[b[1]] for b in BODY]]
        s = np.ones(len(BODY)) if radii_scale is None else radii_scale
        r = np.array([[x[2], x[3]] for x in BODY]) * s[:, None]
        col = np.array([x[4] for x in BODY])
        return np.hstack([a, b, r, col]).astype(np.float32)

    def spheres(self, markers: np.ndarray, colours: np.ndarray | None = None) -> np.ndarray:
        """Instance rows ``(M, 11)`` of the marker spheres at ``markers`` (M, 3)."""
        cols = self.marker_rgb if colours is None else colours
        r = np.full((len(markers), 2), self.marker_radius)
        return np.hstack([markers, markers, r, cols]).astype(np.float32)

    def _background(self, v: int) -> np.ndarray:
        """The empty scene (floor, backdrop) of view ``v``, undistorted and padded, linear RGB,
        rendered once."""
        import moderngl

        if v not in self._bg:
            cam = self.calib[v]
            pad = self.pad[v]
            w, h = cam.image_size[0] + 2 * pad, cam.image_size[1] + 2 * pad
            ms, res = self._target(w, h)
            ms.use()
            self.ctx.viewport = (0, 0, w, h)
            ms.clear(*BACKDROP, 1.0)
            self.ctx.enable(moderngl.DEPTH_TEST)
            self.prog_floor["u_vp"].write(_gl(gl_matrices(cam, pad)))
            self.vao_floor.render()
            self.ctx.copy_framebuffer(res, ms)
            img = np.frombuffer(res.read(components=3, dtype="f1"), np.uint8).reshape(h, w, 3)
            self._bg[v] = img[::-1].astype(np.float32) / 255.0
        return self._bg[v]

    def _box(self, v: int, inst: np.ndarray, w: int, h: int):
        """Pixel box ``(x0, y0, x1, y1)`` (padded image, rows from the top) around every
        instance, or ``None``."""
        cam, pad = self.calib[v], self.pad[v]
        P = np.concatenate([inst[:, 0:3], inst[:, 3:6]])
        r = np.concatenate([inst[:, 6], inst[:, 7]])
        Xc = P @ cam.R.T + cam.t
        ok = Xc[:, 2] > 0.05
        if not ok.any():
            return None
        z = Xc[ok, 2]
        u = cam.K[0, 0] * Xc[ok, 0] / z + cam.K[0, 2] + pad
        vv = cam.K[1, 1] * Xc[ok, 1] / z + cam.K[1, 2] + pad
        m = cam.K[0, 0] * r[ok] / z + 3
        x0, x1 = int(max(0, np.floor((u - m).min()))), int(min(w, np.ceil((u + m).max()) + 1))
        y0, y1 = int(max(0, np.floor((vv - m).min()))), int(min(h, np.ceil((vv + m).max()) + 1))
        if x1 <= x0 or y1 <= y0:
            return None
        return x0, y0, x1, y1

    def render(self, v: int, body: np.ndarray, markers: np.ndarray | None = None
               ) -> np.ndarray:
        """View ``v`` of the instance rows ``(k, 11)`` of :meth:`instances` (capsules of the
        bodies, spheres of the markers) over the floor: linear RGB float32 ``(H, W, 3)`` in
        [0, 1], lens distortion applied.  Only the box around the body is rasterised (MSAA, in
        a target the size of the box), then blended over the cached background by coverage."""
        import moderngl

        cam = self.calib[v]
        pad = self.pad[v]
        w, h = cam.image_size[0] + 2 * pad, cam.image_size[1] + 2 * pad
        img = self._background(v).copy()
        inst = body if markers is None or not len(markers) else np.concatenate([body, markers])
        box = self._box(v, inst, w, h) if len(inst) else None
        if box is not None:
            x0, y0, x1, y1 = box
            bw, bh = x1 - x0, y1 - y0
            tw, th = -(-bw // 32) * 32, -(-bh // 32) * 32     # targets in steps of 32 px
            ms, res = self._target(tw, th)
            ms.use()
            ctx = self.ctx
            ctx.viewport = (0, 0, tw, th)
            ms.clear(0.0, 0.0, 0.0, 0.0)
            ctx.enable(moderngl.DEPTH_TEST)
            self.prog["u_vp"].write(_gl(gl_matrices(cam, pad, crop=(x0, y0, tw, th))))
            for part, buf, vao in zip((body, markers), self.insts, self.vaos):
                if part is None or not len(part):
                    continue
                data = np.ascontiguousarray(part, np.float32)
                if data.nbytes > buf.size:
                    buf.orphan(data.nbytes)
                buf.write(data.tobytes())
                vao.render(instances=len(data))
            ctx.copy_framebuffer(res, ms)
            fg = np.frombuffer(res.read(viewport=(0, th - bh, bw, bh), components=4, dtype="f1"),
                               np.uint8)
            fg = fg.reshape(bh, bw, 4)[::-1].astype(np.float32) / 255.0
            a = fg[..., 3:4]
            # opaque shading: the MSAA resolve averaged colour and coverage alike
            img[y0:y1, x0:x1] = fg[..., :3] + (1.0 - a) * img[y0:y1, x0:x1]
        mx, my = self.maps[v]
        return cv2.remap(img, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)

    def release(self) -> None:
        self.ctx.release()


def body_radii_scale(clip: Clip, marker_radius: float, margin: float = 0.6) -> np.ndarray:
    """Per-capsule radius factors (<= 1) that keep every marker sitting on a capsule at least
    ``margin`` marker radii outside it (2nd percentile over the clip): real markers sit on the
    skin, and a capsule body is only an approximation of it."""
    ix = {n: i for i, n in enumerate(clip.joint_names)}
    X = clip.markers[::2]
    J = clip.joints[::2]
    out = np.ones(len(BODY))
    for k, (a, b, ra, rb, _) in enumerate(BODY):
        pa, pb = J[:, ix[a]], J[:, ix[b]]
        d = pb - pa
        L2 = np.maximum(np.sum(d * d, axis=-1), 1e-12)[:, None]
        s = np.clip(np.einsum("nj,nmj->nm", d, X - pa[:, None]) / L2, 0, 1)
        near = pa[:, None] + s[..., None] * d[:, None]
        dist = np.linalg.norm(X - near, axis=-1)                    # (n, M)
        r_at = ra + s * (rb - ra)
        on = np.median(dist - r_at, axis=0) < 2.5 * marker_radius   # markers that sit here
        if not on.any():
            continue
        allowed = np.percentile(dist[:, on] - margin * marker_radius, 2, axis=0)
        ratio = allowed / np.median(r_at[:, on], axis=0)
        out[k] = float(np.clip(ratio.min(), 0.35, 1.0))
    return out


# ---------------------------------------------------------------------------------------------
# trouble


@dataclass
class Trouble:
    """What goes wrong in a condition.

    noise : sensor noise, 8-bit units (read noise; shot noise grows with brightness)
    blur_shutter : exposure as a fraction of the frame interval (0 = none), sampled by
        ``blur_samples`` sub-frame renders
    lighting : per-view gain and white-balance spread (0 = identical views)
    codec, crf, qscale : the encoding of the videos
    occluder : a second, marker-less body walking around the dancer
    similar : paint the two closest differently-coloured markers almost alike
    """

    noise: float = 0.0
    blur_shutter: float = 0.0
    blur_samples: int = 5
    lighting: float = 0.0
    codec: str = "libx264"
    crf: int = 12
    qscale: int = 3
    occluder: bool = False
    similar: bool = False


def view_lighting(n_views: int, spread: float, seed: int = 7) -> np.ndarray:
    """Per-view RGB gains ``(N, 3)``: exposure 1 +- spread and a white-balance tilt."""
    rng = np.random.default_rng(seed)
    g = np.ones((n_views, 3))
    if spread:
        for v in range(n_views):
            gain = 1.0 + rng.uniform(-spread, spread)
            tilt = rng.uniform(-0.5 * spread, 0.5 * spread)
            g[v] = gain * np.array([1 + tilt, 1.0, 1 - tilt])
    return g


_GAMMA = (np.linspace(0.0, 1.0, 4096) ** (1 / 1.8) * 255.0).astype(np.float32)


def to_bgr8(rgb: np.ndarray, gain: np.ndarray, noise: float, rng=None) -> np.ndarray:
    """Linear RGB float -> BGR uint8 with a view's gain, display gamma and sensor noise (read
    noise ``noise`` levels plus shot noise growing with the level; OpenCV's generator, seed it
    with ``cv2.setRNGSeed`` for repeatable noise)."""
    g = np.asarray(gain, np.float32)[::-1] * 4095.0
    idx = np.clip(rgb[..., ::-1] * g, 0, 4095).astype(np.uint16)
    x = _GAMMA[idx]
    if noise:
        n = np.empty_like(x)
        cv2.randn(n, 0.0, 1.0)
        x += n * np.sqrt(noise * noise + 0.05 * x)
    return np.clip(x + 0.5, 0, 255).astype(np.uint8)
