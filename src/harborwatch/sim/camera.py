"""The drone's camera: a pinhole over time, and the homography of the water plane.

World frame: x east, y south (down on screen), z DOWN into the water (right-handed: x × y = z); the water
is the plane z = 0 and the drone flies at z = -altitude.  Camera frame (OpenCV): x right, y down, z along
the optical axis.  A nadir camera with zero yaw and tilt has the camera axes equal to the world axes, so it
maps world to image by a scale (1 / gsd) and an offset: image +x = east, image +y = south.

Orientation: camera-to-world rotation ``Rz(yaw) @ Rx(pitch) @ Ry(roll)``; yaw turns the camera about the
vertical (the image content turns by -yaw), pitch and roll tilt the optical axis off the vertical so the
image plane is not parallel to the water.

Pixel convention: integer pixel coordinates are pixel CENTRES (OpenCV's ``cv2.fillPoly``); the principal
point is the image centre ``((W - 1) / 2, (H - 1) / 2)``.  Everyone rasterises outlines with
:func:`fill_outline` (``cv2.fillPoly``, 8-connected, no antialias, :data:`FILL_SHIFT` fractional bits).

>>> cam = Camera.nadir(1280, 720, centre=(0.0, 0.0), gsd=0.5)
>>> cam.project(np.array([[0.0, 0.0], [10.0, 0.0]]), 0.0).round(6).tolist()
[[639.5, 359.5], [659.5, 359.5]]
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

__all__ = ["CameraPath", "Camera", "FILL_SHIFT", "fill_points", "fill_outline"]

#: Fractional bits used when rasterising projected outlines with cv2.fillPoly (1/16 px).
FILL_SHIFT = 4

_POSE = ("x", "y", "altitude", "yaw", "pitch", "roll")


@dataclass(frozen=True)
class CameraPath:
    """Closed-form camera pose over time: a linear drift plus a sum of sinusoidal jitter terms.

    ``pose0``: ``(x m, y m, altitude m, yaw rad, pitch rad, roll rad)`` at t = 0; ``rate``: their time
    derivatives (m/s, rad/s); ``jitter``: (J, 6) amplitudes, ``freq`` (J,) Hz, ``phase`` (J, 6) rad, so
    ``pose(t) = pose0 + rate t + sum_j jitter[j] * sin(2 pi freq[j] t + phase[j])``.  A still camera has
    zero rates and no jitter; a hovering one jitters; a flying one also drifts (translation, yaw,
    altitude change).
    """

    pose0: tuple
    rate: tuple = (0.0,) * 6
    jitter: tuple = ()
    freq: tuple = ()
    phase: tuple = ()

    def __post_init__(self) -> None:
        p0 = np.asarray(self.pose0, dtype=np.float64)
        if p0.shape != (6,) or not np.isfinite(p0).all():
            raise ValueError(f"camera pose0 must be 6 finite numbers {_POSE}, got {self.pose0}")
        if p0[2] <= 0:
            raise ValueError(f"camera altitude must be > 0 m, got {p0[2]}")
        for name in ("rate", "jitter", "freq", "phase"):
            a = np.asarray(getattr(self, name), dtype=np.float64)
            if not np.isfinite(a).all():
                raise ValueError(f"camera path {name} must be finite")

    def pose(self, t: float) -> np.ndarray:
        """(6,) pose at ``t`` s: x, y, altitude (m), yaw, pitch, roll (rad)."""
        p = np.asarray(self.pose0, dtype=np.float64) + np.asarray(self.rate, dtype=np.float64) * t
        if len(self.freq):
            amp = np.asarray(self.jitter, dtype=np.float64).reshape(-1, 6)
            f = np.asarray(self.freq, dtype=np.float64).reshape(-1, 1)
            ph = np.asarray(self.phase, dtype=np.float64).reshape(-1, 6)
            p = p + (amp * np.sin(2 * np.pi * f * t + ph)).sum(axis=0)
        return p

    def to_dict(self) -> dict[str, Any]:
        return {"pose0": [float(v) for v in self.pose0], "rate": [float(v) for v in self.rate],
                "jitter": np.asarray(self.jitter, float).reshape(-1, 6).tolist(),
                "freq": [float(v) for v in self.freq],
                "phase": np.asarray(self.phase, float).reshape(-1, 6).tolist(),
                "pose_fields": list(_POSE)}

    @classmethod
    def from_dict(cls, d: dict) -> "CameraPath":
        return cls(tuple(d["pose0"]), tuple(d.get("rate", (0.0,) * 6)),
                   tuple(map(tuple, d.get("jitter", []))), tuple(d.get("freq", [])),
                   tuple(map(tuple, d.get("phase", []))))


def _rotation(yaw: float, pitch: float, roll: float) -> np.ndarray:
    """World-to-camera rotation (3, 3) for the camera-to-world rotation Rz(yaw) Rx(pitch) Ry(roll)."""
    cy, sy = math.cos(yaw), math.sin(yaw)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cr, sr = math.cos(roll), math.sin(roll)
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cp, -sp], [0.0, sp, cp]])
    ry = np.array([[cr, 0.0, sr], [0.0, 1.0, 0.0], [-sr, 0.0, cr]])
    return (rz @ rx @ ry).T


@dataclass(frozen=True)
class Camera:
    """Pinhole camera over time: ``width`` x ``height`` px, horizontal field of view ``fov_deg``, square
    pixels, principal point at the image centre, no distortion, pose from ``path``.

    >>> cam = Camera.nadir(1280, 720, centre=(100.0, 50.0), gsd=0.25)
    >>> round(cam.gsd(0.0), 12), round(float(cam.path.pose0[2]), 3)
    (0.25, 228.504)
    """

    width: int
    height: int
    fov_deg: float
    path: CameraPath
    meta: dict = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        if int(self.width) < 16 or int(self.height) < 16:
            raise ValueError(f"image size must be at least 16 x 16 px, got {self.width} x {self.height}")
        if not (1.0 <= float(self.fov_deg) <= 170.0):
            raise ValueError(f"horizontal field of view must be in [1, 170] degrees, got {self.fov_deg}")
        object.__setattr__(self, "width", int(self.width))
        object.__setattr__(self, "height", int(self.height))

    # -- construction ------------------------------------------------------------------------------
    @property
    def focal(self) -> float:
        """Focal length in px."""
        return (self.width / 2) / math.tan(math.radians(self.fov_deg) / 2)

    @classmethod
    def altitude_for_gsd(cls, width: int, fov_deg: float, gsd: float) -> float:
        """Altitude (m) at which a nadir camera sees ``gsd`` m/px."""
        return gsd * (width / 2) / math.tan(math.radians(fov_deg) / 2)

    @classmethod
    def nadir(cls, width: int, height: int, centre: tuple[float, float], gsd: float, fov_deg: float = 70.0,
              yaw: float = 0.0) -> "Camera":
        """A still camera looking straight down at ``centre`` (m) with ``gsd`` m/px."""
        if not (math.isfinite(gsd) and gsd > 0):
            raise ValueError(f"gsd must be a positive number of m/px, got {gsd}")
        alt = cls.altitude_for_gsd(width, fov_deg, gsd)
        return cls(width, height, fov_deg, CameraPath((float(centre[0]), float(centre[1]), alt, yaw, 0.0, 0.0)))

    # -- geometry ----------------------------------------------------------------------------------
    @property
    def intrinsics(self) -> np.ndarray:
        f = self.focal
        return np.array([[f, 0.0, (self.width - 1) / 2], [0.0, f, (self.height - 1) / 2], [0.0, 0.0, 1.0]])

    def pose(self, t: float) -> np.ndarray:
        """(6,) x, y, altitude (m), yaw, pitch, roll (rad) at ``t`` s."""
        return self.path.pose(float(t))

    def homography(self, t: float) -> np.ndarray:
        """(3, 3) world ``(x, y, 1)`` on the water (m) -> pixel ``(u, v, 1)`` (homogeneous) at ``t`` s."""
        x, y, alt, yaw, pitch, roll = self.pose(t)
        r = _rotation(yaw, pitch, roll)
        # camera centre C = (x, y, -alt); water point X = (X, Y, 0): K R (X - C) = K R [e1 e2 -C] (X, Y, 1)
        m = np.column_stack([r[:, 0], r[:, 1], -r @ np.array([x, y, -alt])])
        h = self.intrinsics @ m
        return h / h[2, 2]

    def project(self, pts, t: float) -> np.ndarray:
        """World points (..., 2) m on the water -> pixels (..., 2) at ``t`` s (float64)."""
        p = np.asarray(pts, dtype=np.float64)
        h = self.homography(t)
        q = p @ h[:, :2].T + h[:, 2]
        return q[..., :2] / q[..., 2:3]

    def unproject(self, px, t: float) -> np.ndarray:
        """Pixels (..., 2) -> world points (..., 2) m on the water at ``t`` s."""
        p = np.asarray(px, dtype=np.float64)
        h = np.linalg.inv(self.homography(t))
        q = p @ h[:, :2].T + h[:, 2]
        return q[..., :2] / q[..., 2:3]

    def gsd(self, t: float) -> float:
        """Ground sample distance (m/px) at the image centre: sqrt of the area of one pixel on the water."""
        c = np.array([(self.width - 1) / 2, (self.height - 1) / 2])
        d = 0.5
        q = self.unproject(np.array([c + [-d, 0], c + [d, 0], c + [0, -d], c + [0, d]]), t)
        jx, jy = (q[1] - q[0]) / (2 * d), (q[3] - q[2]) / (2 * d)
        return float(math.sqrt(abs(jx[0] * jy[1] - jx[1] * jy[0])))

    def footprint(self, t: float, margin_px: float = 0.0) -> np.ndarray:
        """(4, 2) world corners (m) of the image (shrunk by ``margin_px``) on the water at ``t`` s."""
        w, h, m = self.width, self.height, margin_px
        corners = np.array([[-0.5 + m, -0.5 + m], [w - 0.5 - m, -0.5 + m], [w - 0.5 - m, h - 0.5 - m],
                            [-0.5 + m, h - 0.5 - m]])
        return self.unproject(corners, t)

    def to_dict(self) -> dict[str, Any]:
        return {"width": self.width, "height": self.height, "fov_deg": float(self.fov_deg),
                "focal_px": self.focal, "path": self.path.to_dict(), **self.meta}


def fill_points(px: np.ndarray) -> np.ndarray:
    """Pixel polygon (K, 2) float -> int32 (K, 2) fixed-point points for ``cv2.fillPoly(shift=FILL_SHIFT)``."""
    return np.round(np.asarray(px, dtype=np.float64) * (1 << FILL_SHIFT)).astype(np.int32)


def fill_outline(img: np.ndarray, px: np.ndarray, value, offset=(0, 0)) -> np.ndarray:
    """Rasterise the polygon ``px`` (K, 2) (pixel coordinates, minus ``offset`` (x0, y0)) into ``img`` in
    place with ``value``: the project's one convention (cv2.fillPoly, 8-connected, no antialias,
    :data:`FILL_SHIFT`).  Returns ``img``."""
    pts = fill_points(np.asarray(px, dtype=np.float64) - np.asarray(offset, dtype=np.float64))
    cv2.fillPoly(img, [pts], value, lineType=cv2.LINE_8, shift=FILL_SHIFT)
    return img
