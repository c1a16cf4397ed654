r"""The camera's tilt from the vessels' own sizes: a hull is rigid, so its length must not change as it crosses
the image.

Under a camera tilted off the vertical the ground sample distance varies across the image (on the simulator's
flying drone, 70 deg field of view and up to 10 deg of tilt, by about 10 % from the image centre to its edge),
and each vessel's box length in px changes as the vessel, or the drone, moves.  Only the right tilt's
rectification (:func:`harborwatch.track.motion.tilt_rectifier`: px of the tilted camera -> px of a nadir camera
at the same place) gives every vessel a constant length.  :func:`fit_tilt_from_sizes` finds that tilt from a
sequence's detections of tracked vessels: the log of each box's length, its axis segment mapped through the
rectification, is modelled as one constant per vessel (its size) plus one per frame (the drone's altitude,
common to all vessels of a frame), and the (pitch, roll) that leave the smallest robust residual is the
estimate, each vessel's residuals weighed by its own jitter (a second fit, after a first with one scale).
The per-frame constant makes the fit blind to the drone's climbs and descents, and also means a frame teaches
nothing unless it holds two vessels or more.

Measured on the simulator's ``moving-uav`` scenes (the noise model's boxes and hulls, 600 frames, seeds 0-9;
README, *The tilt from the vessels' sizes*): the fit lies 0.1-1.4 deg from the true tilt where it is given
(nine seeds; the tenth's roll has a standard error of 3 deg and is left to the compensation's own estimate,
itself 0.1-3.5 deg off over the seeds), and with it given to the tracker as the telemetry's would be
(:mod:`harborwatch.eval.table1` ``--cmc-tilt sizes``) the constant-velocity vessels' velocity meets issue 4's
<= 2 % / <= 1 deg on 8 of the 10 seeds, as with the true tilt (4 of 10 with the tilt estimated on the way).
It needs the whole sequence: after 150 frames the fit was still 1-21 deg off, after 300 frames 0.1-7.7 deg.

Pure numpy / scipy, no I/O.  Boxes are ``(cx, cy, length, beam, angle)`` in image px, the angle that of the
length axis (rad).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from harborwatch.geometry.boxes import box_axes, box_axis_ends
from harborwatch.geometry.homography import apply

#: A box whose log length departs by more than this from its track's median, the drone's altitude taken out
#: (:func:`_usable`), is left out of the fit (a
#: length / beam flip, a box cut by another vessel, a merged detection): ``log(1.16)``.
OUTLIER_LOG = 0.15
#: Frames over which the outlier screen takes the drone's altitude as constant (a running median of the boxes'
#: log-length departures from their vessels' medians): 1.5 s at the simulator's 20 frames/s.
ALTITUDE_WINDOW = 31
#: deg: a fitted tilt is worth giving the camera-motion compensation (``harborwatch run --camera-tilt sizes``,
#: ``eval.table1 --cmc-tilt sizes``) when both its standard errors are at most this; else the tilt is left to
#: the compensation's own estimate on the way.  The standard errors count the boxes' jitter only; on the flying
#: drone's ten seeds the given fits lay within 2 of them but one (2.7), at 0.13-0.77 deg.
MAX_STDERR_DEG = 1.0
#: A fitted tilt is given only when the view swept at least this share of the image's longer side over the
#: scene (:func:`worth_giving`).  The sizes tell the tilt through the perspective's change across the image,
#: which a flying camera's sweep brings to every vessel (moving-uav: 152-456 px of a 1280 px image); a hovering
#: one (5-23 px) leaves it to the vessels' own motion, and there 13 of 30 hovering runs (seeds 0-9) had standard
#: errors under 1 deg yet lay up to 3.35 deg off, six of them beyond 2 standard errors (the truth nadir).  A
#: hovering camera's tilt matters little to the compensation either way.
MIN_VIEW_SWEEP = 0.1
#: The least number of boxes beyond the fitted constants (one per vessel and per frame) and the tilt: fewer
#: leave the residual scale, and so the standard errors, unfounded.
MIN_DOF = 20
#: The first fit's robust loss scale (log units: 1 % of length), of the order of a ship's box jitter.
LOSS_SCALE = 0.01
#: deg: the coarse grid the fit is also started from (:func:`_grid_starts`): its step, half-span and the number
#: of its local minima tried.
GRID_STEP_DEG = 2.0
GRID_SPAN_DEG = 20.0
GRID_STARTS = 3
#: Boxes x tilts of the grid evaluated in one batch (its homogeneous end points: about 50 MB).
GRID_BATCH = 1_000_000
#: The least relative jitter a vessel's boxes are weighed with (0.3 %): a track of a few nearly identical boxes
#: must not take the whole fit.
TRACK_SCALE_FLOOR = 0.003


@dataclass(frozen=True)
class SizeTilt:
    """A tilt fitted by :func:`fit_tilt_from_sizes`.

    ``pitch``, ``roll``: rad (camera-to-world ``Rz(yaw) Rx(pitch) Ry(roll)``, :mod:`harborwatch.sim.camera`);
    ``stderr``: their standard errors, rad (from the fit's curvature and its robust residual scale, with every
    box taken as independent; it shrinks as boxes accumulate); ``observations``: boxes used; ``tracks``: the
    vessels they belong to; ``residual``: the robust scale (1.4826 x median absolute residual) of the log
    lengths at the fit, about the boxes' relative length jitter."""

    pitch: float
    roll: float
    stderr: tuple[float, float]
    observations: int
    tracks: int
    residual: float

    @property
    def degrees(self) -> tuple[float, float]:
        """(pitch, roll) in degrees."""
        return float(np.degrees(self.pitch)), float(np.degrees(self.roll))

    @property
    def stderr_degrees(self) -> tuple[float, float]:
        """Their standard errors in degrees."""
        return float(np.degrees(self.stderr[0])), float(np.degrees(self.stderr[1]))

    def determined(self, max_stderr_deg: float) -> bool:
        """Whether both standard errors are finite and at most ``max_stderr_deg`` degrees."""
        se = self.stderr_degrees
        return bool(np.all(np.isfinite(se)) and max(se) <= max_stderr_deg)


