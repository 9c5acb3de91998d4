"""Camera calibration: the pinhole-with-distortion model of thesis §3.1.1, its files, and
``capture calibrate`` from checkerboard or ChArUco videos (OpenCV).

Every camera is OpenCV's model: intrinsics ``K`` (3, 3) in pixels, distortion ``dist``
(k1, k2, p1, p2[, k3, ...]) and extrinsics ``R`` (3, 3), ``t`` (3,) in metres mapping a world
point ``X`` to camera coordinates ``R X + t`` (x right, y down, z forward).  A
:class:`Calibration` also records which world axis points **up** (:data:`UP_AXES`: ``"+z"``
for a lab frame; ``"-z"`` when the world is a calibration board lying face up, OpenCV's board
Z pointing into the board), so that tracked markers can be written in livedance's Y-up
convention.

Files (YAML or JSON, chosen by the extension) hold the same fields::

    {"livedance_calibration": 1, "up": "+z",
     "cameras": [{"name": "cam0", "image_size": [640, 480],
                  "K": [[fx, 0, cx], [0, fy, cy], [0, 0, 1]], "dist": [k1, k2, p1, p2, k3],
                  "rvec": [rx, ry, rz], "tvec": [tx, ty, tz], "rms_px": 0.21}]}

YAML is written and read with OpenCV's ``cv2.FileStorage`` (matrices as ``!!opencv-matrix``),
the format OpenCV's own calibration samples use; ``R`` (3, 3) may replace ``rvec``, and the
OpenCV sample names ``camera_matrix`` / ``distortion_coefficients`` / ``image_width`` /
``image_height`` are accepted too.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from livedance.errors import LivedanceError, atomic_write_bytes, check_readable_file

CALIBRATION_VERSION = 1

#: World "up" axes a calibration may declare, as unit vectors.
UP_AXES = {
    "+x": (1.0, 0.0, 0.0), "-x": (-1.0, 0.0, 0.0),
    "+y": (0.0, 1.0, 0.0), "-y": (0.0, -1.0, 0.0),
    "+z": (0.0, 0.0, 1.0), "-z": (0.0, 0.0, -1.0),
}

#: Proper rotations taking each up axis onto livedance's +Y (Y up); for ``+z`` this is the
#: lab-to-livedance map of :mod:`livedance.data.c3d` ((x, y, z) -> (x, z, -y)).
_TO_YUP = {
    "+y": np.eye(3),
    "-y": np.array([[1.0, 0, 0], [0, -1, 0], [0, 0, -1]]),
    "+z": np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]]),
    "-z": np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]]),
    "+x": np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]]),
    "-x": np.array([[0.0, 1, 0], [-1, 0, 0], [0, 0, 1]]),
}


@dataclass
class Camera:
    """One calibrated camera (OpenCV pinhole model with lens distortion).

    Parameters
    ----------
    name : str
    image_size : tuple (width, height), pixels
    K : ndarray, shape (3, 3), pixels
    dist : ndarray, shape (k,), OpenCV distortion coefficients (k1, k2, p1, p2[, k3, ...])
    R : ndarray, shape (3, 3), world -> camera rotation
    t : ndarray, shape (3,), metres, world -> camera translation
    rms_px : float, calibration reprojection error (RMS, pixels), NaN when unknown
    """

    name: str
    image_size: tuple[int, int]
    K: np.ndarray
    dist: np.ndarray
    R: np.ndarray
    t: np.ndarray
    rms_px: float = float("nan")

    def __post_init__(self) -> None:
        self.K = np.asarray(self.K, float).reshape(3, 3)
        self.dist = np.asarray(self.dist, float).ravel()
        self.R = np.asarray(self.R, float).reshape(3, 3)
        self.t = np.asarray(self.t, float).ravel()
        self.image_size = (int(self.image_size[0]), int(self.image_size[1]))

    @property
    def rvec(self) -> np.ndarray:
        """Rodrigues vector of :attr:`R`, shape (3,)."""
        return cv2.Rodrigues(self.R)[0].ravel()

    @property
    def centre(self) -> np.ndarray:
        """Optical centre in the world, shape (3,), metres."""
        return -self.R.T @ self.t

    @property
    def focal(self) -> float:
        """Mean focal length, pixels."""
        return float(0.5 * (self.K[0, 0] + self.K[1, 1]))

    def to_camera(self, X: np.ndarray) -> np.ndarray:
        """World points ``(n, 3)`` m -> camera coordinates ``(n, 3)`` m."""
        return np.asarray(X, float) @ self.R.T + self.t

    def project(self, X: np.ndarray) -> np.ndarray:
        """World points ``(n, 3)`` m -> distorted pixels ``(n, 2)`` (NaN behind the camera)."""
        X = np.asarray(X, float).reshape(-1, 3)
        if len(X) == 0:
            return np.zeros((0, 2))
        uv = cv2.projectPoints(X, self.rvec, self.t, self.K, self.dist)[0].reshape(-1, 2)
        uv[self.to_camera(X)[:, 2] <= 1e-6] = np.nan
        return uv

    def normalise(self, uv: np.ndarray) -> np.ndarray:
        """Distorted pixels ``(n, 2)`` -> undistorted normalised image coordinates ``(n, 2)``
        (``x / z``, ``y / z`` of the camera-frame ray)."""
        uv = np.asarray(uv, float).reshape(-1, 1, 2)
        if len(uv) == 0:
            return np.zeros((0, 2))
        return cv2.undistortPoints(uv, self.K, self.dist).reshape(-1, 2)


@dataclass
class Calibration:
    """A synchronised rig of calibrated cameras and the world's up axis (see module doc)."""

    cameras: list[Camera]
    up: str = "+z"
    source: Path | None = None
    info: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.up not in UP_AXES:
            raise LivedanceError(f"{self.source or 'calibration'}: 'up' must be one of "
                                 f"{', '.join(UP_AXES)} (got {self.up!r})")

    def __len__(self) -> int:
        return len(self.cameras)

    def __getitem__(self, i: int) -> Camera:
        return self.cameras[i]

    def __iter__(self):
        return iter(self.cameras)

    @property
    def to_yup(self) -> np.ndarray:
        """Rotation ``(3, 3)`` taking this world frame to livedance's Y-up frame."""
        return _TO_YUP[self.up]


