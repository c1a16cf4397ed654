"""Camera-motion compensation: image motion from the static scene, against a keyframe.

A hovering or flying drone moves the whole image; a vessel's velocity must be measured against the water,
not the image.  :class:`CameraMotion` estimates, for each new frame, the similarity transform (rotation,
uniform scale, translation; or, with ``model="homography"``, a full homography; ``"similarity+h"``: a
homography refit on the similarity's inliers) that maps the first image onto the current one, from the
static scene (quays, moored vessels, land, the water's swell):

0. a pre-filter (:func:`prefilter`): a grey opening removes small bright specks (sun glint), a band-pass
   (difference of Gaussians, 2 and 16 px of the work image, gain 20) removes the short animated water
   (shimmer, foam grain) and the image-fixed shading (vignette, glint patch); thin bright structure (foam
   trails, Kelvin arms: :func:`thin_bright_mask`) is masked, wide bright areas (quays, hulls) are kept.
   On the simulator's flying-drone renders the glint speckle and shimmer scroll in image space
   (``sim/render/water.py``: 6 and 11 px/s relative to the water) and RANSAC locked onto them without it;
1. corners (``cv2.goodFeaturesToTrack``) in a keyframe, on textured pixels only (local grey-level std above
   ``min_texture``) and outside the moving vessels' boxes (dilated);
2. pyramidal Lucas-Kanade flow from the keyframe to the current frame (``cv2.calcOpticalFlowPyrLK``, the last
   estimate as initial flow), kept where the backward flow returns within ``max_fb_error`` px and the point
   does not land in a moving vessel's box now;
3. RANSAC fit (``cv2.estimateAffinePartial2D``, or ``cv2.findHomography``).  Registering against a keyframe
   instead of chaining frame-to-frame motions keeps the error of each frame from accumulating as a random
   walk; a new keyframe is taken when too few corners still agree;
4. a sanity check: once two estimates in a row succeeded, one whose frame corners land more than
   ``max_jump_px`` from the constant-motion prediction is refused (``rejected`` counts them).  A refused or
   failed frame (fewer than ``min_inliers`` agree: featureless water, a blank or changed frame) returns the
   constant-motion prediction with ``ok=False``.

The default is the similarity: on the simulator's renders a free homography fitted to the faint water
texture extrapolates badly (measured: 6-11 px against 2.2 px over 2 s of moving-uav), although the true map
of a tilted camera's water plane is a homography (the best similarity is 0.9 px off after 1 s, 2.2 px after
2 s of moving-uav).  Measured against the exact water-plane homography (``tests/track/test_motion_sim.py``).

Speed (1280 x 720 frames, median ms of ``step``, old and new side by side in one process on a loaded
2-core machine): 14.7 ms -> 6.3 ms.  Each frame is pre-filtered once (kept as the next frame's previous
image); the thin-bright mask is made only when corners are looked for (keyframes, rekeys; same results,
~2.5 ms); the band-pass's sigma-16 blur is computed at a quarter size (:func:`wide_blur`, within 0.25 grey
levels of the full Gaussian: ~4 ms less); LK uses a 15 px window and one pyramid level above the work
image (was 21 px, 3 levels: ~4.5 ms less; the last estimate is the initial flow, so the residual motion is
small).  Mean reprojection error against the exact homography over ten rendered runs (moving-uav seeds
0-5, static-1 seeds 0-3, 1-2 s each; mean of the per-run means): 1.10 px before, 0.99 px after; the mean of
the per-run worst frames 2.58 -> 2.24 px.  The estimate is sensitive to any such change (neighbouring
settings, e.g. a 13 or 17 px window, scored 1.2-1.4 px), so these figures carry ~0.2 px of luck.

Work is done on a grey image scaled to at most ``max_side`` px; the transform is returned in full-image px.
:func:`transform_boxes` moves oriented boxes through such a transform and :func:`jacobian` gives its local
linear map, used on velocities and their covariances.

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
    quality: float = 0.001       # goodFeaturesToTrack quality level
    min_distance: float = 8.0    # between corners, px of the work image
    min_texture: float = 0.3     # local grey std a corner's neighbourhood needs, grey levels (0-255) before the
                                 # band-pass's gain
    texture_window: int = 9      # px of the work image
    box_dilate: float = 1.4      # masked boxes grow by this factor (wakes, blur)
    max_fb_error: float = 1.0    # forward-backward flow consistency, px of the work image
    ransac_px: float = 0.5       # RANSAC reprojection threshold, px of the full image
    min_inliers: int = 12
    rekey_fraction: float = 0.2  # new keyframe when fewer corners agree than this part of its first fit's
    model: str = "similarity"    # "similarity" (rotation, scale, shift), "homography" (8 dof) or "similarity+h"
    despeckle: int = 3           # grey opening kernel, px of the work image (0: off): removes glint speckle
    band: tuple = (2.0, 16.0, 20.0)  # (sigma_fine, sigma_coarse px of the work image, gain): difference of
                                     # Gaussians; () off
    min_homography_inliers: int = 40   # "similarity+h": inliers needed to refine the similarity to a homography
    max_h_departure: float = 20.0      # px: a refined homography further than this from the similarity is refused
    max_jump_px: float = 60.0    # an estimate further than this from the constant-motion prediction at the
                                 # frame's corners is refused (the prediction is returned, ok False)
    bright_mask: float = 8.0     # no corners within bright_dilate px of pixels this much above the median grey
                                 # (foam, wakes, glint patches; 0 off)
    bright_dilate: int = 15      # px of the work image
    bright_wide: int = 15        # bright areas wider than this (px of the work image) are static scene, kept
    lk_window: int = 15          # Lucas-Kanade window, px of the work image
    lk_levels: int = 1           # Lucas-Kanade pyramid levels above the work image
    lk_eps: float = 0.01         # Lucas-Kanade stops when an update moves less than this, px of the work image
    band_decimate: int = 4       # the band-pass's coarse blur on the work image shrunk by up to this (1: exact)

    def __post_init__(self) -> None:
        if self.model not in ("similarity", "homography", "similarity+h"):
            raise ValueError(f"CMC model must be similarity, homography or similarity+h, got {self.model!r}")
        if self.band and (len(self.band) != 3 or not 0 < self.band[0] < self.band[1] or self.band[2] <= 0):
            raise ValueError(f"CMC band must be () or (sigma_fine < sigma_coarse, gain > 0), got {self.band!r}")


_EYE = np.eye(3)


def as_3x3(A: np.ndarray) -> np.ndarray:
    """A 2 x 3 affine matrix as a 3 x 3 homogeneous one (3 x 3 returned as a float copy)."""
    A = np.asarray(A, dtype=np.float64)
    if A.shape == (3, 3):
        return A.copy()
    out = np.eye(3)
    out[:2] = A
    return out


def apply(H: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Points ``(N, 2)`` through the homography (or affine) ``H`` (3 x 3 or 2 x 3)."""
    H = as_3x3(H)
    pts = np.asarray(pts, dtype=np.float64).reshape(-1, 2)
    q = pts @ H[:2, :2].T + H[:2, 2]
    w = pts @ H[2, :2] + H[2, 2]
    return q / w[:, None]


