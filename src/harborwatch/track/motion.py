r"""Camera-motion compensation: image motion from the static scene, against a keyframe.

A hovering or flying drone moves the whole image; a vessel's velocity must be measured against the water,
not the image.  :class:`CameraMotion` estimates, for each new frame, the homography that maps the first
image onto the current one, from the static scene (quays, moored vessels, land, the water's swell).  The
default model, ``"tilted"``, is the physical one for a camera of fixed tilt over a flat scene: ``inv(R) S R``
with ``S`` a similarity (shift, yaw, altitude) and ``R`` the rectification of the tilt
(:func:`tilt_rectifier`: ``K Rx(pitch) Ry(roll) K^-1``, ``K`` from ``fov_deg``, principal point at the
centre); the tilt is given (``CMCParams.tilt``, gimbal telemetry) or estimated on the way (below).  Others:
``"similarity"`` (the tilt taken as zero), ``"homography"`` (a free 8-dof fit), ``"similarity+h"`` (a
homography refit on the similarity's inliers).  Steps:

0. a pre-filter (:func:`prefilter`): a grey opening removes small bright specks (sun glint), a band-pass
   (difference of Gaussians, 2 and 16 px of the work image, gain 20) removes the short animated water
   (shimmer, foam grain) and the image-fixed shading (vignette, glint patch); thin bright structure (foam
   trails, Kelvin arms: :func:`thin_bright_mask`) is masked where a moving vessel's wake can lie
   (``bright_near`` of its lengths from its box, :func:`wake_zone_mask`), wide bright areas (quays, hulls) are
   kept.  Until 2026-12-25 (latest) the thin bright mask applied everywhere, and a marina's finger piers, the
   best static structure there, were masked with the foam: on held-out static-2 seed 8 the compensation kept
   12-25 inliers a frame, took 44 keyframes in 600 frames and drifted to 17-20 px (mean 7.7 px), the
   constant-velocity vessels' speed error 9.8 %; with the zones, one keyframe and 0.45 px.
   On the simulator's flying-drone renders the glint speckle and shimmer scroll in image space
   (``sim/render/water.py``: 6 and 11 px/s relative to the water) and RANSAC locked onto them without it;
1. corners (``cv2.goodFeaturesToTrack``) in a keyframe, on textured pixels only (local grey-level std above
   ``min_texture``) and outside the moving vessels' boxes (dilated); the wake zones of step 0 are drawn
   around those and around the moving vessels a tracker follows, detected in this frame or not (``wake_boxes``);
2. pyramidal Lucas-Kanade flow from the keyframe to the current frame (``cv2.calcOpticalFlowPyrLK``, the last
   estimate as initial flow), kept where the backward flow returns within ``max_fb_error`` px and the point
   does not land in a moving vessel's box now;
3. RANSAC fit (``cv2.estimateAffinePartial2D`` between the rectified points, or ``cv2.findHomography``),
   then (``aperture_px``) an iteratively re-weighted least-squares refit on all the tracked pairs, each
   weighed by its structure tensor (:func:`structure_tensors`, :func:`similarity_wls`): the water's swell
   has long, mostly parallel crests, and a track on them knows the motion across the crests, not along
   (RANSAC kept 12-30 of ~250 tracks at 0.5 px; on moving-uav with the true tilt the refit took the grid's
   frame-to-frame jitter from 2.0 to 0.5 px).  The RANSAC threshold is 0.75 px (``ransac_px``; 0.5 px until
   2026-12-24, late): at 0.5 px the calm, nearly featureless water of moving-uav at seed 3 kept 12-23
   inliers a frame, the count that decides when a keyframe is worn out, and took 38 keyframes in 600 frames
   (14 at 1 px; its compensation error with the tilt given, table1's median, 9.67 -> 3.65 px at 1 px).
   Moving-uav seeds 0-4 (``python -m harborwatch.eval.table1 --seeds 0-4 --presets moving-uav``, means over
   the seeds of the constant-velocity vessels' median errors, then the mean MOTP with the tilt estimated),
   tilt estimated / tilt from telemetry: 0.5 px 3.29 % / 1.44 deg, 2.38 % / 1.52 deg, MOTP 95.68; 0.75 px
   2.99 % / 1.15 deg, 2.23 % / 1.07 deg, MOTP 95.11; 1 px 3.49 % / 1.17 deg, 1.86 % / 1.05 deg, MOTP 94.80;
   1.5 px 3.64 % / 1.32 deg, 1.71 % / 0.87 deg, MOTP 94.65.  A looser threshold trades drift (fewer
   keyframes) for jitter (the boxes, mapped through each frame's estimate, fit the image less well); 0.75 px
   is the one that lowers both means with the tilt estimated (``tests/track/test_motion_sim.py``: seed 3's
   first 5 s, 6 keyframes at 0.5 px, 3 at 0.75 px).  Counting the inliers at 1 px with RANSAC at 0.5 px gained
   nothing (3.15 % / 1.52 deg, 2.61 % / 1.87 deg): the fit itself is what gains.  Registering
   against a keyframe instead of chaining frame-to-frame motions keeps the error of each frame from
   accumulating as a random walk; a new keyframe is taken when too few corners still agree;
4. (``background``) the keyframe's template is not one frame but the mean of its first 60 registered
   frames, warped into it, and it is carried over (warped) into the next keyframe where their views
   overlap: the glint, shimmer, foam grain and codec noise, which do not follow the water, fade out of it,
   the corners are found on it, and a new keyframe inherits the old one's anchoring instead of one frame's
   estimate (before it, moving-uav took a keyframe every ~10 frames and each froze that frame's error).
   Each hand-off freezes the error of the estimate it is chained through, so (``rekey_from_key``) a
   keyframe is handed off while it still registers (``rekey_fraction`` 0.3, was 0.2: at 0.2 the
   keyframe's own fit had always already failed, below ``min_inliers``) and through that registration,
   against the averaged template, instead of a frame-to-frame one on the raw previous frame;
5. (``"tilted"`` without a given tilt) every ``tilt_every`` frames the template is set aside, and the one
   set aside ``tilt_baseline`` frames earlier is registered to the current frame; the tilt is refitted
   (:func:`fit_tilt`: variable projection, one similarity per match set, ``scipy.optimize.least_squares``)
   on the last ``tilt_sets`` such long-baseline match sets, and a tilt that moved by more than
   ``tilt_step_deg`` is adopted: the keyframe stays and its next registrations use the new tilt (earlier
   estimates stay; the current one moves by the correction, sub-pixel).  Adopting it with a new keyframe
   (``tilt_rekey``, the former behaviour) froze the current error at each of moving-uav's ~19 adoptions,
   a third of its keyframes.  Fitted on each
   keyframe's own (short-baseline) matches instead, the tilt is barely observable (on moving-uav the
   fit's cost differed by 0.06 % between the true tilt and one 3.7 deg off in roll) and the estimate
   wandered (roll to -11 deg against the true -3.9).  With the long baselines it still ends biased on
   moving-uav: (pitch, roll) (6.8, -7.4) deg against the true (7.6, -3.9), so a known tilt is worth giving.
   Weighing the fit's residuals by the matches' structure tensors was tried and dropped: it took the end
   estimate to (7.7, -6.3) deg but did not help the velocities (moving-uav 7.1 px, 1.93 %, 1.14° against
   6.4 px, 1.56 %, 1.01° without it; seeds 1-4 no better);
6. a sanity check: once two estimates in a row succeeded, one whose frame corners land more than
   ``max_jump_px`` from the constant-motion prediction is refused (``rejected`` counts them).  A refused or
   failed frame (fewer than ``min_inliers`` agree: featureless water, a blank or changed frame) returns the
   constant-motion prediction with ``ok=False``.

Measured (seed 0 scenarios saved by ``table1``, 600 frames; the tracker with
``KalmanParams(accel_px=0.1, accel_rel=0.001)``; median over matched constant-velocity vessels >= 1 s old of
the speed / heading error relative to the water; "CMC" the median over frames of the mean drift of a 9 x 6
grid of the first image against the exact water-plane homography, as ``table1.cmc_summary``; the velocity
errors here are against the truth box centres' derivative, ``table1.velocity_errors``' reference before
2026-12-24, night, and from the tracker of their day, which mapped box centres as points):

==========  ======================  ======================  ======================  ======================
preset      similarity (former)     tilted (47dd6a1)        tilted (default)        tilt given (telemetry)
==========  ======================  ======================  ======================  ======================
moving-uav  24.1 px, 6.07 %, 2.43°  9.7 px, 1.90 %, 1.77°   7.2 px, 1.75 %, 1.22°*  4.4 px, 0.88 %, 1.06°
static-1    1.27 px, 0.68 %, 0.54°  0.81 px, 0.72 %, 0.36°  0.46 px, 0.69 %, 0.32°  -
static-2    0.64 px, 0.77 %, 0.44°  0.63 px, 0.74 %, 0.42°  0.55 px, 0.76 %, 0.41°  -
occlusion   1.10 px, 1.21 %, 0.59°  0.59 px, 0.76 %, 0.40°  0.46 px, 0.78 %, 0.42°  -
==========  ======================  ======================  ======================  ======================

\* 6.4 px, 1.56 %, 1.01° (MOTA 99.60) until cb97514, which computes the structure tensors on the points'
patches instead of with whole-image float32 box filters; summed in float32 that gave 6.6 px, 1.70 %, 1.52°
(MOTA 99.28), summed in float64 (fe1ad0e) 7.2 px, 1.75 %, 1.22° (MOTA 99.60); with :func:`fit_tilt`'s sets
summed in one padded array (the code now; the same tilts to 4 digits) 7.1 px, 2.00 %, 1.22°.  The tensors of
the three differ by ~3e-7 (relative): moving-uav's heading error scatters by half a degree on rounding alone,
so any one figure of it is a draw; the other three presets moved by 0.07 at most (0.09 for static-2's
speed over all moving vessels with the padded tilt fit).  The rest of this section
quotes the figures as measured then.

The default's column differs from 47dd6a1's by the hand-offs: a tilt adopted without a new keyframe
(``tilt_rekey`` False: moving-uav 9.7 -> 7.7 px, 1.90 -> 1.66 %, 1.77 -> 1.00°, 29 -> 20 keyframes), then the
keyframe handed off through its own registration at ``rekey_fraction`` 0.3 (``rekey_from_key``: 7.7 -> 6.4 px,
1.66 -> 1.56 %, 1.00 -> 1.01°; ``rekey_fraction`` 0.3 with frame-to-frame hand-offs: 6.8 px, 1.89 %, 1.37°;
0.4: 8.0 px, 1.50 %, 1.26°). Directly rendered moving-uav seeds 1-4 (300 frames; mean of median / worst frame
/ 1-s fake velocity): 47dd6a1 4.31 / 5.86 px / 1.10 px/s, ``tilt_rekey`` False 3.79 / 5.07 / 1.13, the default
3.46 / 4.95 / 1.07. The heading error on moving-uav is at the issue's 1° only by luck of the draw (the same
figure ranged 0.99-1.37° over near-equivalent settings); the rest is the hand-offs' random walk (even with the
tilt given, 4.4 px against 0.98 %, 0.43° with the exact homography). MOTA unchanged (moving-uav 99.60,
static-1 99.54, static-2 99.32, occlusion 96.81); the worst frame's CMC on moving-uav 14.2 -> 10.8 px. Earlier
(47dd6a1), against the former similarity default: MOTA unchanged (moving-uav 99.60, static-2 99.32, occlusion
96.81; static-1 99.28 -> 99.54); the worst frame's CMC on moving-uav 47.7 -> 14.2 px. With the exact
homography fed in, moving-uav scores 0.98 %, 0.43°: the rest of the heading error is still the compensation's
(a fake water velocity of ~0.35 px/s left on the 8-19 px/s vessels). Directly rendered runs of other seeds
(150 frames each; mean of median / worst frame / 1-s fake velocity): moving-uav seeds 1-4 3.79 / 8.79 px /
2.45 px/s before, 2.76 / 4.51 / 1.30 after; static-1 seeds 1-3 0.49 / 1.38 / 0.84 before, 0.49 / 1.09 / 0.70
after. These figures carry luck: the drift is a random walk through the keyframes, and a numerically
near-equivalent change (the structure tensors' border) moved moving-uav's CMC from 6.8 to 8.5 px; a 21 px LK
window scored 8.4 px, 1.31 %, 1.58° on moving-uav (equal on the other seeds) at ~2 ms more. Measured with a
scratch script running ``eval.table1.track_scenario`` and table1's velocity-error analysis on the saved
scenarios, and against the exact homography on renders (``tests/track/test_motion_sim.py``,
``tests/track/test_motion_tilt.py``).

Speed of the hand-off changes: none measurable (moving-uav 240 frames, 24.9 ms median either way; static-1 150
frames, 12.2 ms). Speed of 47dd6a1 (1280 x 720 frames, median ms of ``step``, the former and it side by side
in one process on a loaded 2-core machine, 150 frames): moving-uav 14.8 -> 22.9 ms (mean 17.3 -> 23.7),
static-1 8.9 -> 12.9 ms. Per frame of the new default (moving-uav, profiled): LK 7 ms, the weighted refit ~2.5
ms (tensors by box filters), the background warp 1.5 ms, the tilt fits ~2 ms (amortised). Earlier: each frame
is pre-filtered once (kept as the next frame's previous image); the thin-bright mask is made only when corners
are looked for (keyframes, rekeys); the band-pass's sigma-16 blur is computed at a quarter size
(:func:`wide_blur`, within 0.25 grey levels of the full Gaussian); LK uses a 15 px window and one pyramid
level above the work image (the last estimate is the initial flow, so the residual motion is small).

Work is done on a grey image scaled to at most ``CMCParams.work_side`` px (640, or 960 with a given non-zero
tilt); the transform is returned in full-image px.
:func:`transform_boxes` moves oriented boxes through such a transform and :func:`jacobian` gives its local
linear map, used on velocities and their covariances.

The work image's size (2026-12-25, last): ``table1`` on moving-uav
with the tilt given (``--cmc-tilt telemetry``; the constant-velocity vessels' median speed / heading errors,
median over the seeds, and their velocity error, mean over the seeds): seeds 0-4 on 640 / 800 / 960 px
1.78 % / 0.99 deg, 0.32 px/s; 1.62 % / 0.67 deg, 0.28 px/s; 1.48 % / 0.76 deg, 0.24 px/s; held-out seeds 5-9
1.06 % / 0.46 deg, 0.156; 1.10 % / 0.42 deg, 0.162; 1.02 % / 0.48 deg, 0.139 px/s.  Probed alone on the five
mp4v videos (300 frames, the velocity a tracker-like filter reads off the error): 0.306 / 0.179 / 0.182 px/s,
1280 px 0.286 (seed 0 0.87).  With the tilt estimated, 960 px met both targets at 8 of the ten seeds against
4 on 640 px, but took seed 3 from 4.99 % / 2.15 deg to 15.3 % / 9.5 deg: its fitted roll went to -7 to
-9 deg (true -4.1); so the estimated mode stays on 640 px.  The hovering scenes (tilt zero) moved by -0.25 to
+0.33 % on 960 px and keep 640.  On 960 px seed 2 has a transient of a few frames (20 px at the first
image's grid near frame 342; MOTA 99.16 -> 98.03).  A step on moving-uav (seed 3's video) takes 12.9 /
15.8 / 21.3 ms on 640 / 800 / 960 px.

Example::

    >>> import numpy as np
    >>> A = np.array([[1.0, 0.0, 5.0], [0.0, 1.0, -2.0], [0.0, 0.0, 1.0]])
    >>> transform_boxes(np.array([[10.0, 10.0, 8.0, 2.0, 0.0]]), A).round(3).tolist()
    [[15.0, 8.0, 8.0, 2.0, 0.0]]
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from harborwatch.geometry import box_corners, extent_centres
from harborwatch.geometry.homography import apply, apply_with_jacobian, as_3x3, jacobian

from .kalman import wrap_angle


#: The work image's longest side (px) by default, and where the compensation works in a given tilt's ground frame
#: (:attr:`CMCParams.work_side`).
WORK_SIDE_PX = 640
WORK_SIDE_GROUND_FRAME_PX = 960


@dataclass(frozen=True)
class CMCParams:
    """Settings of :class:`CameraMotion` (px of the full image unless said otherwise)."""

    max_side: int | None = None  # work image's longest side, px; None: 960 with a given non-zero tilt (model
                                 # "tilted"), 640 otherwise (:attr:`work_side`; measured in the module doc)
    max_corners: int = 400
    quality: float = 0.001       # goodFeaturesToTrack quality level
    min_distance: float = 8.0    # between corners, px of the work image
    min_texture: float = 0.3     # local grey std a corner's neighbourhood needs, grey levels (0-255) before the
                                 # band-pass's gain
    texture_window: int = 9      # px of the work image
    box_dilate: float = 1.4      # masked boxes grow by this factor (wakes, blur)
    max_fb_error: float = 1.0    # forward-backward flow consistency, px of the work image
    ransac_px: float = 0.75      # RANSAC reprojection threshold, px of the full image (0.5 before 2026-12-24, late:
                                 # on faint water too few inliers, a keyframe every 16 frames; see the module doc)
    min_inliers: int = 12
    rekey_fraction: float = 0.3  # new keyframe when fewer corners agree than this part of its first fit's
    model: str = "tilted"        # "tilted" (a similarity in the frame rectified for a fixed camera tilt, the tilt
                                 # known or estimated), "similarity" (rotation, scale, shift), "homography" (8 dof)
                                 # or "similarity+h"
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
    bright_near: float = 4.5     # > 0: the thin-bright mask applies only this many of a moving vessel's lengths
                                 # from its box, along its axis (and 0.36 of that across: the Kelvin wedge), where
                                 # its wash, Kelvin arms and bow waves lie; thin bright structure elsewhere (piers,
                                 # pontoons, moorings) is static scene and kept.  0: the mask applies everywhere
    lk_window: int = 15          # Lucas-Kanade window, px of the work image
    lk_levels: int = 1           # Lucas-Kanade pyramid levels above the work image
    lk_eps: float = 0.01         # Lucas-Kanade stops when an update moves less than this, px of the work image
    band_decimate: int = 4       # the band-pass's coarse blur on the work image shrunk by up to this (1: exact)
    tilt: tuple = ()             # "tilted": known camera tilt (pitch, roll) rad (gimbal telemetry; convention of
                                 # sim.camera: camera-to-world Rz(yaw) Rx(pitch) Ry(roll)); () estimate it
    fov_deg: float = 70.0        # "tilted": horizontal field of view the rectification assumes, degrees
    tilt_every: int = 15         # "tilted", tilt estimated: a match set is kept, and the tilt refitted, this often
                                 # (frames)
    tilt_sets: int = 40          # "tilted": match sets the tilt is fitted on (the latest; each up to 200 matches)
    max_tilt_deg: float = 30.0   # "tilted": bound of the estimated pitch and roll
    tilt_step_deg: float = 0.25  # "tilted": a refitted tilt is adopted when it moved more than this
    tilt_baseline: int = 60      # "tilted": > 0 the tilt is fitted on matches between a keyframe template and the
                                 # frame this many frames later (0: each keyframe's own matches)
    aperture_px: float = 1.0     # "tilted", "similarity": > 0 the RANSAC similarity refitted on all pairs, each
                                 # weighed by its structure tensor (aperture), Huber at this many px (similarity_wls)
    rekey_from_key: bool = True  # a worn-out keyframe's own (weak) registration, when it has min_inliers, chains the
                                 # new keyframe (False: a frame-to-frame registration from the previous frame)
    tilt_rekey: bool = False     # "tilted": an adopted tilt also starts a new keyframe (False: the keyframe stays, its
                                 # next registrations use the new tilt)
    background: int = 60         # > 0: the keyframe's template is the mean of its first this many frames registered
                                 # to it, warped into it (image-space glint, shimmer and noise fade out); 0 off

    @property
    def work_side(self) -> int:
        """The work image's longest side, px: ``max_side`` when set, else 960 where the compensation works in a
        ground frame (:attr:`ground_frame`: the ``"tilted"`` model with a given, non-zero tilt) and 640 otherwise.
        A flying drone's tilted view registers better on the larger image when the tilt is given; with the tilt
        estimated, the larger image's matches bias the tilt fit on one moving-uav seed in ten, and hovering nadir
        scenes gain nothing for the cost (module doc)."""
        if self.max_side is not None:
            return int(self.max_side)
        return WORK_SIDE_GROUND_FRAME_PX if self.ground_frame else WORK_SIDE_PX

    @property
    def ground_frame(self) -> bool:
        """Whether :attr:`CameraMotion.ground_from_image` rectifies (the ``"tilted"`` model with a given, non-zero
        tilt) rather than being the identity."""
        return self.model == "tilted" and bool(self.tilt) and any(float(v) != 0.0 for v in self.tilt)

    def __post_init__(self) -> None:
        if self.model not in ("similarity", "homography", "similarity+h", "tilted"):
            raise ValueError(f"CMC model must be similarity, homography, similarity+h or tilted, got {self.model!r}")
        if self.tilt and (len(self.tilt) != 2 or not all(np.isfinite(float(v)) and abs(float(v)) < np.pi / 2
                                                          for v in self.tilt)):
            raise ValueError(f"CMC tilt must be () or (pitch, roll) rad, finite and within +-pi/2, got {self.tilt!r}")
        if self.max_side is not None and not (isinstance(self.max_side, (int, np.integer)) and self.max_side >= 64):
            raise ValueError(f"CMC max_side must be None or an integer of at least 64 px, got {self.max_side!r}")
        if self.background < 0 or self.tilt_baseline < 0 or self.tilt_sets < 2 or self.tilt_every < 1:
            raise ValueError("CMC background, tilt_baseline must be >= 0, tilt_sets >= 2, tilt_every >= 1")
        if self.band and (len(self.band) != 3 or not 0 < self.band[0] < self.band[1] or self.band[2] <= 0):
            raise ValueError(f"CMC band must be () or (sigma_fine < sigma_coarse, gain > 0), got {self.band!r}")


_EYE = np.eye(3)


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
    out = np.empty_like(boxes)
    out[:, :2], J = apply_with_jacobian(H, boxes[:, :2])
    c, s = np.cos(boxes[:, 4])[:, None], np.sin(boxes[:, 4])[:, None]
    e = J[:, :, 0] * c + J[:, :, 1] * s                          # image of the unit long axis
    n = J[:, :, 1] * c - J[:, :, 0] * s                          # and of the unit short one
    length = boxes[:, 2] * np.hypot(e[:, 0], e[:, 1])
    beam = boxes[:, 3] * np.abs(e[:, 0] * n[:, 1] - e[:, 1] * n[:, 0]) / np.maximum(np.hypot(e[:, 0], e[:, 1]), 1e-12)
    angle = np.arctan2(e[:, 1], e[:, 0])
    swap = beam > length
    out[:, 2] = np.where(swap, beam, length)
    out[:, 3] = np.where(swap, length, beam)
    out[:, 4] = wrap_angle(np.where(swap, angle + np.pi / 2, angle))
    return out



def transform_boxes_with_outlines(boxes: np.ndarray, outlines, H: np.ndarray) -> np.ndarray:
    """Oriented boxes ``(N, 5)`` through ``H`` like :func:`transform_boxes`, each centre corrected by its
    outline (``outlines``: N polygons ``(K_i, 2)`` px, the detector's mask hulls, or None entries).

    Under a homography the centre of a box does not go to the centre of the mapped shape's box: a ship's
    image under a tilted camera is a trapezoid, and the middle of its image (the box centre) is not the image
    of its middle.  Which body point the box centre stands for then moves with the perspective (the drone's
    pitch and roll sway, the vessel crossing the frame), and so does the measured velocity.  Here each
    outline goes through ``H`` point by point, and the box's centre moves by the difference between the centre
    of the mapped outline's rectangle along the mapped box's axes and the mapped centre of the outline's own
    along the box's axes (:func:`outline_shifts`), so a box that is not its outline's rectangle (a refined
    one) keeps its own placement relative to its mask while the perspective's part is exact.  A box without a
    usable outline (None, fewer than 3 points, non-finite) is mapped as :func:`transform_boxes` maps it; with
    ``H`` the identity nothing moves.

    >>> sq = np.array([[-2.0, -1.0], [2.0, -1.0], [2.0, 1.0], [-2.0, 1.0]])
    >>> H = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.02, 0.0, 1.0]])   # perspective along x
    >>> # x = -2 goes to -2 / 0.96 = -2.0833, x = 2 to 2 / 1.04 = 1.9231: the mapped square's middle is -0.0801
    >>> float(transform_boxes(np.array([[0.0, 0.0, 4.0, 2.0, 0.0]]), H)[0, 0])   # the centre's image
    0.0
    >>> float(transform_boxes_with_outlines(np.array([[0.0, 0.0, 4.0, 2.0, 0.0]]), [sq], H)[0, 0].round(4))
    -0.0801
    """
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 5)
    out = transform_boxes(boxes, H)
    H = as_3x3(H)
    if outlines is None or len(boxes) == 0 or np.array_equal(H, _EYE):
        return out
    if len(outlines) != len(boxes):
        raise ValueError(f"{len(outlines)} outlines for {len(boxes)} boxes")
    pts, rows = pad_outlines(outlines)
    rows_ok = np.isfinite(boxes[rows]).all(axis=1)
    shift_by_outlines(out, rows[rows_ok], pts[rows_ok], H, boxes[rows[rows_ok], 4])
    return out


def pad_outlines(outlines) -> tuple[np.ndarray, np.ndarray]:
    """The usable ones of ``outlines`` (N polygons ``(K_i, 2)`` or None; usable: 3 points or more, all finite)
    as one array ``(M, K, 2)``, each padded to the longest by repeating its last vertex (which changes no
    extent), and their indices ``(M,)``."""
    polys = [None if o is None else np.asarray(o, dtype=np.float64).reshape(-1, 2) for o in outlines]
    rows = np.array([i for i, o in enumerate(polys) if o is not None and len(o) >= 3], dtype=np.int64)
    if not len(rows):
        return np.zeros((0, 3, 2)), rows
    sizes = np.array([len(polys[i]) for i in rows])
    starts = np.cumsum(sizes) - sizes
    flat = np.concatenate([polys[i] for i in rows])
    good = np.add.reduceat(np.isfinite(flat).all(axis=1), starts) == sizes
    rows, starts, sizes = rows[good], starts[good], sizes[good]
    if not len(rows):
        return np.zeros((0, 3, 2)), rows
    return flat[starts[:, None] + np.minimum(np.arange(sizes.max())[None, :], sizes[:, None] - 1)], rows


def pad_points(points: np.ndarray, k: int) -> np.ndarray:
    """Padded outlines ``(M, K, 2)`` to ``(M, k, 2)``, ``k >= K``, by repeating each one's last point (as
    :func:`pad_outlines` pads; no extent changes)."""
    points = np.asarray(points, dtype=np.float64)
    if k <= points.shape[1]:
        return points
    return np.concatenate([points, np.repeat(points[:, -1:], k - points.shape[1], axis=1)], axis=1)


def shift_by_outlines(boxes: np.ndarray, rows: np.ndarray, points: np.ndarray, H: np.ndarray, angles: np.ndarray
                      ) -> np.ndarray:
    """Move the centres of ``boxes[rows]`` (mapped boxes, in place) by :func:`outline_shifts` of their padded
    outlines ``points`` at the boxes' source ``angles``, where the shift is finite (a point mapped to infinity
    moves nothing); returns the mapped outlines."""
    rows = np.asarray(rows, dtype=np.int64)
    if not len(rows):
        return np.zeros((0,) + tuple(np.shape(points)[1:]))
    shift, mapped = outline_shifts(points, H, angles)
    ok = np.isfinite(shift).all(axis=1)
    boxes[rows[ok], :2] += shift[ok]
    return mapped


def outline_shifts(points: np.ndarray, H: np.ndarray, angles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For padded outlines ``(M, K, 2)`` (:func:`pad_outlines`) and their boxes' angles ``(M,)`` rad: the shift
    ``(M, 2)`` from the mapped centre of each outline's rectangle along its box's axes to the centre of the
    mapped outline's rectangle along the image of those axes (``H``'s local linear map at the first centre,
    as :func:`transform_boxes` turns a box), zero for a similarity ``H``; and the mapped outlines ``(M, K, 2)``
    (:func:`harborwatch.geometry.extent_centres`).  For a detector's box, or the noise model's, the first
    rectangle is the box itself; the shift depends on the outline and the angle only, not on where the box
    sits (a refined box keeps its offset from its mask).

    Until 2026-12-25 both rectangles were minimum-area ones (batched rotating calipers over every edge; the
    mapped one the smallest within 10 degrees of the image of the first one's side).  Along the boxes' own
    axes the shift costs two projections instead of two searches over every edge, and the measured centre
    belongs to a rectangle at (nearly: the map is taken at the rectangle's centre) the box's angle.
    Moving-uav, seeds 0-4 (``python -m harborwatch.eval.table1 --presets moving-uav --seed S``; the
    constant-velocity vessels' median speed / heading error, seed by
    seed): tilt estimated, calipers 1.81/3.24/2.69/4.89/2.32 % and 0.93/0.95/1.14/2.33/0.40 deg, box axes
    1.81/3.29/2.68/4.99/2.32 % and 0.94/1.07/1.25/2.15/0.39 deg; tilt from telemetry, calipers
    1.16/2.66/1.69/4.55/1.11 % and 1.00/0.71/1.18/2.05/0.41 deg, box axes 1.16/2.68/1.71/4.45/1.40 % and
    0.99/1.02/1.26/1.97/0.46 deg; MOTA and identity switches the same, MOTP (means, estimated / telemetry)
    95.11 / 95.22 against 95.11 / 95.20; static-1, static-2 and occlusion (seed 0) the same to the table's
    digits; the 566 px ship of ``tests/track/test_perspective.py`` 0.58 -> 0.51 %.  The headings moved within
    the half degree by which rounding alone once moved seed 0's (module doc).  The learned detector's
    moving-uav detections replayed (seed 0): MOTP 94.23 -> 94.60 (tilt estimated), 93.78 -> 94.29
    (telemetry), velocities 5.07 % / 0.95 deg -> 5.09 % / 0.92 deg and 1.92 % / 1.01 deg -> 1.94 % /
    0.97 deg: its refined boxes are not their masks' rectangles.  The box's rectangle with the mapped
    outline's calipers rectangle kept the velocities as they were but lost 0.2 of MOTP: its centre and the
    box's angle then belong to different rectangles.  The tracker's update with a moving camera
    (``benchmarks/bench_track.py``, 50 tracks, 32-point hulls; with :func:`harborwatch.track.border.out_of_view`
    by separating axes): 6.75 -> 4.36 ms, median of 6 alternating processes in a slow phase of the machine."""
    mapped = apply(H, points.reshape(-1, 2)).reshape(points.shape)
    u = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    centres = extent_centres(points, u)
    at, J = apply_with_jacobian(H, centres)
    return extent_centres(mapped, J[:, :, 0] * u[:, :1] + J[:, :, 1] * u[:, 1:]) - at, mapped