# ---------------------------------------------------------------------------------------------
# files


def _camera_dict(c: Camera) -> dict:
    return {"name": c.name, "image_size": list(c.image_size), "K": c.K.tolist(),
            "dist": c.dist.tolist(), "rvec": c.rvec.tolist(), "tvec": c.t.tolist(),
            "rms_px": None if not np.isfinite(c.rms_px) else round(float(c.rms_px), 4)}


def calibration_bytes(calib: Calibration, fmt: str) -> bytes:
    """Serialise ``calib`` as ``"json"`` or ``"yaml"`` (OpenCV FileStorage YAML)."""
    if fmt == "json":
        doc = {"livedance_calibration": CALIBRATION_VERSION, "up": calib.up,
               "cameras": [_camera_dict(c) for c in calib.cameras]}
        if calib.info:
            doc["info"] = calib.info
        return (json.dumps(doc, indent=1) + "\n").encode()
    fs = cv2.FileStorage("calibration.yaml", cv2.FILE_STORAGE_WRITE | cv2.FILE_STORAGE_MEMORY)
    fs.write("livedance_calibration", CALIBRATION_VERSION)
    fs.write("up", calib.up)
    fs.startWriteStruct("cameras", cv2.FILE_NODE_SEQ)
    for c in calib.cameras:
        fs.startWriteStruct("", cv2.FILE_NODE_MAP)
        fs.write("name", c.name)
        fs.write("image_width", int(c.image_size[0]))
        fs.write("image_height", int(c.image_size[1]))
        fs.write("K", c.K)
        fs.write("dist", c.dist.reshape(1, -1))
        fs.write("rvec", c.rvec.reshape(3, 1))
        fs.write("tvec", c.t.reshape(3, 1))
        if np.isfinite(c.rms_px):
            fs.write("rms_px", float(c.rms_px))
        fs.endWriteStruct()
    fs.endWriteStruct()
    return fs.releaseAndGetString().encode()


def write_calibration(path: str | os.PathLike, calib: Calibration) -> Path:
    """Write ``calib`` atomically as YAML (``.yaml``/``.yml``) or JSON (``.json``)."""
    p = Path(path)
    fmt = _format_of(p)
    atomic_write_bytes(p, calibration_bytes(calib, fmt))
    return p


def _format_of(p: Path) -> str:
    ext = p.suffix.lower()
    if ext in (".yaml", ".yml"):
        return "yaml"
    if ext == ".json":
        return "json"
    raise LivedanceError(f"{p}: calibration files are .yaml, .yml or .json")