def jacobian(H: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Local linear maps ``(N, 2, 2)`` of the homography ``H`` at points ``(N, 2)`` (d out / d in)."""
    H = as_3x3(H)
    pts = np.asarray(pts, dtype=np.float64).reshape(-1, 2)
    w = pts @ H[2, :2] + H[2, 2]                                  # (N,)
    q = apply(H, pts)                                             # (N, 2)
    return (H[None, :2, :2] - q[:, :, None] * H[None, 2:3, :2]) / w[:, None, None]


def linear_part(A: np.ndarray, at: np.ndarray | None = None) -> np.ndarray:
    """The 2 x 2 linear part of an affine transform, or of a homography's Jacobian at the point ``at``."""
    A = as_3x3(A)
    if at is None:
        return A[:2, :2].copy()
    return jacobian(A, np.asarray(at, np.float64).reshape(1, 2))[0]


def transform_boxes(boxes: np.ndarray, H: np.ndarray) -> np.ndarray:
    """Oriented boxes ``(N, 5)`` mapped through a similarity, affine or homography ``H``; returns ``(N, 5)``.

    Centres go through ``H``; the long axis ``length * (cos a, sin a)`` and the short one through the local
    Jacobian of ``H`` at the centre (exact for a similarity: sizes scale, angles turn), angles wrapped into
    ``[-π/2, π/2)``, and the result re-normalised so ``length >= beam``.
    """
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 5)
    H = as_3x3(H)
    if len(boxes) == 0 or np.array_equal(H, _EYE):
        return boxes.copy()
    J = jacobian(H, boxes[:, :2])
    c, s = np.cos(boxes[:, 4]), np.sin(boxes[:, 4])
    e = np.einsum("nij,nj->ni", J, np.stack([c, s], axis=1))     # image of the unit long axis
    n = np.einsum("nij,nj->ni", J, np.stack([-s, c], axis=1))
    out = np.empty_like(boxes)
    out[:, :2] = apply(H, boxes[:, :2])
    length = boxes[:, 2] * np.hypot(e[:, 0], e[:, 1])
    beam = boxes[:, 3] * np.abs(e[:, 0] * n[:, 1] - e[:, 1] * n[:, 0]) / np.maximum(np.hypot(e[:, 0], e[:, 1]), 1e-12)
    angle = np.arctan2(e[:, 1], e[:, 0])
    swap = beam > length
    out[:, 2] = np.where(swap, beam, length)
    out[:, 3] = np.where(swap, length, beam)
    out[:, 4] = wrap_angle(np.where(swap, angle + np.pi / 2, angle))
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


