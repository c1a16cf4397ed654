"""Deep SORT for oriented boxes: Kalman prediction, matching cascade, rotated-IoU matching, track life.

One call per frame::

    >>> import numpy as np, harborwatch as hw
    >>> trk = Tracker(n_init=2)
    >>> for k in range(3):
    ...     det = hw.Detections(boxes=[[100.0 + 2 * k, 50.0, 80.0, 20.0, 0.0]], scores=[0.9], classes=[0])
    ...     tracks = trk.update(det, time_s=k / 10)
    >>> tracks.ids.tolist(), tracks.status.tolist()
    ([1], ['confirmed'])

Per frame (``update(detections, time_s, image_bgr=None, image_size=None)``):

1. *Clock*: ``dt`` is the difference of timestamps in seconds.  A repeated timestamp (``dt == 0``) predicts
   nothing; a timestamp earlier than the last is counted in ``warnings["time_backwards"]`` and treated like a
   repeated one (no prediction), after which time runs on from the new clock (the jump is absorbed in an
   offset, so track ages and velocities are unaffected).
2. *Clean input*: rows with a non-finite box or a non-positive size are dropped (``warnings["bad_boxes"]``),
   scores below ``min_score`` are dropped (below ``low_score`` when it is set), boxes are normalised
   (``length >= beam``), and a detection that overlaps a higher-scoring one with rotated IoU above
   ``dedup_iou`` is dropped as a duplicate.
3. *Camera motion* (when ``image_bgr`` is given and ``camera_motion``): the image motion against the static
   scene (:mod:`.motion`: by default a similarity in the frame rectified for the camera's tilt, i.e. a
   homography in image px) maps every image into a stabilised reference frame (the first image's; with the
   camera's tilt GIVEN, ``CMCParams.tilt``, the first image rectified for it, :attr:`Tracker.ground_from_image`
   at the first frame, where a vessel at constant velocity on the water moves at constant velocity as the
   filter assumes); track states live there, so their velocities are relative to the water (the boxes of
   moving detections, the second stage's included, are kept out of its estimate).  A detection's box goes
   there with its centre from its outline (mask hull, else its corners) mapped point by point, and a track's
   box comes back through its last hull (``outline_centres``): under a tilted camera the box centre mapped as
   a point is no fixed point of the vessel (:meth:`Tracker._boxes_in_reference`).
4. *Predict* every track by ``dt``.  On a frame whose camera motion is not compensated (no image, compensation
   off, or its estimate failed) the centre's acceleration floor is raised to ``uncompensated_accel_px``: the
   drone's own motion is then in the measurements, and the low default of :class:`.kalman.KalmanParams`
   (meant for velocities relative to the water) would lag it.
5. *Associate*: confirmed tracks, in the cascade by the number of updates since they were last seen, with the
   cost ``lambda_motion * d2 / gate + (1 - lambda_motion) * cosine`` gated by the squared Mahalanobis distance
   ``d2 <= gate`` (chi-square 95 %, 5 dof) and the cosine distance ``<= max_cosine_distance``; without
   embeddings the cost is ``d2 / gate``.  Then tentative tracks and the confirmed tracks left (Deep SORT: only
   those missed once; here ``iou_max_misses``, all by default: vessels seen from above never overlap, so a
   coasting track's box overlapping a detection is strong evidence), against the detections left, on
   ``1 - rotated IoU <= max_iou_distance``.  All of this on the detections scoring at least ``min_score``.
   With ``low_score`` set (ByteTrack's second association, Zhang et al. 2022), the confirmed tracks still
   unmatched then take the detections scoring in ``[low_score, min_score)`` on ``1 - rotated IoU <=
   low_iou_distance``: a vessel whose score dips under the threshold for a few frames keeps its track and
   its updates, while such detections alone never start one.  With ``low_n_init`` set too, they may: a
   low-score detection left unmatched starts a tentative track, tentative tracks join the second stage, and
   a track is confirmed after ``n_init`` hits at ``min_score`` or above, or after ``low_n_init`` hits in all
   (consecutive frames, unless ``tentative_max_age_s`` lets a tentative track outlive short gaps: a vessel
   that scores just under the threshold in every frame is tracked once it has persisted that long, a
   flickering false positive is not).
   *Vessels cut by the image border* (:mod:`.border`; when the image or ``image_size`` is known and
   ``border_px`` is set): a detection whose box end lies on the border (within ``border_px``) sees
   only the vessel's visible part, so in every stage it is compared with the part of each prediction inside
   the image; once matched, it is lengthened to its track's size along the cut axis (its uncut end kept),
   and that size counts as unmeasured in the correction.  A cut box whose angle turned (the last corner of a
   hull crossing the border at an angle gives a box lying along the border) moves its track and measures
   nothing else; a last stage lets a cut detection left over join a recently seen track whose predicted
   hull, cut by the border too, holds its centre.  A vessel leaving the frame then keeps its whole hull,
   beyond the edge, instead of shrinking with what is left in view.
6. *Life*: matched tracks are corrected (their process noise adapts to their innovations, see
   :func:`.kalman.adapt_noise_scale`); a tentative track is confirmed after ``n_init`` hits and deleted on
   its first miss (or, with ``tentative_max_age_s`` > 0, once unseen for longer than that: a vessel whose
   detections come and go is then confirmed after ``n_init`` hits with gaps between them; with
   ``confirm_first_frame``, the first frame's detections at ``min_score`` or above start confirmed, as in
   ByteTrack, since no history can be asked of them), and is not confirmed while it moves faster than ``max_speed_lengths`` of its own lengths per
   second (no vessel does; a bird or drone crossing close to the lens does); a confirmed one is deleted ``max_age_s`` seconds after its last match, or at once when it
   coasts on top of a matched track (rotated IoU above ``merge_iou``: the same vessel followed twice; the
   older identity survives, taking the state of a fresh track, or only this frame's detection from an older
   one that reached across from something else, see ``_duplicates``); unmatched detections start tentative
   tracks.

Output (:class:`harborwatch.Tracks`): confirmed tracks matched now (status ``"confirmed"``), confirmed tracks
coasting for at most ``report_lost_s`` seconds (``"lost"``) unless their box lies wholly outside the image
(``report_out_of_view``: the vessel left the view), and tentative ones if ``report_tentative``;
boxes in the current image's px; ``velocities`` (px/s) and their ``covariances`` (px^2/s^2) relative to the
stabilised scene, expressed in the current image's axes, and ``state_covariances`` of the centre and velocity
together (4 x 4, for the TTC interval); ``headings`` the direction of the velocity
(``atan2(vy, vx)``, radians, image y down) or NaN while the speed is below ``heading_min_speed`` px/s or below
``heading_sigmas`` standard deviations of its own uncertainty.

*Velocity covariance and the compensation's drift.*  The filter's covariance knows its own errors, not the
camera-motion compensation's: the stabilised frame drifts slowly against the water (the compensation cannot
see it), and that drift is in every velocity.  The reported ``covariances`` and the velocity block of
``state_covariances`` therefore add ``(cmc_drift_fraction * camera_speed)^2`` per axis (in the reference
frame, then mapped like the rest), ``camera_speed`` the camera's own image speed over the scene
(:attr:`Tracker.camera_speed`: 0 for a still camera, 5-15 px/s for the simulator's hovering drones, 16-22
for the flying one).  The filter's state and the velocities themselves are untouched.  The fraction, 2 %, was
chosen on Table 1's seeds 0-4 (the share of constant-velocity vessels' velocity errors beyond the chi-square
95 % bound, 5 % for an honest covariance, averaged 3.4 % over the twenty runs with 2 %, against 11.2 %
without the term; a constant 0.15 px/s instead left 29 % at moving-uav seeds 3 and 4), and measured on the
held-out seeds 5-9 (README, *Is each track's velocity covariance honest?*).  The TTC interval samples these
covariances as they are, each track's independently.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np

from harborwatch.geometry import box_corners, normalize_boxes, rotated_nms
from harborwatch.geometry.boxes import box_axis_ends
from harborwatch.geometry.homography import apply
from harborwatch.types import CLASSES, Detections, Tracks

from . import border
from . import kalman as kf
from .assign import (INFTY_COST, cosine_distance, gate, iou_cost, matching_cascade, min_cost_matching,
                     overlap_candidates)
from .motion import (CameraMotion, CMCParams, jacobian, pad_outlines, pad_points, shift_by_outlines,
                     state_motion_in_image, transform_box_outlines, transform_boxes, view_point_velocities)

_HALF_PI = np.pi / 2
#: The border's last stage (``Tracker._associate_inside``) takes tracks unseen at most this long, s.  A hull's
#: last corner in view can go undetected for a few frames (static-1 at seed 3: a ferry's, 0.1 s at 30 fps);
#: born again as a new track, it then handed that track's corner-sized state to the old one.
INSIDE_MAX_UNSEEN_S = 0.5
#: ... and whose predicted box's part in view is under this share of its length (not a craft moored along the
#: border, its prediction a few px past it: static-1 at seed 0, whose top-edge craft joined its track through
#: this stage and lost 0.18 MOTA; at 0.5, static-2 seed 3's craft leaving through the top, still half in view,
#: did not, and a new track born on its corner took over, 38 false positives).
INSIDE_MAX_VISIBLE = 0.8
#: A box the border cut that is shorter than ``SQUAT_CUT_ASPECT`` times its beam and than ``SQUAT_CUT_SHARE``
#: of its track's length, and whose axes lie along the image's (within ``SNAPPED_CUT_RAD``), gives only its
#: position, as one that turned does (``Tracker._complete_cut``).  Such a box is the border's more than the
#: hull's: the learned detector's mask of a hull's last part in view, blurred at the cut, gave boxes lying
#: along the cut (moving-uav at seed 3: a 340 px ship leaving through the left edge while turning, its last
#: 60-90 px read at 0.000 rad against the true 0.08-0.16; its angle turned the whole hull the track held, the
#: far end 50 px off, 112 false positives).  A clean mask's box follows the hull's sides, not the image axes,
#: and keeps its angle.
SQUAT_CUT_ASPECT, SQUAT_CUT_SHARE, SNAPPED_CUT_RAD = 2.0, 0.8, 0.02


def _to_box_units(points: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """Points ``(M, K, 2)`` px in the axes of ``boxes`` ``(M, 5)``, as fractions of each one's length and beam."""
    c, s_ = np.cos(boxes[:, 4])[:, None], np.sin(boxes[:, 4])[:, None]
    d = points - boxes[:, None, :2]
    return np.stack([(d[..., 0] * c + d[..., 1] * s_) / np.maximum(boxes[:, 2:3], 1e-9),
                     (-d[..., 0] * s_ + d[..., 1] * c) / np.maximum(boxes[:, 3:4], 1e-9)], axis=-1)