def _matrix(v, shape, where: str, key: str) -> np.ndarray:
    try:
        if isinstance(v, dict) and "data" in v:  # OpenCV FileStorage JSON matrix
            v = v["data"]
        a = np.asarray(v, float)
        if shape is not None:
            a = a.reshape(shape)
    except (TypeError, ValueError):
        raise LivedanceError(f"{where}: '{key}' must be numbers of shape {shape}") from None
    if not np.all(np.isfinite(a)):
        raise LivedanceError(f"{where}: '{key}' holds non-finite values")
    return a


def _first(d: dict, *keys):
    for k in keys:
        if k in d and d[k] is not None:
            return k, d[k]
    return None, None


def _camera_from_dict(d: dict, where: str, index: int) -> Camera:
    if not isinstance(d, dict):
        raise LivedanceError(f"{where}: expected an object")
    kk, K = _first(d, "K", "camera_matrix", "intrinsics")
    if K is None:
        raise LivedanceError(f"{where}: missing 'K' (camera matrix)")
    K = _matrix(K, (3, 3), where, kk)
    if K[0, 0] <= 0 or K[1, 1] <= 0:
        raise LivedanceError(f"{where}: focal lengths in 'K' must be positive")
    kd, dist = _first(d, "dist", "distortion_coefficients", "D")
    dist = np.zeros(5) if dist is None else _matrix(dist, None, where, kd).ravel()
    if len(dist) not in (0, 4, 5, 8, 12, 14):
        raise LivedanceError(f"{where}: '{kd}' must hold 4, 5, 8, 12 or 14 coefficients")
    kr, rv = _first(d, "rvec", "rotation_vector")
    kR, Rm = _first(d, "R", "rotation_matrix", "rotation")
    if rv is not None:
        R = cv2.Rodrigues(_matrix(rv, (3, 1), where, kr))[0]
    elif Rm is not None:
        R = _matrix(Rm, (3, 3), where, kR)
        if abs(np.linalg.det(R) - 1.0) > 1e-3 or np.abs(R @ R.T - np.eye(3)).max() > 1e-3:
            raise LivedanceError(f"{where}: '{kR}' is not a rotation matrix")
    else:
        raise LivedanceError(f"{where}: missing 'rvec' or 'R' (extrinsic rotation)")
    kt, t = _first(d, "tvec", "t", "T", "translation")
    if t is None:
        raise LivedanceError(f"{where}: missing 'tvec' (extrinsic translation, m)")
    t = _matrix(t, (3,), where, kt)
    size = d.get("image_size") or d.get("size")
    if size is None and "image_width" in d and "image_height" in d:
        size = [d["image_width"], d["image_height"]]
    if size is None:
        raise LivedanceError(f"{where}: missing 'image_size' [width, height]")
    size = _matrix(size, (2,), where, "image_size")
    if np.any(size < 1):
        raise LivedanceError(f"{where}: 'image_size' must be positive")
    rms = d.get("rms_px")
    return Camera(str(d.get("name") or f"cam{index}"), (int(size[0]), int(size[1])), K, dist,
                  R, t, float(rms) if isinstance(rms, (int, float)) else float("nan"))


def _fs_to_python(node):
    """An OpenCV FileNode -> plain Python (dicts, lists, numbers, strings, arrays)."""
    if node.isMap():
        if node.keys() and set(node.keys()) >= {"rows", "cols", "data"}:
            return node.mat()
        return {k: _fs_to_python(node.getNode(k)) for k in node.keys()}
    if node.isSeq():
        return [_fs_to_python(node.at(i)) for i in range(node.size())]
    if node.isString():
        return node.string()
    if node.isInt():
        return int(node.real())
    if node.isReal():
        return float(node.real())
    if node.type() == cv2.FILE_NODE_NONE:
        return None
    mat = node.mat()
    return mat


