"""The few records that cross stage boundaries.

Each record is a dataclass of parallel numpy arrays (one row per object), built with keyword arguments named
as its fields; optional fields default to ``None``.  Field names are part of the public API.

Conventions (see DESIGN.md):

* an oriented box is ``(cx, cy, length, beam, angle)`` in pixels, ``length >= beam``, ``angle`` in radians in
  ``[-pi/2, pi/2)`` measured from the image +x axis towards +y (image y points down);
* time is seconds from frame timestamps; velocities are px/s;
* ids are positive integers; ``classes`` are integer indices into :data:`CLASSES`.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Optional, Sequence

import numpy as np

#: Vessel class names, in the order used by the integer ``classes`` arrays and written in CSV files.
#: ``large``: container ships, tankers, bulk carriers (120-300 m); ``ferry``: ferries and patrol boats
#: (40-80 m); ``tug``: tugs (20-35 m); ``small``: small craft and yachts (6-15 m).
CLASSES: tuple[str, ...] = ("large", "ferry", "tug", "small")

#: Track status values in :attr:`Tracks.status`.
TRACK_STATUS: tuple[str, ...] = ("tentative", "confirmed", "lost")


def class_index(name: str) -> int:
    """Index of a class name in :data:`CLASSES` (raises ``ValueError`` with the valid names)."""
    try:
        return CLASSES.index(name)
    except ValueError:
        raise ValueError(f"unknown vessel class {name!r}; expected one of {', '.join(CLASSES)}") from None


def _as_array(value, dtype, shape_tail: tuple[int, ...], name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=dtype)
    if arr.size == 0:
        arr = arr.reshape((0,) + shape_tail)
    if arr.shape[1:] != shape_tail:
        raise ValueError(f"{name} must have shape (N{''.join(', %d' % s for s in shape_tail)}), got {arr.shape}")
    return arr


def _check_len(record, n: int) -> None:
    for f in fields(record):
        value = getattr(record, f.name)
        if value is None or isinstance(value, str) or f.name in ("index", "time", "image"):
            continue
        if len(value) != n:
            raise ValueError(f"{type(record).__name__}.{f.name} has {len(value)} rows, expected {n}")


@dataclass
class Frame:
    """One video frame: its 0-based ``index``, its timestamp ``time`` in seconds, and the BGR ``image``."""

    index: int
    time: float
    image: np.ndarray

    def __post_init__(self) -> None:
        self.index = int(self.index)
        self.time = float(self.time)
        if not np.isfinite(self.time):
            raise ValueError(f"frame {self.index}: timestamp must be finite, got {self.time}")
        img = np.asarray(self.image)
        if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8 or img.shape[0] == 0 or img.shape[1] == 0:
            raise ValueError(f"frame {self.index}: image must be H x W x 3 uint8 (BGR), got {img.shape} {img.dtype}")
        self.image = img


@dataclass
class Detections:
    """Vessel instances found in one frame.

    ``boxes`` (N, 5) oriented boxes in px; ``scores`` (N,) in [0, 1]; ``classes`` (N,) indices into
    :data:`CLASSES`; ``masks`` N boolean instance masks cropped to ``mask_origins`` (N, 2) integer
    ``(x0, y0)`` of each crop's top-left pixel; ``hulls`` N convex polygons (K_i, 2) in px;
    ``embeddings`` (N, 128) float32 L2-normalised appearance descriptors, or None.
    """

    boxes: np.ndarray
    scores: np.ndarray
    classes: np.ndarray
    masks: Optional[Sequence[np.ndarray]] = None
    mask_origins: Optional[np.ndarray] = None
    hulls: Optional[Sequence[np.ndarray]] = None
    embeddings: Optional[np.ndarray] = None

    def __post_init__(self) -> None:
        self.boxes = _as_array(self.boxes, np.float64, (5,), "boxes")
        n = len(self.boxes)
        self.scores = _as_array(self.scores, np.float64, (), "scores")
        self.classes = _as_array(self.classes, np.int64, (), "classes")
        if self.mask_origins is not None:
            self.mask_origins = _as_array(self.mask_origins, np.int64, (2,), "mask_origins")
        if self.embeddings is not None:
            emb = np.asarray(self.embeddings, dtype=np.float32)
            if emb.ndim != 2:
                raise ValueError(f"embeddings must have shape (N, D), got {emb.shape}")
            self.embeddings = emb
        _check_len(self, n)

    def __len__(self) -> int:
        return len(self.boxes)

    @classmethod
    def empty(cls) -> "Detections":
        return cls(boxes=np.zeros((0, 5)), scores=np.zeros(0), classes=np.zeros(0, np.int64))

    def select(self, keep) -> "Detections":
        """The subset of rows given by an index array or boolean mask."""
        keep = np.asarray(keep)
        idx = np.flatnonzero(keep) if keep.dtype == bool else keep.astype(np.int64)
        pick = lambda seq: None if seq is None else [seq[i] for i in idx]  # noqa: E731
        return Detections(
            boxes=self.boxes[idx],
            scores=self.scores[idx],
            classes=self.classes[idx],
            masks=pick(self.masks),
            mask_origins=None if self.mask_origins is None else self.mask_origins[idx],
            hulls=pick(self.hulls),
            embeddings=None if self.embeddings is None else self.embeddings[idx],
        )


@dataclass
class Tracks:
    """The tracker's vessels after one update.

    ``ids`` (N,) positive integers stable over a run; ``boxes`` (N, 5) px; ``velocities`` (N, 2) px/s of the
    box centre (in the stabilised frame when camera motion is compensated); ``covariances`` (N, 2, 2) px²/s²,
    the covariance of each velocity; ``classes`` (N,); ``status`` (N,) strings from :data:`TRACK_STATUS`;
    ``headings`` (N,) radians of the direction of motion (bow), NaN when unknown; ``scores`` (N,) the
    matched detection's score (NaN when coasting); ``hulls`` N convex polygons (px) of the last matched mask;
    ``state_covariances`` (N, 4, 4) the covariance of ``(cx, cy, vx, vy)`` (px², px²/s, px²/s²: the centre's
    uncertainty, the velocity's, and their correlation), whose lower-right block is ``covariances``;
    ``box_stds`` (N, 3) the std of each box's length, beam (px) and angle (rad) (the filter's, in the image).
    """

    ids: np.ndarray
    boxes: np.ndarray
    velocities: np.ndarray
    covariances: Optional[np.ndarray] = None
    classes: Optional[np.ndarray] = None
    status: Optional[np.ndarray] = None
    headings: Optional[np.ndarray] = None
    scores: Optional[np.ndarray] = None
    hulls: Optional[Sequence[np.ndarray]] = None
    state_covariances: Optional[np.ndarray] = None
    box_stds: Optional[np.ndarray] = None

    def __post_init__(self) -> None:
        self.ids = _as_array(self.ids, np.int64, (), "ids")
        self.boxes = _as_array(self.boxes, np.float64, (5,), "boxes")
        self.velocities = _as_array(self.velocities, np.float64, (2,), "velocities")
        if self.covariances is not None:
            self.covariances = _as_array(self.covariances, np.float64, (2, 2), "covariances")
        if self.state_covariances is not None:
            self.state_covariances = _as_array(self.state_covariances, np.float64, (4, 4), "state_covariances")
        if self.box_stds is not None:
            self.box_stds = _as_array(self.box_stds, np.float64, (3,), "box_stds")
        if self.classes is not None:
            self.classes = _as_array(self.classes, np.int64, (), "classes")
        if self.status is not None:
            self.status = np.asarray(self.status, dtype=object).reshape(-1)
        if self.headings is not None:
            self.headings = _as_array(self.headings, np.float64, (), "headings")
        if self.scores is not None:
            self.scores = _as_array(self.scores, np.float64, (), "scores")
        _check_len(self, len(self.ids))

    def __len__(self) -> int:
        return len(self.ids)

    @classmethod
    def empty(cls) -> "Tracks":
        return cls(ids=np.zeros(0, np.int64), boxes=np.zeros((0, 5)), velocities=np.zeros((0, 2)))


@dataclass
class Collisions:
    """Pairs of tracks on a collision course in one frame.

    ``pairs`` (M, 2) track ids ``(a, b)`` with ``a < b``; ``ttc`` (M,) seconds to first contact of the hulls
    (0 when touching now); ``ttc_low``/``ttc_high`` (M,) the 5th-95th percentile interval from the centre and
    velocity uncertainty (NaN when unknown); ``tcpa`` (M,) s and ``dcpa`` (M,) px (or m when a ground sample distance is
    known) of the centres' closest point of approach; ``contact`` (M, 2) the predicted first contact point in
    px; ``method`` the TTC method's name; ``probability`` (M,) probability of contact within the horizon.
    """

    pairs: np.ndarray
    ttc: np.ndarray
    ttc_low: Optional[np.ndarray] = None
    ttc_high: Optional[np.ndarray] = None
    tcpa: Optional[np.ndarray] = None
    dcpa: Optional[np.ndarray] = None
    contact: Optional[np.ndarray] = None
    method: str = "exact"
    probability: Optional[np.ndarray] = None

    def __post_init__(self) -> None:
        self.pairs = _as_array(self.pairs, np.int64, (2,), "pairs")
        self.ttc = _as_array(self.ttc, np.float64, (), "ttc")
        for name in ("ttc_low", "ttc_high", "tcpa", "dcpa", "probability"):
            if getattr(self, name) is not None:
                setattr(self, name, _as_array(getattr(self, name), np.float64, (), name))
        if self.contact is not None:
            self.contact = _as_array(self.contact, np.float64, (2,), "contact")
        _check_len(self, len(self.pairs))

    def __len__(self) -> int:
        return len(self.pairs)

    @classmethod
    def empty(cls, method: str = "exact") -> "Collisions":
        return cls(pairs=np.zeros((0, 2), np.int64), ttc=np.zeros(0), method=method)


__all__ = ["CLASSES", "TRACK_STATUS", "class_index", "Frame", "Detections", "Tracks", "Collisions"]