def worth_giving(fit: SizeTilt, view_sweep_px: float, image_side_px: float) -> tuple[bool, str]:
    """Whether ``fit`` should be given to the camera-motion compensation, and if not why: both standard errors
    within :data:`MAX_STDERR_DEG`, and the view's sweep over the scene (``view_sweep_px``,
    :attr:`harborwatch.track.Tracker.view_sweep`) at least :data:`MIN_VIEW_SWEEP` of the image's longer side
    ``image_side_px``."""
    if not fit.determined(MAX_STDERR_DEG):
        se = fit.stderr_degrees
        return False, f"standard errors {se[0]:.2f} / {se[1]:.2f} deg, over {MAX_STDERR_DEG:g}"
    if not view_sweep_px >= MIN_VIEW_SWEEP * image_side_px:
        return False, (f"the view swept {view_sweep_px:.0f} px, under {MIN_VIEW_SWEEP:g} of the image's "
                       f"{image_side_px:.0f} px: too little of the perspective seen (a hovering camera, or too "
                       f"short a video)")
    return True, ""


def decide(tracker) -> tuple[SizeTilt | None, dict]:
    """After a first pass over a recorded video with ``tracker`` (a :class:`~harborwatch.track.Tracker` made
    with ``record_sizes``): the tilt fitted on its vessels' sizes (:meth:`~harborwatch.track.Tracker.tilt_from_sizes`)
    when :func:`worth_giving`, else None, and what to record of it, the same for ``harborwatch run`` and
    ``eval.table1``: ``size_tilt_deg`` (pitch, roll), ``size_tilt_stderr_deg``, ``size_tilt_boxes``,
    ``size_tilt_vessels`` (each None where not fitted), ``view_sweep_px``, and when not given,
    ``size_tilt_not_given`` (why) or ``size_tilt_error`` (why it could not be fitted)."""
    rec: dict = {"size_tilt_deg": None, "size_tilt_stderr_deg": None, "size_tilt_boxes": None,
                 "size_tilt_vessels": None, "view_sweep_px": round(float(tracker.view_sweep), 1)}
    try:
        fit = tracker.tilt_from_sizes()
    except ValueError as e:
        return None, {**rec, "size_tilt_error": str(e)}
    rnd = lambda v: [round(float(x), 4) for x in v]  # noqa: E731
    rec.update(size_tilt_deg=rnd(fit.degrees), size_tilt_stderr_deg=rnd(fit.stderr_degrees),
               size_tilt_boxes=fit.observations, size_tilt_vessels=fit.tracks)
    given, why = worth_giving(fit, tracker.view_sweep, max(tracker.image_size or (0, 0)))
    return (fit, rec) if given else (None, {**rec, "size_tilt_not_given": why})