def read_calibration(path: str | os.PathLike) -> Calibration:
    """Read a calibration file (YAML or JSON, see the module doc).

    Raises :class:`LivedanceError` naming the file and the problem when it is unreadable,
    malformed, or holds no camera.
    """
    p = check_readable_file(path)
    fmt = _format_of(p)
    if fmt == "json":
        try:
            doc = json.loads(p.read_text(encoding="utf-8"))
        except (UnicodeDecodeError, ValueError) as exc:
            raise LivedanceError(f"{p}: not valid JSON ({exc})") from exc
    else:
        try:
            text = p.read_text(encoding="utf-8")
            if not text.lstrip().startswith("%YAML"):
                text = "%YAML:1.0\n" + text
            fs = cv2.FileStorage(text, cv2.FILE_STORAGE_READ | cv2.FILE_STORAGE_MEMORY)
            doc = _fs_to_python(fs.root())
            fs.release()
        except (UnicodeDecodeError, cv2.error, SystemError) as exc:  # cv2 wraps parse errors
            msg = str(exc).strip().splitlines()[-1] if str(exc).strip() else type(exc).__name__
            raise LivedanceError(f"{p}: not a readable YAML calibration ({msg})") from exc
    if not isinstance(doc, dict):
        raise LivedanceError(f"{p}: expected a mapping at the top level")
    cams = doc.get("cameras")
    if isinstance(cams, dict):  # a single camera written as a mapping
        cams = [cams]
    if not isinstance(cams, list) or not cams:
        raise LivedanceError(f"{p}: no 'cameras' list")
    cameras = [_camera_from_dict(c, f"{p}: cameras[{i}]", i) for i, c in enumerate(cams)]
    names = [c.name for c in cameras]
    if len(set(names)) != len(names):
        raise LivedanceError(f"{p}: camera names are not unique ({', '.join(names)})")
    up = doc.get("up", "+z")
    if up not in UP_AXES:
        raise LivedanceError(f"{p}: 'up' must be one of {', '.join(UP_AXES)} (got {up!r})")
    info = doc.get("info") if isinstance(doc.get("info"), dict) else {}
    return Calibration(cameras, up, p, info)


# ---------------------------------------------------------------------------------------------
# calibration from board videos


_CHARUCO: dict = {}  # (board geometry) -> (CharucoBoard, CharucoDetector), built once


@dataclass
class Board:
    """A calibration board.

    Parameters
    ----------
    kind : ``"checkerboard"`` or ``"charuco"``
    cols, rows : int, checkerboard: inner corners across and down; ChArUco: squares
    square : float, side of a square, metres
    marker : float, ChArUco: side of an ArUco marker, metres
    dictionary : str, ChArUco: OpenCV dictionary name, e.g. ``"DICT_4X4_50"``
    """

    kind: str = "checkerboard"
    cols: int = 9
    rows: int = 6
    square: float = 0.025
    marker: float = 0.018
    dictionary: str = "DICT_4X4_50"

    def __post_init__(self) -> None:
        if self.kind not in ("checkerboard", "charuco"):
            raise LivedanceError(f"board: kind must be checkerboard or charuco, got {self.kind}")
        if self.cols < 2 or self.rows < 2:
            raise LivedanceError("board: needs at least 2 x 2 corners/squares")
        if self.kind == "checkerboard" and self.cols % 2 == self.rows % 2:
            raise LivedanceError(
                f"board: a {self.cols} x {self.rows} checkerboard looks the same turned half "
                f"round, so its corners cannot be ordered; use one even and one odd count of "
                f"inner corners (e.g. 9 x 6)")
        if not self.square > 0 or (self.kind == "charuco" and not 0 < self.marker < self.square):
            raise LivedanceError("board: square (and marker < square) sizes must be positive")

    def object_points(self) -> np.ndarray:
        """Checkerboard inner corners in the board frame, shape (rows*cols, 3), metres."""
        g = np.mgrid[0:self.cols, 0:self.rows].T.reshape(-1, 2) * self.square
        return np.hstack([g, np.zeros((len(g), 1))]).astype(np.float32)

    def charuco(self):
        """The OpenCV ``CharucoBoard`` of this board (ChArUco boards only)."""
        name = self.dictionary.upper()
        if not hasattr(cv2.aruco, name):
            raise LivedanceError(f"board: unknown ArUco dictionary {self.dictionary}")
        d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, name))
        return cv2.aruco.CharucoBoard((self.cols, self.rows), self.square, self.marker, d)

    def detect(self, gray: np.ndarray):
        """Board corners in one grey image: ``(object points (k, 3), image points (k, 2))``
        or ``None`` when the board is not found (ChArUco: fewer than 6 corners)."""
        if self.kind == "checkerboard":
            flags = cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_EXHAUSTIVE
            ok, corners = cv2.findChessboardCornersSB(gray, (self.cols, self.rows), flags)
            if not ok:
                return None
            return self.object_points(), corners.reshape(-1, 2).astype(np.float32)
        key = (self.cols, self.rows, self.square, self.marker, self.dictionary)
        if key not in _CHARUCO:
            b = self.charuco()
            _CHARUCO[key] = (b, cv2.aruco.CharucoDetector(b))
        board, det = _CHARUCO[key]
        cc, ci, _, _ = det.detectBoard(gray)
        if ci is None or len(ci) < 6:
            return None
        obj, img = board.matchImagePoints(cc, ci)
        if obj is None or len(obj) < 6:
            return None
        return obj.reshape(-1, 3).astype(np.float32), img.reshape(-1, 2).astype(np.float32)