def _in_boxes(pts: np.ndarray, boxes: np.ndarray, dilate: float) -> np.ndarray:
    """(P,) bool: points (P, 2) inside any of the oriented boxes (K, 5) grown by ``dilate``."""
    inside = np.zeros(len(pts), bool)
    for cx, cy, length, beam, angle in np.asarray(boxes, dtype=np.float64).reshape(-1, 5):
        if not np.all(np.isfinite([cx, cy, length, beam, angle])):
            continue
        d = pts - (cx, cy)
        c, s = np.cos(angle), np.sin(angle)
        u, v = d[:, 0] * c + d[:, 1] * s, -d[:, 0] * s + d[:, 1] * c
        inside |= (np.abs(u) <= 0.5 * length * dilate) & (np.abs(v) <= 0.5 * beam * dilate)
    return inside


def prefilter(gray: np.ndarray, despeckle: int, band: tuple, decimate: int = 1) -> np.ndarray:
    """The uint8 image corners are found and tracked on: ``gray`` (H, W) uint8 with small bright specks
    removed (grey opening, ``despeckle`` px disc; sun glint) and band-passed (``band`` = (sigma_fine,
    sigma_coarse px, gain): difference of Gaussians times gain around 128).  The fine blur suppresses the
    short animated water (shimmer, foam grain) that scrolls in image space; the coarse one the image-fixed
    shading (vignette, glint patch, exposure gradients); swell, wakes' outlines and the static scene remain.
    ``decimate`` > 1: the coarse blur is computed on the image shrunk by up to that factor (:func:`wide_blur`).

    >>> f = prefilter(np.full((40, 40), 50, np.uint8), 3, (2.0, 16.0, 20.0))   # flat: no structure left
    >>> f.dtype, int(f.max()) - int(f.min()) <= 1
    (dtype('uint8'), True)
    """
    if despeckle > 1:
        gray = cv2.morphologyEx(gray, cv2.MORPH_OPEN, cv2.getStructuringElement(cv2.MORPH_ELLIPSE,
                                                                                (despeckle, despeckle)))
    if not band:
        return gray
    s1, s2, gain = band
    g = gray.astype(np.float32)
    d = cv2.GaussianBlur(g, (0, 0), s1)
    d -= wide_blur(g, s2, decimate)
    d *= gain
    d += 128.0
    return np.clip(d, 0, 255).astype(np.uint8)