def rectified_log_lengths(boxes: np.ndarray, rectifier: np.ndarray, outlines=None) -> np.ndarray:
    """``(N,)`` log of each box's length after the homography ``rectifier``: the distance between the images of
    the two ends of its length axis (exact for that segment; the perspective varies along a 500 px ship).
    ``outlines``: N polygons ``(K_i, 2)`` or None (image px, each box's mask hull); a box with a usable one
    (:func:`harborwatch.track.motion.pad_outlines`) is measured by it instead: the extent of the rectified
    outline along the rectified length axis.  The box of a hull's perspective image is not the image of the
    hull's box (its ends are the outline's extreme points, which the perspective picks), and on the
    simulator's exact boxes of moving-uav that alone biased the fit by 0.3-1.3 deg (0.1-0.6 with the
    outlines)."""
    from harborwatch.track.motion import pad_outlines

    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 5)
    pts, rows = pad_outlines(outlines) if outlines is not None else (np.zeros((0, 3, 2)), np.zeros(0, np.int64))
    return _log_lengths(boxes, rectifier, pts, rows)


def _log_lengths(boxes: np.ndarray, rectifier: np.ndarray, pts: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """:func:`rectified_log_lengths` with the outlines already padded: ``pts`` ``(M, K, 2)`` of boxes ``rows``."""
    ends = apply(rectifier, box_axis_ends(boxes).reshape(-1, 2)).reshape(-1, 2, 2)
    axis = ends[:, 0] - ends[:, 1]
    length = np.linalg.norm(axis, axis=1)
    if len(rows):
        u = axis[rows] / length[rows, None]
        q = apply(rectifier, pts.reshape(-1, 2)).reshape(pts.shape)
        along = np.einsum("mkj,mj->mk", q, u)
        length = length.copy()
        length[rows] = along.max(axis=1) - along.min(axis=1)
    return np.log(length)


def two_way_residuals(y: np.ndarray, a: np.ndarray, b: np.ndarray, w: np.ndarray | None = None) -> np.ndarray:
    """``y`` less its (``w``-weighted) least-squares fit ``u[a] + v[b]`` (one constant per group of ``a``, one
    per group of ``b``; ``a``, ``b`` integer labels 0..n-1), solved exactly: the ``b`` constants eliminated, the
    ``a`` ones from the small reduced system (its one free constant by least norm; disconnected groups too).
    ``y`` ``(N,)``, or ``(N, G)``: G columns fitted at once, each on its own."""
    from scipy.sparse import csr_matrix

    y = np.asarray(y, dtype=np.float64)
    w = np.ones(len(y)) if w is None else np.asarray(w, dtype=np.float64)
    na, nb = int(a.max()) + 1, int(b.max()) + 1
    N = np.bincount(a * nb + b, w, na * nb).reshape(na, nb)
    if y.ndim == 1:
        sa, sb = np.bincount(a, w * y, na), np.bincount(b, w * y, nb)
    else:                           # many columns: the weighted group sums as sparse products
        rows = np.arange(len(y))
        sa = csr_matrix((w, (a, rows)), shape=(na, len(y))) @ y
        sb = csr_matrix((w, (b, rows)), shape=(nb, len(y))) @ y
    inv_nb = 1.0 / np.maximum(N.sum(axis=0), 1e-300)
    M = np.diag(N.sum(axis=1)) - (N * inv_nb) @ N.T
    u = np.linalg.lstsq(M, sa - N @ (sb.T * inv_nb).T, rcond=None)[0]
    v = ((sb - N.T @ u).T * inv_nb).T
    return y - u[a] - v[b]


def _group_medians(x: np.ndarray, g: np.ndarray, n: int) -> np.ndarray:
    """``(n,)`` the median of ``x`` over each group of labels ``g`` (0..n-1; NaN for an empty group)."""
    order = np.lexsort((x, g))
    counts = np.bincount(g, minlength=n)
    starts = np.cumsum(counts) - counts
    xs = x[order]
    has = counts > 0
    lo = starts[has] + (counts[has] - 1) // 2
    hi = starts[has] + counts[has] // 2
    out = np.full(n, np.nan)
    out[has] = (xs[lo] + xs[hi]) / 2
    return out


def _running_medians(x: np.ndarray, frames: np.ndarray, half: int) -> np.ndarray:
    """``(N,)`` for each row, the median of ``x`` over the rows whose frame lies within ``half`` frames of its
    own (a window cut short at the sequence's ends, not padded)."""
    order = np.argsort(frames, kind="stable")
    fs, xs = frames[order], x[order]
    uf = np.unique(fs)
    lo = np.searchsorted(fs, uf - half, side="left")
    hi = np.searchsorted(fs, uf + half, side="right")
    per_frame = np.array([np.median(xs[i:j]) for i, j in zip(lo, hi)])
    return per_frame[np.searchsorted(uf, frames)]


def _usable(track_ids: np.ndarray, frames: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """Rows worth fitting: finite, positive sizes, within :data:`OUTLIER_LOG` of their track's median log
    length once the drone's altitude is taken out (the median departure from the track medians of every box
    within :data:`ALTITUDE_WINDOW` frames: a flying drone's 20 s can change its altitude by more than the
    screen, and a frame of two boxes cannot tell which one is off), and (repeatedly, as dropping rows can empty
    a frame) in a frame with two such boxes or more and a track with two or more."""
    keep = np.isfinite(boxes).all(axis=1) & (boxes[:, 2] > 0) & (boxes[:, 3] > 0)
    if keep.any():
        logl = np.log(boxes[keep, 2])
        fk = frames[keep]
        _, ti = np.unique(track_ids[keep], return_inverse=True)
        altitude = np.zeros(len(logl))
        for _ in range(2):
            size = _group_medians(logl - altitude, ti, int(ti.max()) + 1)
            altitude = _running_medians(logl - size[ti], fk, ALTITUDE_WINDOW // 2)
        keep[np.flatnonzero(keep)] = np.abs(logl - size[ti] - altitude) <= OUTLIER_LOG
    while True:
        _, fi, fc = np.unique(frames[keep], return_inverse=True, return_counts=True)
        _, ti, tc = np.unique(track_ids[keep], return_inverse=True, return_counts=True)
        drop = (fc[fi] < 2) | (tc[ti] < 2)
        if not drop.any():
            return keep
        idx = np.flatnonzero(keep)
        keep[idx[drop]] = False


def _grid_log_lengths(boxes: np.ndarray, rectifiers: np.ndarray) -> np.ndarray:
    """``(N, G)``: :func:`rectified_log_lengths` of ``boxes`` (their axes, no outlines) under each of the ``G``
    homographies ``rectifiers`` ``(G, 3, 3)``, in one call."""
    ends = box_axis_ends(boxes).reshape(-1, 2)                                  # (2N, 2): +e, -e ends
    q = np.column_stack([ends, np.ones(len(ends))]) @ rectifiers.transpose(0, 2, 1)     # (G, 2N, 3)
    p = q[..., :2] / q[..., 2:]                                                 # (G, 2N, 2)
    return np.log(np.linalg.norm(p[:, 0::2] - p[:, 1::2], axis=2)).T


def _grid_starts(boxes: np.ndarray, ti: np.ndarray, fi: np.ndarray, width: int, height: int, fov_deg: float,
                 bound: float, step_deg: float = GRID_STEP_DEG, starts: int = GRID_STARTS) -> list[np.ndarray]:
    """Starting tilts for the fit: the ``starts`` lowest robust costs (the boxes' axes only, the fit's first
    loss) of a grid of ``step_deg`` over +-``min(bound, GRID_SPAN_DEG)``, each a local minimum of the grid."""
    from harborwatch.track.motion import tilt_rectifier

    span = min(np.degrees(bound), GRID_SPAN_DEG)
    ax = np.clip(np.radians(np.arange(-span, span + 1e-9, step_deg)), -bound, bound)
    rectifiers = np.stack([tilt_rectifier(width, height, fov_deg, p, r) for p in ax for r in ax])
    step = max(1, GRID_BATCH // max(len(boxes), 1))                 # tilts per batch: bounded memory
    cost = np.empty(len(rectifiers))
    for k in range(0, len(rectifiers), step):
        z = two_way_residuals(_grid_log_lengths(boxes, rectifiers[k:k + step]), ti, fi) / LOSS_SCALE
        cost[k:k + step] = np.sum(np.sqrt(1.0 + z * z) - 1.0, axis=0)
    cost = cost.reshape(len(ax), len(ax))
    pad = np.pad(cost, 1, constant_values=np.inf)
    neighbours = np.stack([pad[1 + di:1 + di + len(ax), 1 + dj:1 + dj + len(ax)]
                           for di in (-1, 0, 1) for dj in (-1, 0, 1) if di or dj])
    minima = np.argwhere(cost <= neighbours.min(axis=0))
    order = np.argsort(cost[minima[:, 0], minima[:, 1]])[:starts]
    return [np.array([ax[i], ax[j]]) for i, j in minima[order]]


def fit_tilt_from_sizes(track_ids, frames, boxes, width: int, height: int, fov_deg: float,
                        init: tuple[float, float] = (0.0, 0.0), max_tilt_deg: float = 30.0,
                        outlines=None) -> SizeTilt:
    """The camera tilt (pitch, roll, rad) under which the vessels keep their lengths (module doc).

    ``track_ids`` ``(N,)`` (which vessel), ``frames`` ``(N,)`` (which frame: boxes of one frame share the
    drone's altitude), ``boxes`` ``(N, 5)`` image px of a ``width`` x ``height`` camera of horizontal field of
    view ``fov_deg``; ``init``: the starting tilt, rad; the estimate stays within ``max_tilt_deg``.  Give
    whole boxes only (not cut by the image border, not merged), of tracks confirmed as vessels.  ``outlines``:
    one mask hull (``(K, 2)`` image px) or None per box, measured instead of the box
    (:func:`rectified_log_lengths`) for each vessel whose every box has a usable one (the two measures differ
    by the perspective, so a vessel is measured one way throughout).

    Raises ``ValueError`` for inputs of mismatched shapes, a field of view outside (0, 180) or too little
    to fit: fewer than 20 usable boxes (a box is usable in a frame with another and on a vessel seen twice),
    or fewer than :data:`MIN_DOF` beyond the per-vessel and per-frame constants.  A tilt that the boxes do not
    tell (a hovering camera over vessels that barely move) comes back with large ``stderr``, and one at the
    bound ``max_tilt_deg`` with an infinite one: check :meth:`SizeTilt.determined`."""
    from scipy.optimize import least_squares

    from harborwatch.track.motion import tilt_rectifier

    track_ids = np.asarray(track_ids).reshape(-1)
    frames = np.asarray(frames).reshape(-1)
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 5)
    if not (len(track_ids) == len(frames) == len(boxes)) or outlines is not None and len(outlines) != len(boxes):
        raise ValueError(f"track_ids, frames, boxes (and outlines) must have one row per box, got "
                         f"{len(track_ids)}, {len(frames)}, {len(boxes)}"
                         + ("" if outlines is None else f", {len(outlines)}"))
    if not (np.isfinite(fov_deg) and 0.0 < fov_deg < 180.0) or width < 2 or height < 2:
        raise ValueError(f"need an image of at least 2 x 2 px and a field of view in (0, 180) deg, got "
                         f"{width} x {height}, {fov_deg}")
    keep = _usable(track_ids, frames, boxes)
    n = int(keep.sum())
    _, ti = np.unique(track_ids[keep], return_inverse=True)
    _, fi = np.unique(frames[keep], return_inverse=True)
    nt, nf = (int(ti.max()) + 1, int(fi.max()) + 1) if n else (0, 0)
    dof = n - nt - nf - 2 + 1       # the boxes less the fitted constants (one of them free) and the tilt
    if n < 20 or dof < MIN_DOF:
        raise ValueError(f"too few boxes to fit the tilt from vessel sizes: {n} usable (whole boxes of vessels "
                         f"seen twice or more, in frames that hold two or more) of {nt} vessels in {nf} frames, "
                         f"{max(dof, 0)} beyond the per-vessel and per-frame constants; at least 20 boxes and "
                         f"{MIN_DOF} beyond needed")
    boxes = boxes[keep]
    from harborwatch.track.motion import pad_outlines

    pts, rows = (pad_outlines([outlines[i] for i in np.flatnonzero(keep)]) if outlines is not None else
                 (np.zeros((0, 3, 2)), np.zeros(0, np.int64)))
    if len(rows):        # a hull that does not measure its own box (degenerate, or a different object) is none
        along = np.einsum("mkj,mj->mk", pts, box_axes(boxes[rows, 4])[0])
        extent = along.max(axis=1) - along.min(axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            sane = np.isfinite(extent) & (extent > 0) & (np.abs(np.log(extent / boxes[rows, 2])) <= OUTLIER_LOG)
        pts, rows = pts[sane], rows[sane]
    if len(rows):        # one measure per vessel: the outlines only for a vessel whose every box has one
        whole = np.bincount(ti[rows], minlength=nt) == np.bincount(ti, minlength=nt)
        pts, rows = pts[whole[ti[rows]]], rows[whole[ti[rows]]]

    def residuals(theta: np.ndarray, w: np.ndarray | None = None) -> np.ndarray:
        R = tilt_rectifier(width, height, fov_deg, float(theta[0]), float(theta[1]))
        r = two_way_residuals(_log_lengths(boxes, R, pts, rows), ti, fi, w)
        return r if w is None else r * np.sqrt(w)

    bound = np.radians(max_tilt_deg)
    x0 = np.clip(np.asarray(init, dtype=np.float64).reshape(2), -0.99 * bound, 0.99 * bound)
    kw = dict(bounds=([-bound] * 2, [bound] * 2), x_scale=0.05, diff_step=1e-4, loss="soft_l1")
    # the cost has a long curved valley with more than one minimum (moving-uav seed 4: 2.4 deg apart, the one
    # reached from nadir the worse): started from ``init`` and from the best points of a coarse grid
    first = min((least_squares(residuals, x0=x, f_scale=LOSS_SCALE, **kw)
                 for x in [x0, *_grid_starts(boxes, ti, fi, width, height, fov_deg, bound)]),
                key=lambda o: o.cost)
    # each vessel weighed by its own jitter (a yacht's box is several times noisier than a ship's): the robust
    # scale of its residuals at the first fit, floored at TRACK_SCALE_FLOOR
    r = first.fun
    scale_k = np.empty(nt)
    for k in range(nt):
        rk = r[ti == k]
        scale_k[k] = 1.4826 * np.median(np.abs(rk - np.median(rk)))
    w = 1.0 / np.maximum(scale_k, TRACK_SCALE_FLOOR)[ti] ** 2
    out = least_squares(residuals, x0=first.x, args=(w,), f_scale=2.0, **kw)
    scale = 1.4826 * float(np.median(np.abs(out.fun)))         # in units of each vessel's own jitter: about 1
    # scipy's ``jac`` carries the robust loss's weights (below 1), so for Gaussian jitter this covariance is
    # about 13 % wider than the sandwich estimate: conservative, as the guard wants
    JtJ = out.jac.T @ out.jac
    at_bound = bool(np.any(np.abs(out.x) >= bound * (1 - 1e-6)))   # the minimum lies beyond the search
    if at_bound or np.linalg.cond(JtJ) > 1e12:
        stderr = (float("inf"), float("inf"))
    else:
        cov = scale ** 2 * np.linalg.inv(JtJ) * n / dof
        stderr = tuple(float(v) for v in np.sqrt(np.clip(np.diag(cov), 0.0, None)))
    residual = 1.4826 * float(np.median(np.abs(residuals(out.x))))
    return SizeTilt(float(out.x[0]), float(out.x[1]), stderr, n, nt, residual)