def transform_box_outlines(boxes: np.ndarray, H: np.ndarray) -> np.ndarray:
    """Oriented boxes ``(N, 5)`` through ``H`` with each centre from its own four corners mapped
    (:func:`transform_boxes_with_outlines` with the corners as the outlines): the box of the mapped rectangle,
    not the mapped centre."""
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 5)
    out = transform_boxes(boxes, H)
    ok = np.isfinite(boxes).all(axis=1)
    if not ok.any() or np.array_equal(as_3x3(H), _EYE):
        return out
    rows = np.flatnonzero(ok)
    shift_by_outlines(out, rows, box_corners(boxes[rows]), as_3x3(H), boxes[rows, 4])   # corners: one padded array
    return out


def motion_through_jacobians(J: np.ndarray, velocities: np.ndarray | None = None,
                             covariances: np.ndarray | None = None, state_covariances: np.ndarray | None = None,
                             shape_stds: np.ndarray | None = None) -> tuple:
    """Per-box motion through local linear maps ``J`` ``(N, 2, 2)`` (a homography's :func:`jacobian` at each
    centre): velocities ``(N, 2)`` by ``J v``, velocity covariances ``(N, 2, 2)`` by ``J C J^T``, covariances
    of ``(cx, cy, vx, vy)`` ``(N, 4, 4)`` by the block-diagonal ``J``, and the std of length, beam (scaled by
    ``sqrt|det J|``) and angle ``(N, 3)``; each None stays None.

    >>> J = np.array([[[2.0, 0.0], [0.0, 2.0]]])
    >>> v, c, _, s = motion_through_jacobians(J, np.array([[1.0, 0.5]]), np.eye(2)[None], None, np.ones((1, 3)))
    >>> v.tolist(), c[0].tolist(), s.tolist()
    ([[2.0, 1.0]], [[4.0, 0.0], [0.0, 4.0]], [[2.0, 2.0, 1.0]])
    """
    vel = None if velocities is None else np.einsum("nij,nj->ni", J, velocities)
    cov = None if covariances is None else J @ covariances @ J.transpose(0, 2, 1)
    state = None
    if state_covariances is not None:
        T = np.zeros((len(J), 4, 4))
        T[:, :2, :2] = T[:, 2:, 2:] = J
        state = T @ state_covariances @ T.transpose(0, 2, 1)
    shape = None
    if shape_stds is not None:
        shape = np.array(shape_stds, dtype=np.float64, copy=True)
        shape[:, :2] *= np.sqrt(np.abs(np.linalg.det(J)))[:, None]
    return vel, cov, state, shape