def wide_blur(g: np.ndarray, sigma: float, decimate: int = 1) -> np.ndarray:
    """A Gaussian blur of ``g`` (H, W) float32 with a wide ``sigma`` (px); ``decimate`` > 1: at a reduced size.

    With ``decimate`` = 1 (or ``sigma`` < 6 px, or a tiny image) ``cv2.GaussianBlur(g, (0, 0), sigma)``.
    Otherwise ``g`` is shrunk by the integer factor ``f = min(decimate, sigma // 3)`` (``cv2.INTER_AREA``: an
    f x f box mean, whose zeros at the multiples of 1/f cycles/px keep the decimation from aliasing into the
    low frequencies), blurred there with the sigma that makes box, small Gaussian and bilinear upsampling
    (``cv2.INTER_LINEAR``) add up to ``sigma`` (variances (f² - 1)/12 + f² s² + f²/6 = sigma²), and brought
    back to (H, W).  Measured on the simulator's 640 x 360 work images, sigma 16, f 4: within 0.4 grey
    levels (of 0-255) of the full Gaussian away from the border (~5 within 2 sigma of it), at ~1/20 its time.

    >>> g = np.random.default_rng(0).uniform(0, 255, (90, 160)).astype(np.float32)
    >>> d = wide_blur(g, 16.0, 4) - cv2.GaussianBlur(g, (0, 0), 16.0)
    >>> bool(np.abs(d[32:-32, 32:-32]).max() < 0.5)
    True
    """
    f = min(int(sigma // 3), int(decimate))
    h, w = g.shape
    if f < 2 or h < 4 * f or w < 4 * f:
        return cv2.GaussianBlur(g, (0, 0), sigma)
    pad = int(np.ceil(3.0 * sigma / f)) * f      # reflected as cv2.GaussianBlur's border, then cut off
    pb, pr = pad + (-h) % f, pad + (-w) % f      # bottom/right also round the size up to a multiple of f
    gp = cv2.copyMakeBorder(g, pad, pb, pad, pr, cv2.BORDER_REFLECT_101)
    hs, ws = gp.shape[0] // f, gp.shape[1] // f
    var = (sigma * sigma - (f * f - 1) / 12.0 - f * f / 6.0) / (f * f)
    small = cv2.resize(gp, (ws, hs), interpolation=cv2.INTER_AREA)
    small = cv2.GaussianBlur(small, (0, 0), float(np.sqrt(var)))
    up = cv2.resize(small, (ws * f, hs * f), interpolation=cv2.INTER_LINEAR)
    return np.ascontiguousarray(up[pad: pad + h, pad: pad + w])


def thin_bright_mask(gray: np.ndarray, above: float, wide: int, dilate: int) -> np.ndarray:
    """uint8 (H, W), 1 near thin bright structure of ``gray`` (H, W) uint8: pixels more than ``above`` grey
    levels over the median that do not survive an opening with a ``wide`` px disc (foam trails, Kelvin
    arms, glint: they move on their own), grown by ``dilate`` px.  Wide bright areas (quays, land, moored
    hulls) are static scene and stay unmasked.

    >>> g = np.full((60, 60), 30, np.uint8); g[:, 10:13] = 90; g[30:, 30:] = 200
    >>> m = thin_bright_mask(g, 8.0, 15, 5); int(m[5, 11]), int(m[50, 50])
    (1, 0)
    """
    b = (gray > np.median(gray) + above).astype(np.uint8)
    k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (wide, wide))
    b = cv2.subtract(b, cv2.morphologyEx(b, cv2.MORPH_OPEN, k))
    return cv2.dilate(b, np.ones((dilate, dilate), np.uint8))


class CameraMotion:
    """Camera motion from the static scene, registered against a keyframe (see the module docstring).

    ``cm.step(image_bgr, exclude_boxes)`` returns ``(A, ok)``: the 3 x 3 similarity taking the FIRST frame's
    px to this frame's (identity on the first frame).  ``exclude_boxes`` ``(K, 5)`` are boxes in *this* frame
    whose content moves by itself (moving vessels); corners are neither taken nor used inside them.

    Each frame is registered directly against a keyframe (corners found once, tracked with LK from the
    keyframe, the last estimate as the initial guess), so per-frame errors do not accumulate as they do when
    frame-to-frame motions are chained.  A new keyframe is taken, chained through a frame-to-frame estimate,
    when fewer than ``rekey_fraction`` of the keyframe's corners still agree.  When registration fails
    (``ok`` False) the last good transform is returned.
    """

    def __init__(self, params: CMCParams = CMCParams()) -> None:
        self.params = params
        self.reset()

    def reset(self) -> None:
        self._prev: np.ndarray | None = None
        self._raw: np.ndarray | None = None
        self._bright: np.ndarray | None = None
        self._key: np.ndarray | None = None
        self._key_pts: np.ndarray | None = None   # (P, 1, 2) float32, work-image px of the keyframe
        self._cur_from_key = np.eye(3)            # full-image px
        self._key_from_first = np.eye(3)
        self._scale = 1.0
        self._last_step = np.eye(3)               # last frame-to-frame motion (current <- previous)
        self._shape_full = (0, 0)
        self._steady = 0                          # consecutive good estimates (the prediction needs two)
        self.last_inliers = 0
        self.keyframes = 0
        self.rejected = 0                         # estimates refused as implausible jumps

    def _work_image(self, image_bgr: np.ndarray) -> tuple[np.ndarray, float]:
        img = np.asarray(image_bgr)
        gray = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY) if img.ndim == 3 else img.astype(np.uint8)
        h, w = gray.shape
        self._shape_full = (h, w)
        scale = min(1.0, self.params.max_side / max(h, w))
        if scale < 1.0:
            gray = cv2.resize(gray, (max(int(round(w * scale)), 1), max(int(round(h * scale)), 1)),
                              interpolation=cv2.INTER_AREA)
        p = self.params
        self._raw = gray              # the current frame's unfiltered work image: its thin-bright mask is made
        self._bright = None           # only when corners are looked for (keyframes), see _bright_mask
        return prefilter(gray, p.despeckle, p.band, p.band_decimate), scale

    def _bright_mask(self) -> np.ndarray | None:
        """The current frame's :func:`thin_bright_mask` (computed once, on demand), or None when off."""
        p = self.params
        if p.bright_mask <= 0 or getattr(self, "_raw", None) is None:
            return None
        if self._bright is None:
            self._bright = thin_bright_mask(self._raw, p.bright_mask, p.bright_wide, p.bright_dilate)
        return self._bright

    def _feature_mask(self, gray: np.ndarray, exclude_boxes: np.ndarray, scale: float) -> np.ndarray:
        p = self.params
        g = gray.astype(np.float32)
        k = (p.texture_window, p.texture_window)
        var = cv2.blur(g * g, k) - cv2.blur(g, k) ** 2
        thr = p.min_texture * (p.band[2] if p.band else 1.0)      # in grey levels of the unfiltered image
        mask = np.where(var > thr ** 2, 255, 0).astype(np.uint8)
        bright = self._bright_mask()
        if bright is not None and bright.shape == mask.shape:
            mask[bright > 0] = 0
        return cv2.bitwise_and(mask, _box_mask(gray.shape, exclude_boxes, scale, p.box_dilate))

    def _corners(self, gray: np.ndarray, boxes: np.ndarray) -> np.ndarray | None:
        p = self.params
        pts = cv2.goodFeaturesToTrack(gray, p.max_corners, p.quality, p.min_distance,
                                      mask=self._feature_mask(gray, boxes, self._scale))
        return None if pts is None or len(pts) < p.min_inliers else pts.astype(np.float32)

    def _register(self, src_img: np.ndarray, src_pts: np.ndarray, dst_img: np.ndarray, guess: np.ndarray,
                  boxes: np.ndarray) -> tuple[np.ndarray | None, int]:
        """Similarity (full px) src -> dst from corners of src, LK-tracked from the guess; and its inliers."""
        p = self.params
        sc = self._scale
        S = np.diag([sc, sc, 1.0])
        g = S @ guess @ np.linalg.inv(S)                 # work-image version of the guess
        init = apply(g, src_pts.reshape(-1, 2)).astype(np.float32).reshape(-1, 1, 2)
        flags = cv2.OPTFLOW_USE_INITIAL_FLOW
        win = (p.lk_window, p.lk_window)
        crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 30, p.lk_eps)
        nxt, st, _ = cv2.calcOpticalFlowPyrLK(src_img, dst_img, src_pts, init.copy(), winSize=win,
                                              maxLevel=p.lk_levels, flags=flags, criteria=crit)
        back, st2, _ = cv2.calcOpticalFlowPyrLK(dst_img, src_img, nxt, src_pts.copy(), winSize=win,
                                                maxLevel=p.lk_levels, flags=flags, criteria=crit)
        src = src_pts.reshape(-1, 2) / sc
        dst = nxt.reshape(-1, 2) / sc
        good = (st.ravel() == 1) & (st2.ravel() == 1) & \
            (np.linalg.norm((back - src_pts).reshape(-1, 2), axis=1) < p.max_fb_error)
        if len(boxes):
            good &= ~_in_boxes(dst, boxes, p.box_dilate)
        if good.sum() < p.min_inliers:
            return None, 0
        if p.model == "homography":
            A, inliers = cv2.findHomography(src[good], dst[good], cv2.RANSAC, p.ransac_px, maxIters=2000,
                                            confidence=0.995)
        else:
            A, inliers = cv2.estimateAffinePartial2D(src[good], dst[good], method=cv2.RANSAC,
                                                     ransacReprojThreshold=p.ransac_px, maxIters=2000,
                                                     confidence=0.995)
        if A is None or inliers is None or int(inliers.sum()) < p.min_inliers or not np.all(np.isfinite(A)):
            return None, 0
        A = as_3x3(A)
        if p.model == "similarity+h" and int(inliers.sum()) >= p.min_homography_inliers:
            A = self._refine_homography(A, src[good][inliers.ravel() > 0], dst[good][inliers.ravel() > 0])
        A = A / A[2, 2] if abs(A[2, 2]) > 1e-12 else A
        det = float(np.linalg.det(A[:2, :2]))
        if not 0.25 < det < 4.0 or np.abs(A[2, :2]).max() > 1e-2:    # not a drone's frame-to-frame motion
            return None, 0
        return A, int(inliers.sum())

    def _refine_homography(self, S: np.ndarray, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
        """A least-squares homography on the similarity's RANSAC inliers (``(P, 2)`` full px), kept when it
        stays within ``max_h_departure`` px of the similarity over the image (else the similarity)."""
        Hm, _ = cv2.findHomography(src, dst, 0)
        if Hm is None or not np.all(np.isfinite(Hm)) or abs(Hm[2, 2]) < 1e-12:
            return S
        Hm = Hm / Hm[2, 2]
        h, w = self._shape_full
        corners = np.array([[0.0, 0.0], [w - 1, 0.0], [0.0, h - 1], [w - 1, h - 1]])
        if np.abs(apply(Hm, corners) - apply(S, corners)).max() > self.params.max_h_departure:
            return S
        return Hm

    def _new_key(self, gray: np.ndarray, boxes: np.ndarray, cur_from_first: np.ndarray) -> None:
        self._key = gray
        self._key_pts = self._corners(gray, boxes)
        self._key_from_first = cur_from_first
        self._cur_from_key = np.eye(3)
        self._key_good: int | None = None
        self.keyframes += 1

    def step(self, image_bgr: np.ndarray, exclude_boxes: np.ndarray | None = None) -> tuple[np.ndarray, bool]:
        """``(current_from_first 3 x 3, ok)`` for the next frame ``image_bgr`` (H, W, 3) uint8 (or grey)."""
        gray, scale = self._work_image(image_bgr)
        boxes = np.zeros((0, 5)) if exclude_boxes is None else np.asarray(exclude_boxes, np.float64).reshape(-1, 5)
        prev = self._prev
        self._prev = gray
        self.last_inliers = 0
        if prev is None or prev.shape != gray.shape:
            self._scale = scale
            first = np.eye(3) if prev is None else self._cur_from_key @ self._key_from_first
            self._last_step = np.eye(3)
            self._steady = 0
            self._new_key(gray, boxes, first)
            return first, prev is None
        before = self._cur_from_key @ self._key_from_first
        pred = self._last_step @ before                   # constant frame-to-frame motion
        keys = self.keyframes
        est, ok = self._estimate(gray, boxes, prev, before)
        if ok and self._steady >= 2 and self._departure(est, pred) > self.params.max_jump_px:
            ok = False                                    # implausible jump: keep the prediction
            self.rejected += 1
        self._steady = self._steady + 1 if ok else 0
        if not ok:
            est = pred
            self.last_inliers = 0
            if self.keyframes != keys:                    # a keyframe was just taken at this frame
                self._key_from_first = pred
            else:
                self._cur_from_key = pred @ np.linalg.inv(self._key_from_first)
        else:
            self._last_step = est @ np.linalg.inv(before)
        return est, ok

    def _departure(self, A: np.ndarray, B: np.ndarray) -> float:
        """Largest distance (full px) between the images of the frame's corners under ``A`` and ``B``."""
        h, w = self._shape_full
        c = np.array([[0.0, 0.0], [w - 1, 0.0], [0.0, h - 1], [w - 1, h - 1]])
        d = apply(A, c) - apply(B, c)
        return float(np.max(np.hypot(d[:, 0], d[:, 1]))) if np.all(np.isfinite(d)) else np.inf

    def _estimate(self, gray: np.ndarray, boxes: np.ndarray, prev: np.ndarray, before: np.ndarray
                  ) -> tuple[np.ndarray, bool]:
        """Register ``gray`` against the keyframe (rekeying when worn out); ``(current_from_first, ok)``."""
        A, n = (None, 0)
        if self._key_pts is not None:
            A, n = self._register(self._key, self._key_pts, gray, self._cur_from_key, boxes)
        if A is not None and self._key_good is None:
            self._key_good = n          # corners that agree on the keyframe's first registration
        if A is not None and n >= max(self.params.min_inliers, self.params.rekey_fraction * self._key_good):
            self._cur_from_key = A
            self.last_inliers = n
            return A @ self._key_from_first, True
        # the keyframe is worn out (or failed): chain one frame-to-frame step, then start a new keyframe here
        prev_pts = self._corners(prev, np.zeros((0, 5)))
        step = None
        if prev_pts is not None:
            step, n = self._register(prev, prev_pts, gray, self._last_step, boxes)
        if step is None and A is not None:
            step, n = A @ np.linalg.inv(self._cur_from_key), n   # a weak keyframe fit beats nothing
        ok = step is not None
        cur_from_first = (step if ok else self._last_step) @ before
        self.last_inliers = n if ok else 0
        self._new_key(gray, boxes, cur_from_first)
        return cur_from_first, ok


__all__ = ["CMCParams", "CameraMotion", "as_3x3", "apply", "jacobian", "linear_part", "prefilter", "thin_bright_mask",
           "transform_boxes", "wide_blur"]