@dataclass
class CalibrationReport:
    """What :func:`calibrate_views` measured: per camera the frames used, the intrinsic RMS
    reprojection error (px) and the extrinsic RMS at the origin frame (px)."""

    frames_used: list[int]
    intrinsic_rms_px: list[float]
    extrinsic_rms_px: list[float]
    origin_frame: int

    def lines(self, names: list[str]) -> list[str]:
        """One printable line per camera of ``names`` (in calibration order)."""
        return [f"{n}: {k} board views, reprojection error {a:.3f} px (intrinsics), "
                f"{b:.3f} px (extrinsics at frame {self.origin_frame})"
                for n, k, a, b in zip(names, self.frames_used, self.intrinsic_rms_px,
                                      self.extrinsic_rms_px)]


def calibrate_views(detections: list[dict[int, tuple[np.ndarray, np.ndarray]]],
                    sizes: list[tuple[int, int]], names: list[str] | None = None,
                    origin_frame: int | None = None, up: str = "-z", max_views: int = 40,
                    where: list[str] | None = None) -> tuple[Calibration, CalibrationReport]:
    """Calibrate N synchronised cameras from board detections.

    Parameters
    ----------
    detections : list of N dicts ``{frame index: (object points (k, 3) m, image points
        (k, 2) px)}``, one per camera
    sizes : list of N ``(width, height)``, pixels
    origin_frame : the synchronised frame whose board pose defines the world frame (origin at
        the board's first corner, X along its first row); default the first frame in which every
        camera sees the board
    up : the board axis pointing up at the origin frame: ``"-z"`` for a board lying face up on
        the floor (OpenCV's board Z points into the board)
    max_views : at most this many board views per camera (evenly spread) for the intrinsics

    Returns the :class:`Calibration` and a :class:`CalibrationReport`.
    """
    n = len(detections)
    names = names or [f"cam{i}" for i in range(n)]
    where = where or names
    common = set(detections[0])
    for d in detections[1:]:
        common &= set(d)
    if origin_frame is None:
        if not common:
            raise LivedanceError(f"{', '.join(map(str, where))}: no frame in which every camera "
                                 f"sees the board (needed to place the cameras in one frame)")
        origin_frame = min(common)
    cams, used, rms_in, rms_ex = [], [], [], []
    for i, (det, size) in enumerate(zip(detections, sizes)):
        if origin_frame not in det:
            raise LivedanceError(f"{where[i]}: the board is not found at the origin frame "
                                 f"{origin_frame}")
        keys = sorted(det)
        if len(keys) < 3:
            raise LivedanceError(f"{where[i]}: the board is found in only {len(keys)} frame(s); "
                                 f"need at least 3 views of it at different angles")
        if len(keys) > max_views:
            keys = [keys[int(round(j))] for j in np.linspace(0, len(keys) - 1, max_views)]
        obj = [det[k][0].astype(np.float32) for k in keys]
        img = [det[k][1].astype(np.float32).reshape(-1, 1, 2) for k in keys]
        flags = cv2.CALIB_FIX_K3
        rms, K, dist, _, _ = cv2.calibrateCamera(obj, img, tuple(size), None, None, flags=flags)
        o, m = det[origin_frame]
        ok, rvec, tvec = cv2.solvePnP(o, m, K, dist, flags=cv2.SOLVEPNP_ITERATIVE)
        if not ok:
            raise LivedanceError(f"{where[i]}: cannot solve the board pose at frame "
                                 f"{origin_frame}")
        proj = cv2.projectPoints(o, rvec, tvec, K, dist)[0].reshape(-1, 2)
        ex = float(np.sqrt(np.mean(np.sum((proj - m.reshape(-1, 2)) ** 2, axis=1))))
        cams.append(Camera(names[i], size, K, dist.ravel(), cv2.Rodrigues(rvec)[0], tvec.ravel(),
                           float(rms)))
        used.append(len(keys))
        rms_in.append(float(rms))
        rms_ex.append(ex)
    calib = Calibration(cams, up, info={"origin_frame": int(origin_frame)})
    return calib, CalibrationReport(used, rms_in, rms_ex, int(origin_frame))