def state_motion_in_image(means: np.ndarray, covs: np.ndarray, H: np.ndarray
                          ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Kalman states (:mod:`.kalman`: means ``(N, 10)``, covariances ``(N, 10, 10)``, in a reference frame)
    seen through ``H`` (image <- reference), all but the boxes: centre velocities ``(N, 2)``, their covariances
    ``(N, 2, 2)``, the covariances of ``(cx, cy, vx, vy)`` ``(N, 4, 4)`` (velocities and covariances mapped by
    ``H``'s local linear map at each centre, :func:`motion_through_jacobians`), and the std of the boxes'
    length, beam and angle ``(N, 3)`` (px, px, rad; the sizes' scaled by the local map's scale,
    ``sqrt|det J|``)."""
    from .kalman import CENTRE_VELOCITY, box_stds

    vel, _, sc, shape = motion_through_jacobians(jacobian(H, means[:, :2]), means[:, 5:7], None,
                                                 covs[:, CENTRE_VELOCITY[:, None], CENTRE_VELOCITY], box_stds(covs))
    return vel, sc[:, 2:, 2:].copy(), sc, shape


def states_in_image(means: np.ndarray, covs: np.ndarray, H: np.ndarray, outline_centres: bool = True
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The states' boxes ``(N, 5)`` seen through ``H`` (image <- reference), then what
    :func:`state_motion_in_image` gives.  The boxes go through :func:`transform_box_outlines` (the box of the
    mapped rectangle, the way back of a box that went into the frame by its outline) with
    ``outline_centres``, else through :func:`transform_boxes` (the centre mapped as a point)."""
    boxes = transform_box_outlines(means[:, :5], H) if outline_centres else transform_boxes(means[:, :5], H)
    return (boxes, *state_motion_in_image(means, covs, H))


def view_point_velocities(ref_from_prev: np.ndarray, ref_from_cur: np.ndarray, dt: float, width: int,
                          height: int) -> np.ndarray:
    """``(5, 2)`` px/s: how fast the image's four corners and centre slide over the stabilised reference frame
    between two frames ``dt`` s apart (``ref_from_prev``, ``ref_from_cur``: the reference <- each image, 3 x 3).
    Their spread is the camera's own motion over the scene, its rotation and scale change included (the corners
    move apart or around the centre); zero for a still camera.  ``ValueError`` for ``dt`` not > 0.

    >>> S = np.array([[1.0, 0.0, 3.0], [0.0, 1.0, -4.0], [0.0, 0.0, 1.0]])   # the view slid by (3, -4) px
    >>> view_point_velocities(np.eye(3), S, 0.5, 64, 48)[4].tolist()
    [6.0, -8.0]
    """
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be > 0 s, got {dt!r}")
    w, h = float(width - 1), float(height - 1)
    pts = np.array([[0.0, 0.0], [w, 0.0], [w, h], [0.0, h], [w / 2, h / 2]])
    return (apply(as_3x3(ref_from_cur), pts) - apply(as_3x3(ref_from_prev), pts)) / float(dt)


def tilt_rectifier(width: int, height: int, fov_deg: float, pitch: float, roll: float) -> np.ndarray:
    """3 x 3: px of a camera tilted by ``pitch``, ``roll`` (rad) -> px of the nadir camera at the same place.

    ``K Rx(pitch) Ry(roll) K^-1`` with ``K`` the pinhole of horizontal field of view ``fov_deg`` over a
    ``width`` x ``height`` image, principal point at the image centre (the simulator's camera convention:
    camera-to-world rotation ``Rz(yaw) Rx(pitch) Ry(roll)``).  Over a flat scene (the water) the nadir
    camera's frame-to-frame map is a similarity ``S`` (shift, yaw, altitude), so the tilted camera's is the
    homography ``inv(R) S R``.

    >>> R = tilt_rectifier(1280, 720, 70.0, 0.0, 0.0); bool(np.allclose(R, np.eye(3)))
    True
    """
    f = (width / 2) / np.tan(np.radians(fov_deg) / 2)
    K = np.array([[f, 0.0, (width - 1) / 2], [0.0, f, (height - 1) / 2], [0.0, 0.0, 1.0]])
    cp, sp, cr, sr = np.cos(pitch), np.sin(pitch), np.cos(roll), np.sin(roll)
    T = np.array([[1.0, 0.0, 0.0], [0.0, cp, -sp], [0.0, sp, cp]]) @ \
        np.array([[cr, 0.0, sr], [0.0, 1.0, 0.0], [-sr, 0.0, cr]])
    R = K @ T @ np.linalg.inv(K)
    return R / R[2, 2]


def similarity_lsq(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """3 x 3 least-squares similarity (rotation, uniform scale, shift; no reflection) taking ``src`` (N, 2)
    onto ``dst`` (N, 2), N >= 2, in closed form.

    >>> a = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]); (similarity_lsq(a, 2 * a + 1).round(6) + 0.0)[:2].tolist()
    [[2.0, 0.0, 1.0], [0.0, 2.0, 1.0]]
    """
    ms, md = src.mean(axis=0), dst.mean(axis=0)
    a, b = src - ms, dst - md
    den = float((a * a).sum())
    if den <= 1e-12:
        out = np.eye(3)
        out[:2, 2] = md - ms
        return out
    c = float((a * b).sum()) / den                                  # s cos
    d = float((a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]).sum()) / den  # s sin
    M = np.array([[c, -d], [d, c]])
    out = np.eye(3)
    out[:2, :2] = M
    out[:2, 2] = md - M @ ms
    return out


def structure_tensors(img: np.ndarray, pts: np.ndarray, window: int) -> np.ndarray:
    """(P, 2, 2): the grey-level structure tensor (sum of ``[gx, gy]^T [gx, gy]`` over a ``window`` px
    square, Scharr gradients) of ``img`` (H, W) at the points ``pts`` (P, 2) px (rounded, clamped inside):
    the information a Lucas-Kanade track with that window has about each direction of the motion (a corner
    on straight wave crests knows the motion across them, not along).

    >>> img = np.tile((np.arange(40) % 8 * 30).astype(np.uint8), (40, 1))      # stripes along y
    >>> G = structure_tensors(img, np.array([[20.0, 20.0]]), 9)[0]; bool(G[0, 0] > 0 and G[1, 1] == 0)
    True
    """
    img = np.asarray(img)
    h, w = img.shape[:2]
    r = window // 2
    pts = np.asarray(pts, np.float64).reshape(-1, 2)
    xs = np.clip(np.round(pts[:, 0]).astype(int), r, w - 1 - r)
    ys = np.clip(np.round(pts[:, 1]).astype(int), r, h - 1 - r)
    # only the (window + 2)^2 patches around the points, borders reflected like cv2.Scharr's default
    # (BORDER_REFLECT_101): a few hundred points need ~5 % of a whole-image filter's pixels
    off = np.arange(-r - 1, r + 2)

    def reflect(i: np.ndarray, n: int) -> np.ndarray:
        i = np.abs(i)
        return np.where(i > n - 1, 2 * (n - 1) - i, i)

    yy = reflect(ys[:, None] + off[None, :], h)
    xx = reflect(xs[:, None] + off[None, :], w)
    g = img[yy[:, :, None], xx[:, None, :]].astype(np.float64)          # (P, window + 2, window + 2)
    # Scharr: smoothing (3, 10, 3) across, central difference along; / 32 as before
    dx = g[:, :, 2:] - g[:, :, :-2]
    gx = (3.0 * (dx[:, :-2] + dx[:, 2:]) + 10.0 * dx[:, 1:-1]) / 32.0
    dy = g[:, 2:, :] - g[:, :-2, :]
    gy = (3.0 * (dy[:, :, :-2] + dy[:, :, 2:]) + 10.0 * dy[:, :, 1:-1]) / 32.0
    out = np.empty((len(pts), 2, 2))
    out[:, 0, 0] = np.einsum("pij,pij->p", gx, gx)
    out[:, 0, 1] = out[:, 1, 0] = np.einsum("pij,pij->p", gx, gy)
    out[:, 1, 1] = np.einsum("pij,pij->p", gy, gy)
    return out


def similarity_wls(src: np.ndarray, dst: np.ndarray, G: np.ndarray, S0: np.ndarray, c: float = 1.0,
                   cut: float = 4.0, iters: int = 6) -> np.ndarray:
    """3 x 3 similarity ``src`` -> ``dst`` (N, 2) by iteratively re-weighted least squares from ``S0``, each
    pair's residual ``e`` weighed by its information ``G`` (N, 2, 2) (:func:`structure_tensors`, scaled so
    the median point's is about the identity): ``sum rho(sqrt(e^T G e))``, Huber ``rho`` at ``c`` px, pairs
    beyond ``cut`` px left out.  Tracks that only know the motion across a wave crest say nothing along it.

    >>> a = np.random.default_rng(0).uniform(0, 100, (20, 2))
    >>> S = np.array([[1.0, -0.1, 3.0], [0.1, 1.0, -2.0], [0, 0, 1]])
    >>> bool(np.allclose(similarity_wls(a, apply(S, a), np.tile(np.eye(2), (20, 1, 1)), np.eye(3)), S))
    True
    """
    d, M, T = _similarity_system(src, dst)
    n = len(d)
    S = T @ as_3x3(S0) @ np.linalg.inv(T)                # centred: a -> d
    S = S / S[2, 2]
    th = np.array([S[0, 0], S[1, 0], S[0, 2], S[1, 2]])
    MtG = np.einsum("nji,njk->nik", M, G)                 # (N, 4, 2)
    P = np.einsum("nij,njk->nik", MtG, M).reshape(n, 16)  # per pair M^T G M and M^T G d
    q = np.einsum("nij,nj->ni", MtG, d)
    for _ in range(iters):
        e = d - M @ th
        r = np.sqrt(np.maximum(np.einsum("ni,nij,nj->n", e, G, e), 0.0))
        w = np.where(r < c, 1.0, c / np.maximum(r, 1e-12)) * (r < cut)
        if (w > 0).sum() < 3:
            break
        try:
            th = np.linalg.solve((w @ P).reshape(4, 4), w @ q)
        except np.linalg.LinAlgError:
            break
    return _similarity_from(th, T)


def _similarity_system(src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The linear system of a similarity fit ``src`` -> ``dst`` (N, 2), both centred on ``src``'s mean:
    ``(d (N, 2), M (N, 2, 4), T 3 x 3)`` with ``d = M @ theta`` for ``theta = (s cos, s sin, tx, ty)`` of the
    centred map, and ``T`` the centring translation."""
    src = np.asarray(src, np.float64)
    dst = np.asarray(dst, np.float64)
    m = src.mean(axis=0)
    a, d = src - m, dst - m
    M = np.zeros((len(a), 2, 4))
    M[:, 0, 0], M[:, 0, 1], M[:, 0, 2] = a[:, 0], -a[:, 1], 1.0
    M[:, 1, 0], M[:, 1, 1], M[:, 1, 3] = a[:, 1], a[:, 0], 1.0
    T = np.array([[1.0, 0.0, -m[0]], [0.0, 1.0, -m[1]], [0.0, 0.0, 1.0]])
    return d, M, T


def _similarity_from(theta: np.ndarray, T: np.ndarray) -> np.ndarray:
    """The 3 x 3 similarity in the original px from the centred fit's ``theta`` (4,) and centring ``T``."""
    out = np.array([[theta[0], -theta[1], theta[2]], [theta[1], theta[0], theta[3]], [0.0, 0.0, 1.0]])
    return np.linalg.inv(T) @ out @ T


def _set_residuals(ra: np.ndarray, rb: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Residuals ``rb - S_j(ra)`` (n, P, 2) of every pair against its own set's closed-form least-squares
    similarity ``S_j`` (:func:`similarity_lsq`), all ``n`` sets at once: ``ra``, ``rb`` (n, P, 2) hold set
    ``j``'s pairs in row ``j``, padded; ``w`` (n, P) is 1 for a pair, 0 for padding (whose residual is 0)."""
    cnt = np.maximum(w.sum(axis=1), 1.0)[:, None, None]
    wx = w[:, :, None]
    a = ra - (wx * ra).sum(axis=1, keepdims=True) / cnt
    b = rb - (wx * rb).sum(axis=1, keepdims=True) / cnt
    den = (w * (a * a).sum(axis=2)).sum(axis=1)
    ok = den > 1e-12                                    # a set without extent: a shift only, as similarity_lsq
    safe = np.where(ok, den, 1.0)
    c = np.where(ok, (w * (a * b).sum(axis=2)).sum(axis=1) / safe, 1.0)[:, None]                     # s cos
    d = np.where(ok, (w * (a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0])).sum(axis=1) / safe, 0.0)[:, None]
    e = b - np.stack([c * a[..., 0] - d * a[..., 1], d * a[..., 0] + c * a[..., 1]], axis=2)
    return e * wx


def fit_tilt(sets: list[tuple], width: int, height: int, fov_deg: float,
             x0: tuple = (0.0, 0.0), max_tilt_deg: float = 30.0, prior_deg: float = 10.0
             ) -> tuple[float, float, float]:
    """Camera tilt ``(pitch, roll, rms px)`` that makes matched static points ``sets`` (each a pair of (N, 2)
    full px: a keyframe's and the current frame's) related by one similarity per set in the rectified frame
    (:func:`tilt_rectifier`).  Variable projection: for a tilt, each set's similarity is its closed-form
    least-squares fit between the rectified points (:func:`similarity_lsq`, all sets in one vectorised pass);
    the tilt minimises the robust (soft-L1, 1 px) residuals with ``scipy.optimize.least_squares``, plus a
    weak pull towards no tilt (1 px of residual per ``prior_deg``) so that a camera that barely moves is
    called nadir.  Points more than 2 px (and 3 medians) off their set's fit at the start are left out first
    (RANSAC's work already done), unless fewer than 4 of the set would remain.  A set that is not a pair
    raises ``ValueError``.

    >>> R = tilt_rectifier(640, 480, 70.0, 0.1, -0.05); Ri = np.linalg.inv(R)
    >>> g = np.random.default_rng(0).uniform(0, 640, (2, 60, 2)) * [1, 0.75]
    >>> S = [similarity_lsq(np.zeros((1, 2)), np.array([[dx, 9.0]])) for dx in (20.0, -15.0)]
    >>> sets = [(apply(Ri, p), apply(Ri @ s, p)) for p, s in zip(apply(R, g.reshape(-1, 2)).reshape(2, 60, 2), S)]
    >>> np.round(fit_tilt(sets, 640, 480, 70.0)[:2], 2).tolist()   # the weak pull to nadir: 0.099, -0.049
    [0.1, -0.05]
    """
    from scipy.optimize import least_squares

    sets = list(sets)
    if any(len(s) != 2 for s in sets):
        raise ValueError("fit_tilt takes match sets (src, dst) of (N, 2) px each")
    sets = [(np.asarray(s[0], np.float64).reshape(-1, 2), np.asarray(s[1], np.float64).reshape(-1, 2)) for s in sets]
    n, P = len(sets), max([len(a) for a, _ in sets], default=0)
    A, B, W = np.zeros((n, P, 2)), np.zeros((n, P, 2)), np.zeros((n, P))   # the sets, padded to one array
    for j, (a, b) in enumerate(sets):
        A[j, :len(a)], B[j, :len(a)], W[j, :len(a)] = a, b, 1.0

    def set_residuals(x: np.ndarray, w: np.ndarray) -> np.ndarray:
        R = tilt_rectifier(width, height, fov_deg, x[0], x[1])
        return _set_residuals(apply(R, A).reshape(n, P, 2), apply(R, B).reshape(n, P, 2), w)

    def residuals(x: np.ndarray, w: np.ndarray) -> np.ndarray:
        return np.concatenate([set_residuals(x, w).ravel(), np.degrees(np.asarray(x[:2])) / prior_deg])

    x0 = np.asarray(x0, np.float64)
    r = np.linalg.norm(set_residuals(x0, W), axis=2)
    keep = W.copy()
    for j, (a, _) in enumerate(sets):
        k = r[j, :len(a)] < max(2.0, 3.0 * float(np.median(r[j, :len(a)]))) if len(a) else None
        if k is not None and k.sum() >= 4:
            keep[j, :len(a)] = k
    lim = np.radians(max_tilt_deg)
    x0 = np.clip(x0, -0.99 * lim, 0.99 * lim)
    sol = least_squares(residuals, x0, args=(keep,), bounds=([-lim, -lim], [lim, lim]), loss="soft_l1",
                        f_scale=1.0, x_scale=0.01, diff_step=1e-4, max_nfev=60)
    r = set_residuals(sol.x, keep)[keep > 0]
    return float(sol.x[0]), float(sol.x[1]), float(np.sqrt(np.mean(r * r))) if len(r) else 0.0


def _fill_boxes(mask: np.ndarray, boxes: np.ndarray, scale: float, grow: Any, value: int) -> np.ndarray:
    """``mask`` with each finite box ``(cx, cy, length, beam, angle)`` (full px) filled with ``value`` in the
    work image (``scale`` full -> work px), its sides ``grow(length, beam)`` -> ``(along, across)`` full px
    (at least 2 work px); returns ``mask``."""
    for cx, cy, length, beam, angle in np.asarray(boxes, dtype=np.float64).reshape(-1, 5):
        if not np.all(np.isfinite([cx, cy, length, beam, angle])):
            continue
        along, across = grow(length, beam)
        rect = ((cx * scale, cy * scale), (max(along * scale, 2.0), max(across * scale, 2.0)),
                float(np.degrees(angle)))
        cv2.fillConvexPoly(mask, np.round(cv2.boxPoints(rect)).astype(np.int32), value)
    return mask


def _box_mask(shape: tuple[int, int], boxes: np.ndarray, scale: float, dilate: float) -> np.ndarray:
    """uint8 mask of the work image, 255 everywhere except inside the (scaled, dilated) boxes."""
    return _fill_boxes(np.full(shape, 255, np.uint8), boxes, scale,
                       lambda length, beam: (length * dilate, beam * dilate), 0)


def wake_zone_mask(shape: tuple[int, int], boxes: np.ndarray, scale: float, lengths: float) -> np.ndarray:
    """uint8 mask of the work image (``shape``), 255 where a moving vessel's wake can lie: each box
    ``(cx, cy, length, beam, angle)`` (full px; ``scale`` full -> work px) grown by ``lengths`` of its own length
    at either end (the stern is not known here) and by ``0.36 * lengths * length`` to either side (the Kelvin
    wedge's half-angle, 19.5 deg), 0 elsewhere.

    >>> m = wake_zone_mask((40, 100), np.array([[50.0, 20.0, 10.0, 2.0, 0.0]]), 1.0, 2.0)
    >>> int(m[20, 50] > 0), int(m[20, 74] > 0), int(m[20, 80] > 0), int(m[2, 50] > 0)
    (1, 1, 0, 0)
    """
    return _fill_boxes(np.zeros(shape, np.uint8), boxes, scale,
                       lambda length, beam: (length * (1.0 + 2.0 * lengths), beam + 0.72 * lengths * length), 255)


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

    ``cm.step(image_bgr, exclude_boxes)`` returns ``(A, ok)``: the 3 x 3 transform (a homography with the
    "tilted" model, a similarity with "similarity") taking the FIRST frame's px to this frame's (identity on
    the first frame).  ``exclude_boxes`` ``(K, 5)`` are boxes in *this* frame
    whose content moves by itself (moving vessels); corners are neither taken nor used inside them.

    Each frame is registered directly against a keyframe (corners found once, tracked with LK from the
    keyframe, the last estimate as the initial guess), so per-frame errors do not accumulate as they do when
    frame-to-frame motions are chained.  A new keyframe is taken when fewer than ``rekey_fraction`` of the
    keyframe's corners still agree, chained through the old keyframe's last registration (or, when that
    failed, a frame-to-frame estimate).  When registration fails
    (``ok`` False) the last good transform is returned.  ``tilt`` is the (pitch, roll) in use (rad),
    ``tilt_fits`` counts the refitted tilts adopted.
    """

    def __init__(self, params: CMCParams = CMCParams()) -> None:
        self.params = params
        self.reset()

    def reset(self) -> None:
        self._prev: np.ndarray | None = None
        self._raw: np.ndarray | None = None
        self._bright: np.ndarray | None = None
        self._wake_boxes = np.zeros((0, 5))       # this frame's boxes whose wake zones the thin-bright mask keeps
        self._key: np.ndarray | None = None       # the keyframe's template (work image, uint8)
        self._acc: np.ndarray | None = None       # background > 0: its float32 running mean
        self._acc_n = 0                           # frames in it
        self._key_pts: np.ndarray | None = None   # (P, 1, 2) float32, work-image px of the keyframe
        self._cur_from_key = np.eye(3)            # full-image px
        self._key_from_first = np.eye(3)
        self._scale = 1.0
        self._last_step = np.eye(3)               # last frame-to-frame motion (current <- previous)
        self._shape_full = (0, 0)
        self._steady = 0                          # consecutive good estimates (the prediction needs two)
        self._key_good: int | None = None         # the keyframe's first registration's inliers
        self._key_tensors: np.ndarray | None = None  # its corners' structure tensors, once its template is frozen
        self.last_inliers = 0
        self.keyframes = 0
        self.rejected = 0                         # estimates refused as implausible jumps
        p = self.params
        self.tilt = tuple(float(v) for v in p.tilt) if p.tilt else (0.0, 0.0)   # "tilted": (pitch, roll) rad
        self.tilt_fits = 0                        # "tilted": tilt refits adopted
        self._reset_frame_state()
        self._frame = 0

    def _reset_frame_state(self) -> None:
        """What belongs to one frame size: cleared on reset and when the frames change size."""
        self._rect: np.ndarray | None = None      # tilt_rectifier of self.tilt (full px), made on demand
        self._key_matches: tuple[np.ndarray, np.ndarray] | None = None  # the keyframe's latest matched pairs
        self._tilt_sets: list[tuple[np.ndarray, np.ndarray]] = []
        self._tilt_count = 0
        self._snaps: list[tuple] = []             # tilt_baseline: (template, corners, key_from_first, frame)

    @property
    def _refits(self) -> bool:
        """Whether registrations are refitted by :meth:`_refit` (and so need structure tensors)."""
        return self.params.aperture_px > 0 and self.params.model in ("tilted", "similarity")

    @property
    def _estimating_tilt(self) -> bool:
        """The tilted model without a given tilt: the tilt is fitted on the way."""
        return self.params.model == "tilted" and not self.params.tilt

    def _work_image(self, image_bgr: np.ndarray) -> tuple[np.ndarray, float]:
        img = np.asarray(image_bgr)
        gray = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY) if img.ndim == 3 else img.astype(np.uint8)
        h, w = gray.shape
        self._shape_full = (h, w)
        scale = min(1.0, self.params.work_side / max(h, w))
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
        """Where corners may be taken: textured pixels outside the (dilated) ``exclude_boxes`` and away from
        the thin bright structure (:meth:`_bright_mask`) that lies in the wake zones of this frame's wake boxes
        (:func:`wake_zone_mask`, :meth:`step`'s ``wake_boxes``; everywhere when ``bright_near`` is 0)."""
        p = self.params
        g = gray.astype(np.float32)
        k = (p.texture_window, p.texture_window)
        var = cv2.blur(g * g, k) - cv2.blur(g, k) ** 2
        thr = p.min_texture * (p.band[2] if p.band else 1.0)      # in grey levels of the unfiltered image
        mask = np.where(var > thr ** 2, 255, 0).astype(np.uint8)
        bright = self._bright_mask()
        if bright is not None and bright.shape == mask.shape:
            if p.bright_near > 0:
                bright = cv2.bitwise_and(bright, wake_zone_mask(gray.shape, self._wake_boxes, scale, p.bright_near))
            mask[bright > 0] = 0
        return cv2.bitwise_and(mask, _box_mask(gray.shape, exclude_boxes, scale, p.box_dilate))

    def _corners(self, gray: np.ndarray, boxes: np.ndarray) -> np.ndarray | None:
        p = self.params
        pts = cv2.goodFeaturesToTrack(gray, p.max_corners, p.quality, p.min_distance,
                                      mask=self._feature_mask(gray, boxes, self._scale))
        return None if pts is None or len(pts) < p.min_inliers else pts.astype(np.float32)

    def _register(self, src_img: np.ndarray, src_pts: np.ndarray, dst_img: np.ndarray, guess: np.ndarray,
                  boxes: np.ndarray, src_tensors: np.ndarray | None = None
                  ) -> tuple[np.ndarray | None, int, tuple[np.ndarray, np.ndarray] | None]:
        """``(A, inliers, matches)``: the similarity (full px) src -> dst from corners of src, LK-tracked from
        the guess (None, 0 when it fails), and the tracked pairs ``(src, dst)`` (N, 2) full px the fit was
        made on (None when too few were tracked).  ``src_tensors``: the :func:`structure_tensors` of all
        ``src_pts`` in ``src_img`` when known (a frozen keyframe template's), else computed as needed."""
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
            return None, 0, None
        matches = (src[good], dst[good])
        if p.model == "homography":
            A, inliers = cv2.findHomography(src[good], dst[good], cv2.RANSAC, p.ransac_px, maxIters=2000,
                                            confidence=0.995)
        elif p.model == "tilted":
            R = self._rectifier()
            rs, rd = apply(R, src[good]), apply(R, dst[good])
            A, inliers = cv2.estimateAffinePartial2D(rs, rd, method=cv2.RANSAC, ransacReprojThreshold=p.ransac_px,
                                                     maxIters=2000, confidence=0.995)
            if A is not None:
                A = np.linalg.inv(R) @ self._refit(as_3x3(A), rs, rd, src_img, src_pts.reshape(-1, 2)[good],
                                                   None if src_tensors is None else src_tensors[good]) @ R
        else:
            A, inliers = cv2.estimateAffinePartial2D(src[good], dst[good], method=cv2.RANSAC,
                                                     ransacReprojThreshold=p.ransac_px, maxIters=2000,
                                                     confidence=0.995)
            if A is not None and p.model == "similarity":
                A = self._refit(as_3x3(A), src[good], dst[good], src_img, src_pts.reshape(-1, 2)[good],
                                None if src_tensors is None else src_tensors[good])
        if A is None or inliers is None or int(inliers.sum()) < p.min_inliers or not np.all(np.isfinite(A)):
            return None, 0, matches
        A = as_3x3(A)
        if p.model == "similarity+h" and int(inliers.sum()) >= p.min_homography_inliers:
            A = self._refine_homography(A, src[good][inliers.ravel() > 0], dst[good][inliers.ravel() > 0])
        A = A / A[2, 2] if abs(A[2, 2]) > 1e-12 else A
        det = float(np.linalg.det(A[:2, :2]))
        if not 0.25 < det < 4.0 or np.abs(A[2, :2]).max() > 1e-2:    # not a drone's frame-to-frame motion
            return None, 0, matches
        return A, int(inliers.sum()), matches

    def _refit(self, S: np.ndarray, src: np.ndarray, dst: np.ndarray, src_img: np.ndarray,
               src_work: np.ndarray, G: np.ndarray | None = None) -> np.ndarray:
        """``aperture_px`` > 0: the RANSAC similarity ``S`` refitted on all the pairs ``src`` -> ``dst`` (N, 2)
        by :func:`similarity_wls`, each weighed by its structure tensor in ``src_img`` at ``src_work`` (work
        px; or ``G``, those tensors already made), Huber at ``aperture_px``: many noisy, partly one-dimensional
        tracks beat RANSAC's few."""
        p = self.params
        if p.aperture_px <= 0 or len(src) < p.min_inliers:
            return S
        if G is None:
            G = structure_tensors(src_img, src_work, p.lk_window)
        tr = G[:, 0, 0] + G[:, 1, 1]
        g0 = 0.5 * float(np.median(tr))
        if not g0 > 0:
            return S
        G = G / g0 / np.maximum(tr / g0 / 8.0, 1.0)[:, None, None]    # median ~ identity, none above 4x it
        return similarity_wls(src, dst, G, S, c=p.aperture_px, cut=4.0 * p.aperture_px)

    @property
    def ground_from_image(self) -> np.ndarray:
        """3 x 3: the current image's px -> the px of a nadir camera at the same place (:func:`tilt_rectifier`
        of the GIVEN tilt, ``CMCParams.tilt``), in which the water plane is seen without perspective: a vessel
        at constant velocity on the water moves at constant velocity there.  The identity with a model other
        than ``"tilted"``, before the first frame, for a tilt of zero, and for an estimated tilt: on the
        simulator's scenes the estimate is degrees off (moving-uav: (6.8, -7.4) deg against the true (7.6,
        -3.9); random traffic with a flying drone, seeds 0 and 1: (-5.3, 10.4) against (-7.4, 4.4) and (4.6,
        -15.6) against (7.1, 4.7), the fit's rms 7-17 px) and wanders to -4 to -7 deg of pitch over a hovering
        nadir camera, where it is unobservable; mapping the TTC's inputs through it held the true contact in
        92 % of the estimates against 95 % without (random traffic with a hovering drone, seed 0), while with
        the tilt given it went from 55 to 90 % (flying, seed 0) (``harborwatch.pipeline``, *Tilted cameras*).
        :attr:`CMCParams.ground_frame` says beforehand which it will be."""
        if not self.params.ground_frame or self._shape_full == (0, 0):
            return np.eye(3)
        return self._rectifier().copy()

    def _rectifier(self) -> np.ndarray:
        """The current tilt's :func:`tilt_rectifier` (full px; cached until the tilt changes)."""
        if self._rect is None:
            h, w = self._shape_full
            self._rect = tilt_rectifier(w, h, self.params.fov_deg, *self.tilt)
        return self._rect

    def _keep_tilt_set(self, matches: tuple[np.ndarray, np.ndarray] | None) -> bool:
        """Keep a registration's matched pairs (up to 200 of them) for the tilt fit, when there are enough
        that moved."""
        if matches is None:
            return False
        a, b = matches
        if len(a) < self.params.min_inliers or float(np.median(np.linalg.norm(b - a, axis=1))) < 2.0:
            return False                                 # too few, or too little motion to tell anything
        idx = np.unique(np.linspace(0, len(a) - 1, min(len(a), 200)).astype(int))
        self._tilt_sets = (self._tilt_sets + [(a[idx], b[idx])])[-self.params.tilt_sets:]
        return True

    def _long_baseline_set(self, gray: np.ndarray, boxes: np.ndarray, cur_from_first: np.ndarray) -> bool:
        """``tilt_baseline`` > 0 (called every ``tilt_every`` frames): the keyframe's template is set aside;
        the oldest set aside, once ``tilt_baseline`` frames old, is registered to the current frame (the chain
        of estimates as the guess) and those matches kept for the tilt fit (the tilt's trace in the matches
        grows with the motion between their frames).  True when a set was kept."""
        kept = False
        if self._snaps and self._frame - self._snaps[0][3] >= self.params.tilt_baseline:
            tmpl, pts, key_from_first, _ = self._snaps.pop(0)
            _, _, matches = self._register(tmpl, pts, gray, cur_from_first @ np.linalg.inv(key_from_first), boxes)
            kept = self._keep_tilt_set(matches)
        if self._key_pts is not None:
            self._snaps.append((self._key.copy(), self._key_pts.copy(), self._key_from_first.copy(), self._frame))
        return kept

    def _update_tilt(self, gray: np.ndarray, boxes: np.ndarray, cur_from_first: np.ndarray) -> None:
        """"tilted" with the tilt unknown, after a keyframe registration: every ``tilt_every`` frames keep a
        match set (``tilt_baseline`` > 0: a long-baseline one, :meth:`_long_baseline_set`; else this
        registration's, when it moved), refit the tilt on the kept sets, and adopt a changed tilt with a new
        keyframe here (the estimates so far stay as they were; no jump)."""
        p = self.params
        self._tilt_count += 1
        if self._tilt_count < p.tilt_every:
            return
        self._tilt_count = 0
        if p.tilt_baseline > 0:
            if not self._long_baseline_set(gray, boxes, cur_from_first):
                return
        elif not self._keep_tilt_set(self._key_matches):
            return
        else:
            self._key_matches = None                     # kept once: a failing next frame must not keep it again
        if len(self._tilt_sets) < 2:
            return
        h, w = self._shape_full
        pitch, roll, _ = fit_tilt(self._tilt_sets, w, h, p.fov_deg, self.tilt, p.max_tilt_deg)
        if max(abs(pitch - self.tilt[0]), abs(roll - self.tilt[1])) < np.radians(self.params.tilt_step_deg):
            return
        self.tilt = (pitch, roll)
        self._rect = None
        self.tilt_fits += 1
        if p.tilt_rekey:
            self._new_key(gray, boxes, cur_from_first, self._cur_from_key)

    def _warp_work(self, img: np.ndarray, dst_from_src: np.ndarray) -> np.ndarray:
        """float32 work image ``img`` warped by the full-px homography ``dst_from_src``; NaN outside."""
        sc = self._scale
        S = np.diag([sc, sc, 1.0])
        M = S @ dst_from_src @ np.linalg.inv(S)
        h, w = img.shape
        return cv2.warpPerspective(img.astype(np.float32, copy=False), M, (w, h), flags=cv2.INTER_LINEAR,
                                   borderMode=cv2.BORDER_CONSTANT, borderValue=float("nan"))

    def _accumulate(self, gray: np.ndarray) -> None:
        """``background`` > 0: the current frame (registered: ``_cur_from_key``) into the keyframe's template."""
        if self._acc is None or self._acc_n >= self.params.background:
            return
        d = self._warp_work(gray, np.linalg.inv(self._cur_from_key)) - self._acc
        np.nan_to_num(d, copy=False, nan=0.0)
        self._acc_n += 1
        self._acc += d / self._acc_n
        self._key = np.clip(self._acc + 0.5, 0, 255).astype(np.uint8)

    def _frozen_key_tensors(self) -> np.ndarray | None:
        """The :func:`structure_tensors` of the keyframe's corners in its template, made once the template
        no longer changes (``background`` frames averaged, or ``background`` off); None before."""
        if self._key_pts is None or (self._acc is not None and self._acc_n < self.params.background):
            return None
        if self._key_tensors is None:
            self._key_tensors = structure_tensors(self._key, self._key_pts.reshape(-1, 2), self.params.lk_window)
        return self._key_tensors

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

    def _new_key(self, gray: np.ndarray, boxes: np.ndarray, cur_from_first: np.ndarray,
                 cur_from_key: np.ndarray | None = None) -> None:
        """A new keyframe at the current frame ``gray``; ``cur_from_key``: this frame from the old keyframe
        (``background`` > 0: the old template is carried over, warped, where it covers the new view)."""
        n = self.params.background
        if n > 0 and cur_from_key is not None and self._acc is not None and self._acc.shape == gray.shape:
            acc = self._warp_work(self._acc, cur_from_key)
            g = gray.astype(np.float32)
            bad = np.isnan(acc)
            acc[bad] = g[bad]
            self._acc_n = max(min(self._acc_n, n) // 2, 1) + 1      # the carried template, then this frame
            acc += (g - acc) / self._acc_n
            self._acc = acc
            self._key = np.clip(acc + 0.5, 0, 255).astype(np.uint8)
        else:
            self._acc = gray.astype(np.float32) if n > 0 else None
            self._acc_n = 1
            self._key = gray
        self._key_pts = self._corners(self._key, boxes)
        self._key_from_first = cur_from_first
        self._cur_from_key = np.eye(3)
        self._key_good = None
        self._key_matches = None
        self._key_tensors = None
        self.keyframes += 1

    def step(self, image_bgr: np.ndarray, exclude_boxes: np.ndarray | None = None,
             wake_boxes: np.ndarray | None = None) -> tuple[np.ndarray, bool]:
        """``(current_from_first 3 x 3, ok)`` for the next frame ``image_bgr`` (H, W, 3) uint8 (or grey).
        ``exclude_boxes`` ``(K, 5)``: this frame's moving vessels, whose pixels are not used; ``wake_boxes``: the
        vessels whose wakes may lie in the view, where thin bright structure is not used either (``bright_near``;
        default ``exclude_boxes``; a tracker adds its moving tracks, so that a vessel missed in a frame keeps its
        zone)."""
        gray, scale = self._work_image(image_bgr)
        self._frame += 1
        boxes = np.zeros((0, 5)) if exclude_boxes is None else np.asarray(exclude_boxes, np.float64).reshape(-1, 5)
        self._wake_boxes = boxes if wake_boxes is None else np.asarray(wake_boxes, np.float64).reshape(-1, 5)
        prev = self._prev
        self._prev = gray
        self.last_inliers = 0
        if prev is None or prev.shape != gray.shape:
            self._scale = scale
            first = np.eye(3) if prev is None else self._cur_from_key @ self._key_from_first
            self._last_step = np.eye(3)
            self._steady = 0
            self._reset_frame_state()                     # of the former frame size
            self._new_key(gray, boxes, first)
            return first, prev is None
        before = self._cur_from_key @ self._key_from_first
        pred = self._last_step @ before                   # constant frame-to-frame motion
        keys = self.keyframes
        est, ok, refused = self._estimate(gray, boxes, prev, before, pred)
        if refused:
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

    def _refused(self, est: np.ndarray, pred: np.ndarray) -> bool:
        """Whether :meth:`step` refuses the estimate ``est`` as a jump from the constant-motion prediction
        ``pred`` (once two estimates in a row succeeded)."""
        return self._steady >= 2 and self._departure(est, pred) > self.params.max_jump_px

    def _departure(self, A: np.ndarray, B: np.ndarray) -> float:
        """Largest distance (full px) between the images of the frame's corners under ``A`` and ``B``."""
        h, w = self._shape_full
        c = np.array([[0.0, 0.0], [w - 1, 0.0], [0.0, h - 1], [w - 1, h - 1]])
        d = apply(A, c) - apply(B, c)
        return float(np.max(np.hypot(d[:, 0], d[:, 1]))) if np.all(np.isfinite(d)) else np.inf

    def _estimate(self, gray: np.ndarray, boxes: np.ndarray, prev: np.ndarray, before: np.ndarray,
                  pred: np.ndarray) -> tuple[np.ndarray, bool, bool]:
        """Register ``gray`` against the keyframe (rekeying when worn out); ``(current_from_first, ok,
        refused)``, ``refused`` when ``ok`` but a jump from the constant-motion prediction ``pred``
        (:meth:`_refused`): such an estimate is kept out of the keyframe template and the tilt fit, and
        :meth:`step` returns the prediction instead."""
        A, n, matches = (None, 0, None)
        if self._key_pts is not None:
            A, n, matches = self._register(self._key, self._key_pts, gray, self._cur_from_key, boxes,
                                           self._frozen_key_tensors() if self._refits else None)
        if matches is not None:
            self._key_matches = matches                   # the keyframe's latest (longest-baseline) pairs
        if A is not None and self._key_good is None:
            self._key_good = n          # corners that agree on the keyframe's first registration
        if A is not None and n >= max(self.params.min_inliers, self.params.rekey_fraction * self._key_good):
            self._cur_from_key = A
            self.last_inliers = n
            out = A @ self._key_from_first
            if self._refused(out, pred):
                return out, True, True                    # it must not enter the template
            self._accumulate(gray)
            if self._estimating_tilt:
                self._update_tilt(gray, boxes, out)
            return out, True, False
        # the keyframe is worn out (or failed): chain through its last registration (rekey_from_key) or one
        # frame-to-frame step, then start a new keyframe here
        if self._estimating_tilt and self.params.tilt_baseline <= 0:
            self._keep_tilt_set(self._key_matches)      # its longest baseline: the most telling for the tilt
            self._key_matches = None
        step = None
        if A is not None and self.params.rekey_from_key:
            step = A @ np.linalg.inv(self._cur_from_key)
        prev_pts = self._corners(prev, np.zeros((0, 5))) if step is None else None
        if prev_pts is not None:
            step, n, _ = self._register(prev, prev_pts, gray, self._last_step, boxes)
        if step is None and A is not None:
            step, n = A @ np.linalg.inv(self._cur_from_key), n   # a weak keyframe fit beats nothing
        ok = step is not None
        cur_from_first = (step if ok else self._last_step) @ before
        self.last_inliers = n if ok else 0
        refused = ok and self._refused(cur_from_first, pred)   # a refused step must not warp the template over
        self._new_key(gray, boxes, cur_from_first,
                      cur_from_first @ np.linalg.inv(self._key_from_first) if ok and not refused else None)
        return cur_from_first, ok, refused


__all__ = ["CameraMotion", "CMCParams", "apply", "as_3x3", "fit_tilt", "jacobian", "linear_part",
           "motion_through_jacobians", "outline_shifts", "pad_outlines", "pad_points", "prefilter",
           "shift_by_outlines", "similarity_lsq", "similarity_wls", "state_motion_in_image", "states_in_image",
           "structure_tensors", "thin_bright_mask", "tilt_rectifier", "transform_box_outlines", "transform_boxes",
           "transform_boxes_with_outlines", "view_point_velocities", "wake_zone_mask", "wide_blur"]