def _from_box_units(units: np.ndarray, angles0: np.ndarray, boxes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The inverse of :func:`_to_box_units`: points ``(M, K, 2)`` in box units, taken at ``angles0`` ``(M,)``,
    placed on ``boxes`` ``(M, 5)``, turned by π where a box's angle reads the other way round (boxes are
    π-periodic).  Also returns ``(M,)`` bool: False where a box's long side turned against its shape's (a
    nearly square box whose length and beam swapped), whose points are then not to be used."""
    d = (boxes[:, 4] - angles0 + np.pi) % (2 * np.pi) - np.pi            # in [-π, π)
    ok = ~((np.abs(d) > np.pi / 4) & (np.abs(d) < 3 * np.pi / 4))
    a = boxes[:, 4] + np.where(np.abs(d) >= 3 * np.pi / 4, np.pi, 0.0)
    c, s_ = np.cos(a)[:, None], np.sin(a)[:, None]
    u, v = units[..., 0] * boxes[:, 2:3], units[..., 1] * boxes[:, 3:4]
    return np.stack([boxes[:, 0:1] + u * c - v * s_, boxes[:, 1:2] + u * s_ + v * c], axis=-1), ok


@dataclass(frozen=True)
class TrackerParams:
    """Settings of :class:`Tracker` (time in s, distances in px)."""

    n_init: int = 3                    # hits to confirm a track
    max_age_s: float = 3.0             # a confirmed track unseen this long is deleted, s
    tentative_max_age_s: float = 0.0   # a tentative track unseen longer than this is deleted, s (0: at its first
                                       # miss, as in Deep SORT: its n_init hits are then consecutive)
    confirm_first_frame: bool = False  # the first frame's detections at min_score or above start confirmed tracks
                                       # (ByteTrack's rule: with no history yet, no hits can be asked of them)
    gate: float = kf.CHI2_95_5         # squared Mahalanobis gate (chi-square 95 %, 5 dof)
    max_cosine_distance: float = 0.3   # appearance gate
    lambda_motion: float = 0.0         # weight of the Mahalanobis term in the cascade cost (0: appearance only)
    gallery_budget: int = 100          # descriptors kept per track
    max_iou_distance: float = 0.7      # rotated-IoU stage gate (1 - IoU)
    cascade_depth: int | None = None   # distinct miss levels matched in the cascade (None: all)
    iou_max_misses: int | None = None  # confirmed tracks missed at most this many updates join the IoU stage
                                       # (None: all; Deep SORT uses 1)
    merge_iou: float = 0.1             # a coasting track overlapping a matched one this much is a duplicate
    max_speed_lengths: float = 5.0     # a track faster than this many of its lengths per second is no vessel
    min_score: float = 0.0             # detections below are ignored (but see low_score)
    low_score: float | None = None     # ByteTrack's second stage: detections scoring in [low_score, min_score) may
                                       # only extend confirmed tracks the other stages left unmatched (rotated IoU
                                       # >= 1 - low_iou_distance); they start no track.  None: off
    low_iou_distance: float = 0.5      # the second stage's gate on 1 - rotated IoU
    low_n_init: int | None = None      # with low_score: low-score detections left unmatched start tentative tracks
                                       # too, tentative tracks join the second stage, and a track is confirmed after
                                       # n_init hits scoring >= min_score or low_n_init hits in all (consecutive:
                                       # a tentative track dies at its first miss, unless
                                       # tentative_max_age_s).  None: off
    dedup_iou: float = 0.8             # duplicate detections above this rotated IoU are dropped
    report_lost_s: float = 1.0         # coasting confirmed tracks are reported this long, s
    report_out_of_view: bool = False   # report coasting tracks whose box lies wholly outside the image too (they
                                       # left the view; kept for max_age_s all the same, to take up a return)
    report_tentative: bool = False
    camera_motion: bool = True         # compensate camera motion when an image is given
    outline_centres: bool = True       # boxes go into the stabilised frame with their centres from their outlines
                                       # (mask hulls, else box corners) mapped point by point, exact under the
                                       # camera's perspective (motion.transform_boxes_with_outlines); False: the
                                       # centre mapped as a point
    static_speed: float = 3.0          # px/s: tracks slower than this count as static scene for CMC
    heading_min_speed: float = 2.0     # px/s
    heading_sigmas: float = 3.0
    offline: bool = False              # keep each track's history for the RTS smoother (offline.py)
    record_sizes: bool = False         # keep each confirmed track's whole detected boxes in image px, for the
                                       # camera tilt from the vessels' sizes (Tracker.tilt_from_sizes, size_tilt.py)
    adaptive_noise: bool = True        # per-track process-noise scale by covariance matching (kalman.py)
    adaptive_rate: float = 0.1
    adaptive_max: float = 100.0
    kalman: kf.KalmanParams = field(default_factory=kf.KalmanParams)
    border_px: float | None = 3.0      # detections whose end lies on the image border within this many px are
                                       # cut by it: matched by their visible part, completed from their track
                                       # (border.py).  None: off
    uncompensated_accel_px: float = 1.0  # px/s^2: centre acceleration floor on frames whose camera motion is not
                                         # compensated (no image, compensation off or failed): the drone's own
                                         # drift and yaw are then unmodelled acceleration in image px
    cmc_drift_fraction: float = 0.02   # the compensation's velocity error, as this fraction of the camera's own
                                       # image speed over the scene (px/s, ``Tracker.camera_speed``), added to each
                                       # reported velocity covariance (isotropic, in the reference frame): the filter
                                       # cannot see the stabilised frame's drift (module doc, *Output*).  0: the
                                       # filter's covariance alone
    cmc: CMCParams = field(default_factory=CMCParams)


#: s: the time constant over which :attr:`Tracker.camera_speed` averages the view's motion.
CAMERA_SPEED_TAU_S = 1.0


def check_tentative_max_age(value: Any, upper: float | None = None, name: str = "tentative_max_age_s") -> float:
    """``value`` as the seconds a tentative track may go unseen (``TrackerParams.tentative_max_age_s``): a
    finite number (not a bool, not text) in ``[0, upper]``, ``upper`` by default the tracker's default
    ``max_age_s``; ``ValueError`` naming ``name`` else.

    >>> check_tentative_max_age(0.2), check_tentative_max_age(1, upper=2.0)
    (0.2, 1.0)
    """
    upper = TrackerParams.max_age_s if upper is None else float(upper)
    ok = not isinstance(value, bool) and isinstance(value, (int, float, np.integer, np.floating))
    if not (ok and np.isfinite(value) and 0.0 <= value <= upper):
        raise ValueError(f"{name} must be seconds in [0, {upper:g}], got {value!r}")
    return float(value)


def score_floor(min_score: float, low_score: float | None = None) -> float:
    """The lowest detection score a tracker with these settings takes: ``min_score``, or the second stage's
    ``low_score`` below it.

    >>> score_floor(0.85), score_floor(0.85, 0.7), score_floor(0.85, 0.9)
    (0.85, 0.7, 0.85)
    """
    return float(min_score) if low_score is None else min(float(min_score), float(low_score))


class Tracker:
    """Online multi-vessel tracker (see the module docstring).  ``Tracker(**params)`` or
    ``Tracker(params=TrackerParams(...))``; keyword arguments override fields of ``params``."""

    def __init__(self, params: TrackerParams | None = None, **overrides: Any) -> None:
        params = params or TrackerParams()
        names = {f.name for f in fields(TrackerParams)}
        unknown = set(overrides) - names
        if unknown:
            raise TypeError(f"unknown tracker parameter(s): {', '.join(sorted(unknown))}")
        self.params = replace(params, **overrides)
        if self.params.n_init < 1 or self.params.max_age_s < 0:
            raise ValueError("n_init must be >= 1 and max_age_s >= 0")
        check_tentative_max_age(self.params.tentative_max_age_s, upper=self.params.max_age_s)
        ln = self.params.low_n_init
        if ln is not None and (isinstance(ln, bool) or not isinstance(ln, (int, np.integer))
                               or ln < self.params.n_init or self.params.low_score is None):
            raise ValueError(f"low_n_init must be None or an integer >= n_init ({self.params.n_init}) with "
                             f"low_score set, got {ln!r} (low_score {self.params.low_score!r})")
        cdf = self.params.cmc_drift_fraction
        if isinstance(cdf, bool) or not isinstance(cdf, (int, float, np.integer, np.floating)) or \
                not (np.isfinite(cdf) and cdf >= 0):
            raise ValueError(f"cmc_drift_fraction must be a finite number >= 0, got {cdf!r}")
        bp = self.params.border_px
        if bp is not None and not (np.isfinite(bp) and bp >= 0):
            raise ValueError(f"border_px must be None or a finite px >= 0, got {bp!r}")
        lo = self.params.low_score
        if lo is not None and not (np.isfinite(lo) and lo <= self.params.min_score) or \
                not 0.0 < self.params.low_iou_distance <= 1.0:
            raise ValueError(f"low_score must be None or a finite score <= min_score ({self.params.min_score}), and "
                             f"low_iou_distance in (0, 1]; got {lo!r}, {self.params.low_iou_distance!r}")
        self.warnings: dict[str, int] = {"bad_boxes": 0, "time_backwards": 0, "repeated_time": 0,
                                         "duplicates": 0, "camera_motion_failed": 0, "merged": 0,
                                         "implausible_speed": 0}
        self._next_id = 1
        self._clock: float | None = None   # internal, never decreasing
        self._offset = 0.0                 # internal clock = time_s + offset
        self._ref_from_cur = np.eye(3)     # stabilised reference frame <- current image (and its inverse kept)
        self._cmc = CameraMotion(self.params.cmc)
        self._ground_ref: np.ndarray | None = None   # the reference frame <- the first image (a given tilt's rectifier)
        self._first_from_ground_ref = np.eye(3)      # its inverse
        self._compensated = False
        self._view_sweep = 0.0             # px: the farthest the view's centre has been from where it began
        self._view_velocity: np.ndarray | None = None   # (5, 2) px/s: the view's corners and centre over the
                                                         # reference frame, averaged (view_point_velocities)
        self._cut = np.zeros(0, bool)      # this frame: detections cut by the image border
        self._touch = np.zeros(0, bool)    # this frame: detections whose mask has a pixel on the image border
        self._visible: np.ndarray | None = None   # this frame: track means with their boxes' visible parts
        self._size: tuple[int, int] | None = None   # this frame's (width, height) px, when known
        self._clipped = np.zeros(0, bool)  # this frame: tracks whose predicted box the border cuts
        self.frame_count = 0
        self.history: dict[int, dict[str, list]] = {}
        self._size_obs: list[tuple] = []    # record_sizes, per frame: (track ids, frame, boxes, hulls)
        self._alloc(0)

    # ---------------------------------------------------------------- state arrays (one row per track)
    def _alloc(self, n: int) -> None:
        self.means = np.zeros((n, 10))
        self.covs = np.zeros((n, 10, 10))
        self.ids = np.zeros(n, np.int64)
        self.hits = np.zeros(n, np.int64)
        self.high_hits = np.zeros(n, np.int64)   # hits by detections scoring >= min_score
        self.misses = np.zeros(n, np.int64)
        self.confirmed = np.zeros(n, bool)
        self.last_seen = np.zeros(n)
        self.born = np.zeros(n)
        self.class_votes = np.zeros((n, len(CLASSES)))
        self.last_score = np.full(n, np.nan)
        self.q_scale = np.ones(n)
        self.galleries: list[deque] = []
        self.hulls: list = []
        self.shapes: list = []             # per track: its last mask hull in the reference frame, in box units
                                           # (:func:`_to_box_units`), or None
        self._det_shapes: list = []        # the same for this frame's detections

    def _keep(self, keep: np.ndarray) -> None:
        idx = np.flatnonzero(keep)
        for name in ("means", "covs", "ids", "hits", "high_hits", "misses", "confirmed", "last_seen", "born",
                     "class_votes", "last_score", "q_scale"):
            setattr(self, name, getattr(self, name)[idx])
        self.galleries = [self.galleries[i] for i in idx]
        self.hulls = [self.hulls[i] for i in idx]
        self.shapes = [self.shapes[i] for i in idx]

    def __len__(self) -> int:
        return len(self.ids)

    # ---------------------------------------------------------------- input
    def _clean(self, det: Detections) -> Detections:
        p = self.params
        if len(det) == 0:
            return det
        b = det.boxes
        ok = np.all(np.isfinite(b), axis=1) & (b[:, 2] > 0) & (b[:, 3] > 0) & np.isfinite(det.scores)
        self.warnings["bad_boxes"] += int((~ok).sum())
        ok &= det.scores >= score_floor(p.min_score, p.low_score)
        det = det.select(ok) if not ok.all() else det
        if len(det) == 0:
            return det
        det = Detections(boxes=normalize_boxes(det.boxes), scores=det.scores, classes=det.classes, masks=det.masks,
                         mask_origins=det.mask_origins, hulls=det.hulls, embeddings=det.embeddings)
        if len(det) > 1 and p.dedup_iou < 1.0:
            det = self._dedup(det)
        return det

    def _dedup(self, det: Detections) -> Detections:
        cand = overlap_candidates(det.boxes, det.boxes)
        np.fill_diagonal(cand, False)
        near = np.flatnonzero(cand.any(axis=1))      # only boxes with a neighbour can be duplicates
        if len(near) == 0:
            return det
        kept = near[np.asarray(rotated_nms(det.boxes[near], det.scores[near], iou_threshold=self.params.dedup_iou),
                               dtype=np.int64)]
        keep = np.ones(len(det), bool)
        keep[near] = False
        keep[kept] = True
        self.warnings["duplicates"] += int((~keep).sum())
        return det if keep.all() else det.select(keep)

    def _advance_clock(self, time_s: float) -> float:
        t = float(time_s)
        if not np.isfinite(t):
            raise ValueError(f"time_s must be finite, got {time_s!r}")
        if self._clock is None:
            self._clock = t + self._offset
            return 0.0
        now = t + self._offset
        if now < self._clock:
            self.warnings["time_backwards"] += 1
            self._offset += self._clock - now
            return 0.0
        if now == self._clock:
            self.warnings["repeated_time"] += 1
            return 0.0
        dt = now - self._clock
        self._clock = now
        return dt

    # ---------------------------------------------------------------- camera motion
    def _compensate(self, image_bgr: np.ndarray | None, det: Detections, dt: float = 0.0) -> None:
        if image_bgr is None or not self.params.camera_motion:
            return
        moving, wakes = self._moving_boxes(det)
        A, ok = self._cmc.step(image_bgr, moving, wakes)             # A: current <- first image
        if not ok and self.frame_count > 0:
            self.warnings["camera_motion_failed"] += 1
        A = np.array(A, dtype=np.float64).reshape(3, 3)
        if self._ground_ref is None:        # fixed at the first frame: the given tilt's ground frame, else the image
            self._ground_ref = self.ground_from_image
            self._first_from_ground_ref = np.linalg.inv(self._ground_ref)
        ref_from_prev = self._ref_from_cur_matrix
        self._cur_from_ref = A @ self._first_from_ground_ref
        self._ref_from_cur_matrix = self._ground_ref @ np.linalg.inv(A)
        self._compensated = bool(ok) or self.frame_count == 0
        h, w = image_bgr.shape[:2]
        if ok:      # the view's sweep over the scene, in the first image's px (registered frames only)
            middle = np.array([(w - 1) / 2, (h - 1) / 2])
            moved = float(np.hypot(*(apply(self.first_from_current, middle[None])[0] - middle)))
            if np.isfinite(moved):
                self._view_sweep = max(self._view_sweep, moved)
        if dt > 0 and self.frame_count > 0:
            v = view_point_velocities(ref_from_prev, self._ref_from_cur_matrix, dt, w, h)
            if self._view_velocity is None:
                self._view_velocity = v
            else:                           # exponential average over CAMERA_SPEED_TAU_S: the estimate's jitter
                a = 1.0 - np.exp(-dt / CAMERA_SPEED_TAU_S)      # cancels, the camera's motion stays
                self._view_velocity += a * (v - self._view_velocity)

    @property
    def camera_speed(self) -> float:
        """px/s in the stabilised reference frame: how fast the camera's view moves over the scene (the rms
        of the averaged velocities of the image's corners and centre, :func:`.motion.view_point_velocities`,
        over the last ~``CAMERA_SPEED_TAU_S``; its yaw and altitude change included); 0 before two compensated
        frames and without camera-motion compensation, about 0 for a still camera."""
        if self._view_velocity is None or not self.params.camera_motion:
            return 0.0
        return float(np.sqrt(np.mean(np.sum(self._view_velocity ** 2, axis=1))))

    @property
    def image_size(self) -> tuple[int, int] | None:
        """``(width, height)`` px of the last frame, when known (an image or ``image_size`` was passed)."""
        return self._size

    @property
    def view_sweep(self) -> float:
        """px of the first image: the farthest the image centre has been, over the scene, from where it was at
        the first frame (the camera-motion compensation's estimate; 0 without it): a few px for a hovering
        drone, hundreds for a flying one."""
        return self._view_sweep

    @property
    def drift_variance(self) -> float:
        """px^2/s^2: the variance, per axis of the reference frame, added to each reported velocity covariance
        for the camera-motion compensation's drift: ``(cmc_drift_fraction * camera_speed)^2``."""
        return (self.params.cmc_drift_fraction * self.camera_speed) ** 2

    @property
    def _ref_from_cur(self) -> np.ndarray:
        """The stabilised reference frame <- the current image, 3 x 3; ``_cur_from_ref`` is its inverse, kept
        beside it (not inverted at each of its uses)."""
        return self._ref_from_cur_matrix

    @_ref_from_cur.setter
    def _ref_from_cur(self, H: np.ndarray) -> None:
        self._ref_from_cur_matrix = np.array(H, dtype=np.float64).reshape(3, 3)
        self._cur_from_ref = np.linalg.inv(self._ref_from_cur_matrix)

    def _boxes_in_reference(self, det: Detections) -> np.ndarray:
        """The detections' boxes in the stabilised reference frame, ``(M, 5)``.

        With ``outline_centres``, each box's centre comes from its outline mapped point by point (its mask
        hull, or, without one, its own corners): under a tilted camera the middle of a ship's image is not
        the image of its middle, and mapping the box centre as a point let the measured body point slide with
        the perspective (a 566 px ship on moving-uav at seed 1, exact camera motion, noiseless boxes: speed
        error against its own motion 9.2 %; 0.58 % with the hulls, 1.27 % with the corners;
        ``tests/track/test_perspective.py``).  Each mapped hull is also kept in its box's units
        (``_det_shapes``), for the way back (:meth:`_states_to_image`).  A shift that is not finite (a point
        mapped to infinity) is not applied."""
        self._det_shapes = [None] * len(det)
        if not len(det):
            return np.zeros((0, 5))
        H = self._ref_from_cur
        boxes = transform_boxes(det.boxes, H)
        if not self.params.outline_centres or np.array_equal(H, np.eye(3)):
            return boxes
        hulls = det.hulls if det.hulls is not None else [None] * len(det)
        pts, rows = pad_outlines(hulls)                        # the usable hulls, then the others' corners
        use_corners = np.ones(len(det), bool)
        use_corners[rows] = False
        use_corners &= np.isfinite(det.boxes).all(axis=1)
        if use_corners.any():
            k = max(pts.shape[1], 4)
            corner_rows = np.flatnonzero(use_corners)
            pts = np.concatenate([pad_points(pts, k), pad_points(box_corners(det.boxes[corner_rows]), k)])
            every = np.concatenate([rows, corner_rows])
        else:
            every = rows
        mapped = shift_by_outlines(boxes, every, pts, H, det.boxes[every, 4])[:len(rows)]
        if len(rows):
            units = _to_box_units(mapped, boxes[rows])
            finite = np.isfinite(units).all(axis=(1, 2)).tolist()
            for j, (r, a) in enumerate(zip(rows.tolist(), boxes[rows, 4].tolist())):
                if finite[j]:
                    self._det_shapes[r] = (units[j, :len(hulls[r])], a)
        return boxes

    def _states_to_image(self, rows: np.ndarray, cur_from_ref: np.ndarray) -> np.ndarray:
        """The boxes ``(len(rows), 5)`` of tracks ``rows`` in the current image: with ``outline_centres`` each
        centre from the track's last mask hull (kept in box units, placed on the state's box) mapped point by
        point, else from the box's corners, the inverse of :meth:`_boxes_in_reference`."""
        rows = np.asarray(rows, dtype=np.int64)
        means = self.means[rows, :5]
        boxes = transform_boxes(means, cur_from_ref)
        if not self.params.outline_centres or not len(rows):
            return boxes
        shapes = [self.shapes[r] for r in rows.tolist()]
        kept = [sh for sh in shapes if sh is not None]
        k = max([4] + [len(sh[0]) for sh in kept])
        pts = np.empty((len(rows), k, 2))               # each outline padded by repeating its last point
        use_corners = np.array([sh is None for sh in shapes], bool)
        if kept:
            sizes = np.array([len(sh[0]) for sh in kept])
            starts = np.cumsum(sizes) - sizes
            gather = starts[:, None] + np.minimum(np.arange(k), sizes[:, None] - 1)
            units = np.concatenate([sh[0] for sh in kept])[gather]
            have = np.flatnonzero(~use_corners)
            pts[have], ok = _from_box_units(units, np.array([sh[1] for sh in kept]), means[have])
            use_corners[have[~ok]] = True
        if use_corners.any():
            pts[use_corners] = pad_points(box_corners(means[use_corners]), k)
        good = np.flatnonzero(np.isfinite(pts).all(axis=(1, 2)))
        shift_by_outlines(boxes, good, pts[good], cur_from_ref, means[good, 4])
        return boxes

    # ---------------------------------------------------------------- association
    def _associate(self, det: Detections, boxes_ref: np.ndarray, cut: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        p = self.params
        n_tracks, n_det = len(self), len(det)
        if n_tracks == 0 or n_det == 0:
            return np.zeros((0, 2), np.int64), np.arange(n_tracks), np.arange(n_det)
        d2 = kf.gating_distance(self.means, self.covs, boxes_ref, p.kalman, threshold=p.gate)  # (T, M), inf: out
        if self._visible is not None and cut.any():   # cut detections against the predictions' visible parts
            d2[:, cut] = kf.gating_distance(self._visible, self.covs, boxes_ref[cut], p.kalman, threshold=p.gate)
        emb = det.embeddings
        if emb is not None:
            emb = np.where(np.all(np.isfinite(emb), axis=1, keepdims=True), emb, 0.0).astype(np.float32)

        def cascade_cost(ti: np.ndarray, di: np.ndarray) -> np.ndarray:
            d2_sub = d2[np.ix_(ti, di)]
            motion = gate(d2_sub / p.gate, d2_sub, p.gate)      # (inf beyond the gate: INFTY_COST)
            if emb is None:
                return motion
            app = cosine_distance([np.asarray(self.galleries[i]) if len(self.galleries[i]) else
                                   np.zeros((0, emb.shape[1]), np.float32) for i in ti], emb[di])
            cost = p.lambda_motion * motion + (1.0 - p.lambda_motion) * app
            cost = gate(cost, d2_sub, p.gate)
            cost[app > p.max_cosine_distance] = INFTY_COST
            return cost

        confirmed = np.flatnonzero(self.confirmed)
        max_cost = 1.0 if emb is None else max(p.max_cosine_distance, 1.0)
        matches_a, unmatched_conf, remaining = matching_cascade(
            cascade_cost, max_cost, self.misses[confirmed], confirmed, np.arange(n_det), p.cascade_depth)
        # rotated-IoU stage: tentative tracks and confirmed ones seen in the last iou_max_misses + 1 updates
        recent = (self.misses[unmatched_conf] <= p.iou_max_misses if p.iou_max_misses is not None
                  else np.ones(len(unmatched_conf), bool))
        iou_tracks = np.concatenate([np.flatnonzero(~self.confirmed), unmatched_conf[recent]])
        unmatched_conf = unmatched_conf[~recent]
        matches_b = np.zeros((0, 2), np.int64)
        if len(iou_tracks) and len(remaining):
            cost = self._iou_cost(iou_tracks, boxes_ref[remaining], cut[remaining])
            m, ut, ud = min_cost_matching(cost, p.max_iou_distance)
            matches_b = np.stack([iou_tracks[m[:, 0]], remaining[m[:, 1]]], axis=1)
            unmatched_conf = np.concatenate([unmatched_conf, iou_tracks[ut]])
            remaining = remaining[ud]
        else:
            unmatched_conf = np.concatenate([unmatched_conf, iou_tracks])
        matches = np.concatenate([matches_a, matches_b], axis=0)
        free = np.ones(n_tracks, bool)
        free[matches[:, 0]] = False
        return matches, np.flatnonzero(free), remaining

    def _iou_cost(self, tracks: np.ndarray, boxes: np.ndarray, cut: np.ndarray) -> np.ndarray:
        """``1 - rotated IoU`` of the ``tracks`` (rows) against ``boxes`` (reference frame); the columns of
        boxes ``cut`` by the image border against the visible parts of the predictions."""
        cost = iou_cost(self.means[tracks, :5], boxes)
        if self._visible is not None and cut.any():
            cost[:, cut] = iou_cost(self._visible[tracks, :5], boxes[cut])
        return cost

    def _associate_low(self, matches: np.ndarray, unmatched_tracks: np.ndarray, low: np.ndarray,
                       boxes_ref: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """ByteTrack's second stage: the confirmed ``unmatched_tracks`` (all of them with ``low_n_init`` set)
        against the low-score detections ``low`` (rows of ``boxes_ref``) on ``1 - rotated IoU <=
        low_iou_distance``; returns the matches with these added, the tracks still unmatched and the low-score
        detections left unmatched."""
        cand = unmatched_tracks if self.params.low_n_init is not None else \
            unmatched_tracks[self.confirmed[unmatched_tracks]]
        if len(cand) == 0 or len(low) == 0:
            return matches, unmatched_tracks, low
        m, _, _ = min_cost_matching(self._iou_cost(cand, boxes_ref[low], self._cut[low]),
                                    self.params.low_iou_distance)
        if len(m) == 0:
            return matches, unmatched_tracks, low
        extra = np.stack([cand[m[:, 0]], low[m[:, 1]]], axis=1)
        return (np.concatenate([matches, extra], axis=0),
                np.setdiff1d(unmatched_tracks, extra[:, 0], assume_unique=True),
                np.setdiff1d(low, extra[:, 1], assume_unique=True))

    # ---------------------------------------------------------------- the frame
    def update(self, detections: Detections | None, time_s: float, image_bgr: np.ndarray | None = None,
               image_size: tuple[int, int] | None = None) -> Tracks:
        """Advance to ``time_s`` (s), absorb ``detections`` (may be None or empty), return the tracks.

        ``image_bgr``: the frame (for camera-motion compensation; its size also bounds the image).
        ``image_size``: ``(width, height)`` px of the frame when no image is passed; with neither, detections
        are never treated as cut by the border."""
        p = self.params
        det = self._clean(detections if detections is not None else Detections.empty())
        dt = self._advance_clock(time_s)
        self._compensated = False
        self._compensate(image_bgr, det, dt)
        boxes_ref = self._boxes_in_reference(det)

        if len(self) and dt > 0:
            kp = p.kalman if self._compensated else replace(
                p.kalman, accel_px=max(p.kalman.accel_px, p.uncompensated_accel_px))
            self.means, self.covs = kf.predict(self.means, self.covs, dt, kp,
                                               self.q_scale if p.adaptive_noise else None)
        size = (image_bgr.shape[1], image_bgr.shape[0]) if image_bgr is not None else image_size
        self._size = size
        self._border_frame(det, size)

        low = det.scores < p.min_score if len(det) else np.zeros(0, bool)   # only with low_score set
        if low.any():
            high = np.flatnonzero(~low)
            matches, unmatched_tracks, unmatched_dets = self._associate(det.select(high), boxes_ref[high],
                                                                        self._cut[high])
            matches[:, 1], unmatched_dets = high[matches[:, 1]], high[unmatched_dets]
            matches, unmatched_tracks, unmatched_low = self._associate_low(matches, unmatched_tracks,
                                                                           np.flatnonzero(low), boxes_ref)
            if p.low_n_init is not None:   # they may start tracks too (after the high ones, in row order)
                unmatched_dets = np.concatenate([unmatched_dets, unmatched_low])
        else:
            matches, unmatched_tracks, unmatched_dets = self._associate(det, boxes_ref, self._cut)
        matches, unmatched_tracks, unmatched_dets = self._associate_inside(matches, unmatched_tracks,
                                                                           unmatched_dets, boxes_ref)
        ti, di = matches[:, 0], matches[:, 1]
        z, std_scale, hold = np.zeros((0, kf.NDIM)), None, None
        if len(ti):
            z, std_scale, hold = self._complete_cut(ti, di, det, boxes_ref, size)
            if p.adaptive_noise:
                nis = kf.position_nis(self.means[ti], self.covs[ti], z, p.kalman)
                self.q_scale[ti] = kf.adapt_noise_scale(self.q_scale[ti], nis, p.adaptive_rate, p.adaptive_max)
            self.means[ti], self.covs[ti] = kf.update(self.means[ti], self.covs[ti], z, p.kalman, std_scale, hold)
            self.hits[ti] += 1
            self.high_hits[ti] += det.scores[di] >= p.min_score
            self.misses[ti] = 0
            self.last_seen[ti] = self._clock
            self.class_votes[ti, np.clip(det.classes[di], 0, len(CLASSES) - 1)] += 1
            self.last_score[ti] = det.scores[di]
            ripe = self.high_hits[ti] >= p.n_init
            if p.low_n_init is not None:
                ripe |= self.hits[ti] >= p.low_n_init
            ripe &= ~self.confirmed[ti]
            if ripe.any():   # confirmation: only at a speed a vessel can have (not a bird crossing the lens)
                r = ti[ripe]
                fast = np.hypot(self.means[r, 5], self.means[r, 6]) > p.max_speed_lengths * self.means[r, 2]
                self.confirmed[r[~fast]] = True
                self.hits[r[fast]] = self.high_hits[r[fast]] = 0   # stays tentative (deleted when it misses, as above)
                self.warnings["implausible_speed"] += int(fast.sum())
            self._add_appearance(ti, det, di)
            if p.record_sizes:
                self._record_sizes(ti, di, det, size)
        self.misses[unmatched_tracks] += 1
        self.last_score[unmatched_tracks] = np.nan
        dead = np.zeros(len(self), bool)
        tentative = unmatched_tracks[~self.confirmed[unmatched_tracks]]
        # 0: Deep SORT's first-miss rule, also on a repeated timestamp (where the clock, and so the age, stands)
        dead[tentative] = (True if p.tentative_max_age_s <= 0 else
                           self._clock - self.last_seen[tentative] > p.tentative_max_age_s)
        dead |= self.confirmed & (self._clock - self.last_seen > p.max_age_s)
        dead |= self._duplicates(~dead, ti, z, std_scale, hold)
        if dead.any():
            self._keep(~dead)
        self._spawn(det, boxes_ref, unmatched_dets)
        self.frame_count += 1
        self._record_history()
        return self._output()

    def _associate_inside(self, matches: np.ndarray, tracks: np.ndarray, dets: np.ndarray, boxes_ref: np.ndarray
                          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The border's last stage: a cut detection still unmatched whose centre lies inside the whole
        predicted box of a confirmed track that the border cuts too, and that was seen in the last
        :data:`INSIDE_MAX_UNSEEN_S` seconds and whose predicted box lies partly out of view (its visible part
        under :data:`INSIDE_MAX_VISIBLE` of its length: not a craft moored along the border), joins that track
        (the nearest visible part first).  It is the last corner of a hull leaving the frame, which overlaps
        the prediction's visible part too little for the IoU stage.  Returns the matches, tracks and detections
        left."""
        if self._visible is None or len(tracks) == 0 or len(dets) == 0:
            return matches, tracks, dets
        cand_d = dets[self._cut[dets]]
        recent = self._clock - self.last_seen[tracks] <= INSIDE_MAX_UNSEEN_S
        cand_t = tracks[self.confirmed[tracks] & self._clipped[tracks] & recent]
        cand_t = cand_t[self._visible[cand_t, 2] < INSIDE_MAX_VISIBLE * self.means[cand_t, 2]]   # partly out of view
        if len(cand_d) == 0 or len(cand_t) == 0:
            return matches, tracks, dets
        m = self.means[cand_t]
        rel = boxes_ref[None, cand_d, :2] - m[:, None, :2]                      # (T, D, 2)
        c, s_ = np.cos(m[:, 4])[:, None], np.sin(m[:, 4])[:, None]
        inside = (np.abs(rel[..., 0] * c + rel[..., 1] * s_) <= m[:, 2:3] / 2) & \
                 (np.abs(-rel[..., 0] * s_ + rel[..., 1] * c) <= m[:, 3:4] / 2)
        dist = np.hypot(*(boxes_ref[None, cand_d, :2] - self._visible[cand_t, None, :2]).transpose(2, 0, 1))
        cost = np.where(inside, dist / m[:, 2:3], INFTY_COST)                   # inside: at most ~1 length
        mm, _, _ = min_cost_matching(cost, 1.0)
        if len(mm) == 0:
            return matches, tracks, dets
        extra = np.stack([cand_t[mm[:, 0]], cand_d[mm[:, 1]]], axis=1)
        return (np.concatenate([matches, extra], axis=0), np.setdiff1d(tracks, extra[:, 0], assume_unique=True),
                np.setdiff1d(dets, extra[:, 1], assume_unique=True))

    # ---------------------------------------------------------------- the image border
    def _border_frame(self, det: Detections, size: tuple[int, int] | None) -> None:
        """This frame's detections cut by the border (``self._cut``) and, when there are any, the tracks'
        means with their predicted boxes replaced by the parts inside the image (``self._visible``; the
        tracks whose prediction the border cuts: ``self._clipped``)."""
        self._cut, self._visible, self._clipped = np.zeros(len(det), bool), None, np.zeros(len(self), bool)
        self._touch = np.zeros(len(det), bool)
        if size is None or self.params.border_px is None or len(det) == 0:
            return
        self._cut = border.cut_ends(det.boxes, size, self.params.border_px).any(axis=(1, 2))
        if det.masks is not None and det.mask_origins is not None:
            self._touch = border.touches_border(det.masks, det.mask_origins, size)
        if not self._cut.any() or len(self) == 0:
            return
        cur_from_ref = self._cur_from_ref
        parts, clipped = border.visible_part(self._image_boxes(np.arange(len(self)), cur_from_ref), size)
        if clipped.any():
            self._visible, self._clipped = self.means.copy(), clipped
            self._visible[clipped, :5] = self._map_boxes(parts[clipped], self._ref_from_cur)

    def _map_boxes(self, boxes: np.ndarray, H: np.ndarray) -> np.ndarray:
        """Boxes through ``H`` as the detections go into the reference frame (``outline_centres``: the box of
        the mapped rectangle, :func:`.motion.transform_box_outlines`)."""
        return transform_box_outlines(boxes, H) if self.params.outline_centres else transform_boxes(boxes, H)

    def _image_boxes(self, rows: np.ndarray, cur_from_ref: np.ndarray) -> np.ndarray:
        """The boxes of tracks ``rows`` in the current image, in the states' own reading: column 2 is the state's
        length even where the camera transform made it the shorter side (:func:`.motion.transform_boxes` would
        swap)."""
        means = self.means[rows]
        boxes = self._states_to_image(rows, cur_from_ref)
        e = np.einsum("nij,nj->ni", jacobian(cur_from_ref, means[:, :2]),
                      np.stack([np.cos(means[:, 4]), np.sin(means[:, 4])], axis=1))
        turned = np.abs(kf.wrap_angle(np.arctan2(e[:, 1], e[:, 0]) - boxes[:, 4])) > np.pi / 4
        if turned.any():
            boxes[turned] = boxes[turned][:, [0, 1, 3, 2, 4]]
            boxes[turned, 4] = kf.wrap_angle(boxes[turned, 4] - _HALF_PI)
        return boxes

    def _complete_cut(self, ti: np.ndarray, di: np.ndarray, det: Detections, boxes_ref: np.ndarray,
                      size: tuple[int, int] | None
                      ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        """The matched boxes (reference frame) for the correction, with those cut by the border completed from
        their tracks (in image px), the measurement-std factors that mark what the border hid as unmeasured,
        and the sizes whose rates are held at 0 (a vessel does not change size; a rate learnt while its box
        shrank into the border would shrink the held size frame after frame).  ``(z, None, None)`` when no box
        was completed.

        A cut box whose angle agrees with its track's (within 3 std of the innovation) is lengthened along the
        cut axis to the track's size (:func:`.border.complete_cut`).  One that turned (the last triangle of a
        hull crossing the border at an angle gives a box lying along the border) gives only its position:
        the track's whole box, moved by the offset between the cut box and the prediction's visible part
        measured at the cut box's angle, with length, beam and angle unmeasured; so does a squat cut box much
        shorter than its track whose axes lie along the image's (:data:`SQUAT_CUT_ASPECT`).  A detection whose
        mask touches the border (:func:`.border.touches_border`) counts as cut at the ends its track's
        prediction hides (:func:`.border.hidden_ends`) even where no corner of its box lies on the border: a
        pointed hull crossing the border at an angle."""
        z = boxes_ref[di]
        sel = np.flatnonzero(self._cut[di] | self._touch[di])
        if len(sel) == 0:
            return z, None, None
        p = self.params
        cur_from_ref = self._cur_from_ref
        pred = self._image_boxes(ti[sel], cur_from_ref)                        # whole hulls, state's reading
        hidden = np.zeros((len(sel), 2, 2), bool)
        touch = np.flatnonzero(self._touch[di[sel]])                           # (none without masks)
        if len(touch):
            hidden[touch] = border.hidden_ends(pred[touch], size, p.border_px)
        keep = self._cut[di[sel]] | hidden.any(axis=(1, 2))    # a mask on the border where the hull goes on past it
        if not keep.all():
            sel, pred, hidden = sel[keep], pred[keep], hidden[keep]
            if len(sel) == 0:
                return z, None, None
        rows = ti[sel]
        seen = kf.align(pred, det.boxes[di[sel]], kf.measurement_std(pred, p.kalman))
        _, S = kf.project(self.means[rows], self.covs[rows], p.kalman)
        turned = np.abs(seen[:, 4] - pred[:, 4]) > 3.0 * np.sqrt(S[:, 4, 4])
        snapped = np.abs((seen[:, 4] + np.pi / 4) % (np.pi / 2) - np.pi / 4) < SNAPPED_CUT_RAD   # along the image axes
        turned |= snapped & (seen[:, 2] < SQUAT_CUT_ASPECT * seen[:, 3]) & (seen[:, 2] < SQUAT_CUT_SHARE * pred[:, 2])
        cut = border.cut_ends(seen, size, p.border_px)
        cut |= hidden
        done, filled = border.complete_cut(seen, pred[:, 2:4], cut)
        if turned.any():
            part, clipped = border.visible_part(pred[turned], size, angles=seen[turned, 4])   # like with like
            t = np.flatnonzero(turned)[clipped]   # (a prediction wholly in view gives no offset to take)
            done[t] = pred[t]
            done[t, :2] += seen[t, :2] - part[clipped, :2]
            filled[t] = True
            turned[np.flatnonzero(turned)[~clipped]] = False
        if not filled.any():
            return z, None, None
        z = z.copy()
        z[sel] = self._map_boxes(done, self._ref_from_cur)
        std_scale = np.ones((len(di), kf.NDIM))
        std_scale[sel, 2:4] = np.where(filled, kf.UNMEASURED, 1.0)
        std_scale[sel, 4] = np.where(turned, kf.UNMEASURED, 1.0)
        hold = np.zeros((len(di), 2), bool)
        hold[sel] = filled
        return z, std_scale, hold

    def _duplicates(self, alive: np.ndarray, ti: np.ndarray, z: np.ndarray, std_scale: np.ndarray | None,
                    hold: np.ndarray | None) -> np.ndarray:
        """(T,) bool: tracks to delete as duplicates.  A coasting track whose box overlaps a track matched this
        frame by more than ``merge_iou`` follows the same vessel.  The older identity survives.  If the coasting
        track is the younger one it is deleted.  If it is the older one, how it takes over depends on the
        matched track's age:

        * born after the coasting track's last match, the matched track is a fresh track that took over after a
          missed association; its state is the vessel's now, and the original takes it (and its hits, votes and
          descriptors);
        * born before it, the matched track was following something else until this frame's detection (a long
          coasting track whose wide gate reached another vessel's detection that fell just outside that
          vessel's own gate).  Its state mixes the two, and its velocity is the jump between them: the original
          is corrected with this frame's detection alone (its own velocity kept) and the other is deleted.

        ``ti`` ``(K,)``: the tracks matched this frame; ``z`` ``(K, 5)`` their boxes in the reference frame (as
        corrected with), ``std_scale`` ``(K, 5)`` and ``hold`` ``(K, 2)`` or None their measurement-std factors
        and held sizes (:meth:`_complete_cut`)."""
        out = np.zeros(len(self), bool)
        matched = np.flatnonzero(alive & (self.misses == 0) & self.confirmed)
        coasting = np.flatnonzero(alive & (self.misses > 0) & self.confirmed)
        if len(matched) == 0 or len(coasting) == 0 or self.params.merge_iou >= 1.0:
            return out
        iou = 1.0 - iou_cost(self.means[coasting, :5], self.means[matched, :5])
        for a, row in zip(coasting, iou):
            b = matched[int(np.argmax(row))]
            if row.max() <= self.params.merge_iou or out[b] or out[a]:
                continue
            if self.born[a] >= self.born[b]:
                out[a] = True
                continue
            if self.born[b] > self.last_seen[a]:     # a fresh track: its state is taken
                for name in ("means", "covs", "misses", "last_seen", "last_score", "q_scale"):
                    getattr(self, name)[a] = getattr(self, name)[b]
                self.hits[a] += self.hits[b]
                self.high_hits[a] += self.high_hits[b]
                self.class_votes[a] += self.class_votes[b]
                self.galleries[a].extend(self.galleries[b])
            else:                                   # an older track that reached across: its detection only
                k = int(np.flatnonzero(ti == b)[0])  # matched this frame, so it is one of ti
                scale = None if std_scale is None else std_scale[k:k + 1]
                held = None if hold is None else hold[k:k + 1]
                m, c = kf.update(self.means[a:a + 1], self.covs[a:a + 1], z[k:k + 1], self.params.kalman, scale,
                                 held)
                self.means[a], self.covs[a] = m[0], c[0]
                self.misses[a], self.last_seen[a], self.last_score[a] = 0, self.last_seen[b], self.last_score[b]
                self.hits[a] += 1
                self.high_hits[a] += self.last_score[b] >= self.params.min_score
            self.hulls[a] = self.hulls[b]
            self.shapes[a] = self.shapes[b]
            out[b] = True
        self.warnings["merged"] += int(out.sum())
        return out

    def _add_appearance(self, tracks: np.ndarray, det: Detections, rows: np.ndarray) -> None:
        """Append the finite embeddings of detections ``rows`` to the galleries of ``tracks`` (paired (K,)
        index arrays) and take their hulls."""
        if det.embeddings is not None:
            ok = np.all(np.isfinite(det.embeddings[rows]), axis=1)
            for t, d in zip(tracks[ok].tolist(), rows[ok].tolist()):
                self.galleries[t].append(np.asarray(det.embeddings[d], np.float32))
        if det.hulls is not None:
            for t, d in zip(tracks.tolist(), rows.tolist()):
                self.hulls[t] = det.hulls[d]
                self.shapes[t] = self._det_shapes[d]

    def _record_sizes(self, tracks: np.ndarray, rows: np.ndarray, det: Detections,
                      size: tuple[int, int] | None) -> None:
        """``record_sizes``: keep the image boxes of detections ``rows`` matched to the confirmed ``tracks`` this
        frame, when their length is whole: finite, not cut by the border (:mod:`.border`; no mask pixel on it),
        both ends of the length axis inside the image (a known size; its corners may lie outside, as a pointed
        hull's box's do).
        """
        if size is None:
            return
        ok = self.confirmed[tracks] & ~self._cut[rows] & ~self._touch[rows]
        boxes = det.boxes[rows]
        finite = np.isfinite(boxes).all(axis=1)
        ends = box_axis_ends(np.where(finite[:, None], boxes, 0.0))              # (K, 2, 2)
        ok &= finite & (border.outside_distance(ends, size) <= -0.5).all(axis=1)     # on a pixel centre or in
        if ok.any():
            hulls = [None if det.hulls is None or det.hulls[r] is None else np.asarray(det.hulls[r], np.float32)
                     for r in rows[ok].tolist()]
            self._size_obs.append((self.ids[tracks[ok]].copy(), self.frame_count, boxes[ok].copy(), hulls))

    def size_observations(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list]:
        """``record_sizes``: the boxes kept so far, ``(track_ids (N,), frames (N,), boxes (N, 5) image px,
        outlines)``, ``frames`` counting updates from 0, ``outlines`` each box's detected hull (``(K, 2)``
        float32 image px) or None."""
        if not self._size_obs:
            return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 5)), []
        ids = np.concatenate([o[0] for o in self._size_obs])
        frames = np.concatenate([np.full(len(o[0]), o[1], np.int64) for o in self._size_obs])
        return ids, frames, np.concatenate([o[2] for o in self._size_obs]), [h for o in self._size_obs for h in o[3]]

    def tilt_from_sizes(self, fov_deg: float | None = None):
        """The camera's tilt fitted on the boxes kept so far (``record_sizes``), a
        :class:`~harborwatch.track.size_tilt.SizeTilt`: the tilt under which each vessel keeps its length
        across the image (:func:`~harborwatch.track.size_tilt.fit_tilt_from_sizes`; each box measured by its
        detected hull where it has one).  ``fov_deg``: the camera's
        horizontal field of view (default: the compensation's ``cmc.fov_deg``).  ``ValueError`` without
        ``record_sizes``, before a frame's size is known, or with too few boxes."""
        from .size_tilt import fit_tilt_from_sizes

        if not self.params.record_sizes:
            raise ValueError("tilt_from_sizes needs a tracker made with record_sizes=True")
        if self._size is None:
            raise ValueError("tilt_from_sizes: no frame size known yet (pass image_bgr or image_size to update)")
        ids, frames, boxes, outlines = self.size_observations()
        fov = self.params.cmc.fov_deg if fov_deg is None else float(fov_deg)
        return fit_tilt_from_sizes(ids, frames, boxes, self._size[0], self._size[1], fov,
                                   init=self._cmc.tilt if self.params.cmc.model == "tilted" else (0.0, 0.0),
                                   outlines=outlines)

    def _spawn(self, det: Detections, boxes_ref: np.ndarray, rows: np.ndarray) -> None:
        if len(rows) == 0:
            return
        p = self.params
        n = len(rows)
        high = (det.scores[rows] >= p.min_score).astype(np.int64)
        mean, cov = kf.initiate(boxes_ref[rows], p.kalman)
        votes = np.zeros((n, len(CLASSES)))
        votes[np.arange(n), np.clip(det.classes[rows], 0, len(CLASSES) - 1)] = 1
        new = {
            "means": mean, "covs": cov, "ids": np.arange(self._next_id, self._next_id + n),
            "hits": np.ones(n, np.int64), "high_hits": high, "misses": np.zeros(n, np.int64),
            "confirmed": (high >= p.n_init) | (p.low_n_init is not None and p.low_n_init <= 1) |
                         ((high > 0) & (p.confirm_first_frame and self.frame_count == 0)),
            "last_seen": np.full(n, self._clock),
            "born": np.full(n, self._clock), "class_votes": votes, "last_score": det.scores[rows].copy(),
            "q_scale": np.ones(n),
        }
        self._next_id += n
        for name, value in new.items():
            setattr(self, name, np.concatenate([getattr(self, name), value], axis=0))
        first = len(self.galleries)
        self.galleries.extend(deque(maxlen=max(p.gallery_budget, 1)) for _ in range(n))
        self.hulls.extend([None] * n)
        self.shapes.extend([None] * n)
        self._add_appearance(np.arange(first, first + n), det, np.asarray(rows))

    def _moving_boxes(self, det: Detections) -> tuple[np.ndarray, np.ndarray]:
        """``(moving, wakes)``: boxes in the current image that move by themselves, the detections except
        those on static tracks (confirmed, seen last frame, slower than ``static_speed``), and those plus the
        confirmed moving tracks (the compensation's ``wake_boxes``: a vessel missed in this frame still leaves
        its wake; a track and its own detection only draw the same zone twice); tracks placed with the last
        camera transform."""
        boxes = det.boxes if len(det) else np.zeros((0, 5))
        if len(self) == 0:
            return boxes, boxes
        speed = np.hypot(self.means[:, 5], self.means[:, 6])
        static = self.confirmed & (self.misses == 0) & (speed < self.params.static_speed)
        if static.any() and len(boxes):
            static_boxes = transform_boxes(self.means[static, :5], self._cur_from_ref)
            boxes = boxes[(1.0 - iou_cost(boxes, static_boxes)).max(axis=1) <= 0.5]
        moving = self.confirmed & (speed >= self.params.static_speed)
        if not moving.any():
            return boxes, boxes
        return boxes, np.concatenate([boxes, transform_boxes(self.means[moving, :5], self._cur_from_ref)])

    # ---------------------------------------------------------------- output
    def _state_in_image(self, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Tracks ``idx``: boxes (N, 5) in current image px, velocities (N, 2) px/s, their covariances (N, 2, 2),
        the covariances of ``(cx, cy, vx, vy)`` (N, 4, 4), both mapped by the camera transform's local linear
        map at each centre, and the std of the boxes' length, beam (px) and angle (rad) (N, 3)."""
        means, covs = self.means[idx], kf.with_velocity_variance(self.covs[idx], self.drift_variance)
        if np.array_equal(self._ref_from_cur, np.eye(3)):      # no camera motion known: ref = image
            return (means[:, :5].copy(), means[:, 5:7].copy(), covs[:, 5:7, 5:7].copy(),
                    covs[:, kf.CENTRE_VELOCITY[:, None], kf.CENTRE_VELOCITY],
                    kf.box_stds(covs))
        cur_from_ref = self._cur_from_ref
        return (self._states_to_image(idx, cur_from_ref), *state_motion_in_image(means, covs, cur_from_ref))

    def _headings(self, vel: np.ndarray, cv: np.ndarray) -> np.ndarray:
        p = self.params
        speed = np.hypot(vel[:, 0], vel[:, 1])
        with np.errstate(invalid="ignore", divide="ignore"):
            u = vel / np.where(speed > 0, speed, 1.0)[:, None]
        var = u[:, 0] ** 2 * cv[:, 0, 0] + 2.0 * u[:, 0] * u[:, 1] * cv[:, 0, 1] + u[:, 1] ** 2 * cv[:, 1, 1]
        sigma = np.sqrt(np.maximum(var, 0.0))
        ok = (speed >= p.heading_min_speed) & (speed >= p.heading_sigmas * sigma)
        return np.where(ok, np.arctan2(vel[:, 1], vel[:, 0]), np.nan)

    def _output(self) -> Tracks:
        p = self.params
        coasting = self._clock - self.last_seen
        show = self.confirmed & ((self.misses == 0) | (coasting <= p.report_lost_s))
        if p.report_tentative:
            show |= ~self.confirmed
        idx = np.flatnonzero(show)
        if len(idx):
            boxes, vel, cv, sc, shape = self._state_in_image(idx)
            lost = self.misses[idx] > 0
            if not p.report_out_of_view and self._size is not None and lost.any():   # coasting beyond the image
                keep = ~lost
                keep[lost] = ~border.out_of_view(boxes[lost], self._size)      # left the view
                idx, boxes, vel, cv, sc, shape = (a[keep] for a in (idx, boxes, vel, cv, sc, shape))
        if len(idx) == 0:
            return Tracks(ids=np.zeros(0, np.int64), boxes=np.zeros((0, 5)), velocities=np.zeros((0, 2)),
                          covariances=np.zeros((0, 2, 2)), classes=np.zeros(0, np.int64),
                          status=np.zeros(0, object), headings=np.zeros(0), scores=np.zeros(0), hulls=[],
                          state_covariances=np.zeros((0, 4, 4)), box_stds=np.zeros((0, 3)))
        status = np.full(len(idx), "confirmed", dtype=object)
        status[self.misses[idx] > 0] = "lost"
        status[~self.confirmed[idx]] = "tentative"
        return Tracks(ids=self.ids[idx].copy(), boxes=boxes, velocities=vel, covariances=cv,
                      classes=self.class_votes[idx].argmax(axis=1), status=status,
                      headings=self._headings(vel, cv), scores=self.last_score[idx].copy(),
                      hulls=[self.hulls[i] for i in idx], state_covariances=sc, box_stds=shape)

    def _record_history(self) -> None:
        if not self.params.offline:
            return
        cur_from_ref = self._cur_from_ref.copy()
        drift = self.drift_variance
        for i, tid in enumerate(self.ids.tolist()):
            h = self.history.setdefault(tid, {"time": [], "mean": [], "cov": [], "matched": [],
                                              "cur_from_ref": [], "confirmed": [], "q_scale": [], "time_in": [],
                                              "drift_var": []})
            h["time"].append(self._clock)                 # the filter's clock (never backwards)
            h["time_in"].append(self._clock - self._offset)   # the caller's time, as the output rows carry it
            h["q_scale"].append(float(self.q_scale[i]) if self.params.adaptive_noise else 1.0)   # the next predict's
            h["drift_var"].append(drift)             # px^2/s^2: the reported velocity's drift term
            h["mean"].append(self.means[i].copy())
            h["cov"].append(self.covs[i].copy())
            h["matched"].append(bool(self.misses[i] == 0))
            h["cur_from_ref"].append(cur_from_ref)
            h["confirmed"].append(bool(self.confirmed[i]))

    @property
    def time(self) -> float | None:
        """The last frame's time on the caller's clock (s), or None before the first update."""
        return None if self._clock is None else self._clock - self._offset

    @property
    def ground_from_image(self) -> np.ndarray:
        """3 x 3 homography from the current image's px to a frame without the camera's tilt (the camera-motion
        compensation's :attr:`~harborwatch.track.motion.CameraMotion.ground_from_image`), where constant
        velocities on the water stay constant; the identity when camera motion is not compensated."""
        if not self.params.camera_motion:
            return np.eye(3)
        return np.asarray(getattr(self._cmc, "ground_from_image", np.eye(3)), np.float64).reshape(3, 3)

    @property
    def first_from_current(self) -> np.ndarray:
        """3 x 3 homography from the current image's px to the first image's (the camera-motion compensation's
        estimate; the identity without it).  The stabilised reference frame is the first image itself, or,
        with a given camera tilt, the first image rectified (:attr:`ground_from_image` at the first frame)."""
        return self._first_from_ground_ref @ self._ref_from_cur_matrix

    @property
    def ref_from_current(self) -> np.ndarray:
        """3 x 3 homography from the current image's px to the stabilised reference frame's."""
        return self._ref_from_cur.copy()


__all__ = ["CAMERA_SPEED_TAU_S", "Tracker", "TrackerParams", "score_floor"]
