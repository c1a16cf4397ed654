"""Camera-motion compensation: image motion between frames from the static scene.

A hovering or flying drone moves the whole image; a vessel's velocity must be measured against the water,
not the image.  :class:`CameraMotion` estimates, for each new frame, the similarity transform (rotation,
uniform scale, translation; 2 x 3 matrix) that maps the previous image onto the current one, from corners of
the static scene (quays, moored vessels, land):

1. corners (``cv2.goodFeaturesToTrack``) in the previous frame, on textured pixels only (local grey-level
   std above ``min_texture``, which leaves out flat and mottled dark water) and outside the masked boxes (the
   moving vessels, dilated to cover their wakes);
2. pyramidal Lucas-Kanade flow to the current frame (``cv2.calcOpticalFlowPyrLK``), kept where the backward
   flow returns within ``max_fb_error`` px;
3. RANSAC similarity fit (``cv2.estimateAffinePartial2D``); identity with ``ok=False`` when fewer than
   ``min_inliers`` corners agree (featureless water, a blank or changed frame).

Work is done on a grey image scaled to at most ``max_side`` px; the transform is returned in full-image px.
:func:`transform_boxes` moves oriented boxes through such a transform and :func:`linear_part` gives the
rotation-and-scale used on velocities.

Example::

    >>> import numpy as np
    >>> A = np.array([[1.0, 0.0, 5.0], [0.0, 1.0, -2.0], [0.0, 0.0, 1.0]])
    >>> transform_boxes(np.array([[10.0, 10.0, 8.0, 2.0, 0.0]]), A).round(3).tolist()
    [[15.0, 8.0, 8.0, 2.0, 0.0]]
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .kalman import wrap_angle


@dataclass(frozen=True)
class CMCParams:
    """Settings of :class:`CameraMotion` (px of the full image unless said otherwise)."""

    max_side: int = 640          # work image's longest side, px
    max_corners: int = 400
    quality: float = 0.01        # goodFeaturesToTrack quality level
    min_distance: float = 8.0    # between corners, px of the work image
    min_texture: float = 4.0     # local grey std (0-255) a corner's neighbourhood needs
    texture_window: int = 9      # px of the work image
    box_dilate: float = 1.4      # masked boxes grow by this factor (wakes, blur)
    max_fb_error: float = 1.0    # forward-backward flow consistency, px of the work image
    ransac_px: float = 1.5       # RANSAC reprojection threshold, px of the full image
    min_inliers: int = 12


def as_3x3(A: np.ndarray) -> np.ndarray:
    """A 2 x 3 affine matrix as a 3 x 3 homogeneous one (3 x 3 returned as a float copy)."""
    A = np.asarray(A, dtype=np.float64)
    if A.shape == (3, 3):
        return A.copy()
    out = np.eye(3)
    out[:2] = A
    return out


def linear_part(A: np.ndarray) -> np.ndarray:
    """The 2 x 2 rotation-and-scale part of an affine transform (2 x 3 or 3 x 3)."""
    return np.asarray(A, dtype=np.float64)[:2, :2].copy()


def transform_boxes(boxes: np.ndarray, A: np.ndarray) -> np.ndarray:
    """Oriented boxes ``(N, 5)`` mapped through the similarity ``A`` (2 x 3 or 3 x 3); returns ``(N, 5)``.

    Centres go through ``A``; sizes scale by ``sqrt(|det|)`` of its linear part; angles turn by its rotation
    and are wrapped into ``[-π/2, π/2)``.
    """
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 5)
    A = as_3x3(A)
    out = boxes.copy()
    out[:, :2] = boxes[:, :2] @ A[:2, :2].T + A[:2, 2]
    s = np.sqrt(abs(np.linalg.det(A[:2, :2])))
    out[:, 2:4] = boxes[:, 2:4] * s
    out[:, 4] = wrap_angle(boxes[:, 4] + np.arctan2(A[1, 0], A[0, 0]))
    return out


def _box_mask(shape: tuple[int, int], boxes: np.ndarray, scale: float, dilate: float) -> np.ndarray:
    """uint8 mask of the work image, 255 everywhere except inside the (scaled, dilated) boxes."""
    mask = np.full(shape, 255, np.uint8)
    for cx, cy, length, beam, angle in np.asarray(boxes, dtype=np.float64).reshape(-1, 5):
        if not np.all(np.isfinite([cx, cy, length, beam, angle])):
            continue
        rect = ((cx * scale, cy * scale), (max(length * scale * dilate, 2.0), max(beam * scale * dilate, 2.0)),
                float(np.degrees(angle)))
        cv2.fillConvexPoly(mask, np.round(cv2.boxPoints(rect)).astype(np.int32), 0)
    return mask


class CameraMotion:
    """Frame-to-frame camera motion from the static scene (see the module docstring).

    ``cm.step(image_bgr, exclude_boxes)`` returns ``(A, ok)``: the 3 x 3 similarity taking the *previous*
    frame's px to this frame's (identity on the first frame or when ``ok`` is False); ``exclude_boxes``
    ``(K, 5)`` are boxes *in the previous frame* whose content moves by itself (moving vessels).
    """

    def __init__(self, params: CMCParams = CMCParams()) -> None:
        self.params = params
        self._prev: np.ndarray | None = None
        self._scale = 1.0
        self.last_inliers = 0

    def reset(self) -> None:
        self._prev = None

    def _work_image(self, image_bgr: np.ndarray) -> tuple[np.ndarray, float]:
        img = np.asarray(image_bgr)
        gray = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY) if img.ndim == 3 else img.astype(np.uint8)
        h, w = gray.shape
        scale = min(1.0, self.params.max_side / max(h, w))
        if scale < 1.0:
            gray = cv2.resize(gray, (max(int(round(w * scale)), 1), max(int(round(h * scale)), 1)),
                              interpolation=cv2.INTER_AREA)
        return gray, scale

    def _feature_mask(self, gray: np.ndarray, exclude_boxes: np.ndarray, scale: float) -> np.ndarray:
        p = self.params
        g = gray.astype(np.float32)
        k = (p.texture_window, p.texture_window)
        var = cv2.blur(g * g, k) - cv2.blur(g, k) ** 2
        mask = np.where(var > p.min_texture ** 2, 255, 0).astype(np.uint8)
        return cv2.bitwise_and(mask, _box_mask(gray.shape, exclude_boxes, scale, p.box_dilate))

    def step(self, image_bgr: np.ndarray, exclude_boxes: np.ndarray | None = None) -> tuple[np.ndarray, bool]:
        p = self.params
        gray, scale = self._work_image(image_bgr)
        prev, prev_scale = self._prev, self._scale
        self._prev, self._scale = gray, scale
        self.last_inliers = 0
        if prev is None or prev.shape != gray.shape:
            return np.eye(3), False
        boxes = np.zeros((0, 5)) if exclude_boxes is None else np.asarray(exclude_boxes, np.float64)
        mask = self._feature_mask(prev, boxes, prev_scale)
        pts = cv2.goodFeaturesToTrack(prev, p.max_corners, p.quality, p.min_distance, mask=mask)
        if pts is None or len(pts) < p.min_inliers:
            return np.eye(3), False
        nxt, st, _ = cv2.calcOpticalFlowPyrLK(prev, gray, pts, None, winSize=(21, 21), maxLevel=3)
        back, st2, _ = cv2.calcOpticalFlowPyrLK(gray, prev, nxt, None, winSize=(21, 21), maxLevel=3)
        good = (st.ravel() == 1) & (st2.ravel() == 1) & \
            (np.linalg.norm((back - pts).reshape(-1, 2), axis=1) < p.max_fb_error)
        if good.sum() < p.min_inliers:
            return np.eye(3), False
        src = pts.reshape(-1, 2)[good] / scale
        dst = nxt.reshape(-1, 2)[good] / scale
        A, inliers = cv2.estimateAffinePartial2D(src, dst, method=cv2.RANSAC, ransacReprojThreshold=p.ransac_px,
                                                 maxIters=2000, confidence=0.995)
        if A is None or inliers is None or int(inliers.sum()) < p.min_inliers or not np.all(np.isfinite(A)):
            return np.eye(3), False
        self.last_inliers = int(inliers.sum())
        return as_3x3(A), True


__all__ = ["CMCParams", "CameraMotion", "as_3x3", "linear_part", "transform_boxes"]
