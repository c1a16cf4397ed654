"""A detector model's operating point, carried in its own ONNX file (metadata key :data:`METADATA_KEY`).

The post-processing a learned model needs depends on that model: how far its foreground bleeds past the hull
(the box calibration: length and beam factors, then margins in px), the instance score threshold, and how many hits the tracker
should ask before it trusts a track of its detections.  All are chosen on held-out scenes after training
(``python -m harborwatch.eval.table1_tune --out DIR --calibrate``) and written into the model file, so a
retrained model brings its own and an old setting never meets a new model.

Keys (all optional): ``box_scale`` (length, beam) factors for the letterboxed frame and ``box_margin``
(length, beam) image px taken off after them; ``box_scale_tiled`` and ``box_margin_tiled`` the same for
tiled inference (``Detector(scale=...)``); the other keys serve both ways of running the network, chosen at
the input ``scale`` says (letterboxed when absent), so a detector run the other way takes them unless given
its own; ``score_threshold``; ``min_area`` (instance mask px);
``n_init`` (tracker confirmation hits); ``min_aspect`` (the smallest length / beam of a box the detector
returns, unless the image border cut it: vessels seen from above are elongated, and squat blobs are a
learned model's persistent false positives); ``low_score`` (<= ``score_threshold``: the floor of the tracker's
second association stage, ByteTrack's: detections scoring in ``[low_score, score_threshold)`` only extend
confirmed tracks; a detector runs down to it only when asked, :func:`use_second_stage`); ``low_n_init`` (with
``low_score``, an integer >= ``n_init``: such detections may also start tracks, confirmed after that many
consecutive hits, :class:`harborwatch.track.TrackerParams`); ``tentative_max_age_s`` (seconds in [0, 3]: a
tentative track of the detector's outlives gaps up to that long, so its ``n_init`` or ``low_n_init`` hits
need not be consecutive; absent: 0, at its first miss); ``confirm_first_frame`` (true: the tracker confirms
the first frame's detections at the threshold at once, ByteTrack's rule; absent: off); ``merge_px`` (frame px: an instance
smaller than that which touches another one smaller than that joins it instead of both being dropped,
:func:`harborwatch.detect.extract_instances` ``min_part_px``; absent: off); ``flip`` (true or ``"boxes"``: the operating
point was chosen with that test-time flip, ``Detector(flip=...)``, which a ``Detector`` then runs by default;
absent: off); ``refine`` (true: the operating point was chosen with the box refiner,
:mod:`harborwatch.detect.refine`, which a ``Detector`` then runs on its boxes by default; absent: off);
``scale`` (network px per frame px the operating point was chosen at: with it a ``Detector`` runs tiled at
that scale by default, and its box calibration is ``box_scale_tiled`` / ``box_margin_tiled``, margins in
frame px at that scale); ``chosen_on`` (free text: which
scenes, which command).  A model without the key runs uncalibrated: raw
boxes, score threshold :data:`FALLBACK_SCORE_THRESHOLD`, the detector's own minimum area, the tracker's own
``n_init``.

Reading needs only ONNX Runtime; writing needs the ``onnx`` package (the ``train`` extra).

>>> parse_calibration('{"box_scale": [1.0, 0.75], "score_threshold": 0.8, "n_init": 5}')["box_scale"]
(1.0, 0.75)
>>> parse_calibration(None)
{}
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any, Mapping, Optional, Union

#: ONNX metadata property holding the JSON operating point.
METADATA_KEY = "harborwatch.calibration"
#: Instance score threshold of a model that carries no calibration (a detection-F1 choice of the first model).
FALLBACK_SCORE_THRESHOLD = 0.65

__all__ = ["METADATA_KEY", "FALLBACK_SCORE_THRESHOLD", "parse_calibration", "read_calibration",
           "write_calibration", "tracker_params", "use_second_stage", "tracking_settings", "box_factors",
           "box_margins"]


def _length_beam(value: Any, name: str, ok, what: str) -> tuple[float, float]:
    """``value`` as two finite floats (length, beam) that each pass ``ok``; else ``ValueError`` ("``name``
    must be ``what`` (length, beam), got ...")."""
    try:
        pair = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        pair = ()
    if len(pair) != 2 or not all(math.isfinite(v) and ok(v) for v in pair):
        raise ValueError(f"{name} must be {what} (length, beam), got {value!r}")
    return pair  # type: ignore[return-value]


def box_factors(value: Any, name: str = "box_scale") -> tuple[float, float]:
    """``value`` as the (length, beam) factors of a box calibration, two finite numbers > 0; else
    ``ValueError`` ("``name`` must be ...").

    >>> box_factors([1, 0.75])
    (1.0, 0.75)
    """
    return _length_beam(value, name, lambda v: v > 0, "two positive numbers")


def box_margins(value: Any, name: str = "box_margin") -> tuple[float, float]:
    """``value`` as the (length, beam) px of a box margin, two finite numbers in [0, 1000]; else
    ``ValueError`` ("``name`` must be ...").

    >>> box_margins([2, 4.5])
    (2.0, 4.5)
    """
    return _length_beam(value, name, lambda v: 0 <= v <= 1000, "two px counts in [0, 1000]")


def _flag(raw: dict, key: str, out: dict) -> None:
    """A true / false key of ``raw``: ``out[key] = True`` when true, nothing when false or absent, else
    ``ValueError`` naming it."""
    if raw.get(key) is None:
        return
    if not isinstance(raw[key], bool):
        raise ValueError(f"calibration {key} must be true or false, got {raw[key]!r}")
    if raw[key]:
        out[key] = True


def parse_calibration(text: Optional[str]) -> dict[str, Any]:
    """The operating point from its JSON ``text`` (None or empty: ``{}``), checked; ``ValueError`` names the
    bad key."""
    if not text:
        return {}
    try:
        raw = json.loads(text)
    except json.JSONDecodeError as e:
        raise ValueError(f"calibration is not JSON: {e}") from None
    if not isinstance(raw, dict):
        raise ValueError(f"calibration must be a JSON object, got {type(raw).__name__}")
    out: dict[str, Any] = {}
    for key in ("box_scale", "box_scale_tiled"):
        if raw.get(key) is not None:
            out[key] = box_factors(raw[key], f"calibration {key}")
    for key in ("box_margin", "box_margin_tiled"):
        if raw.get(key) is not None:
            out[key] = box_margins(raw[key], f"calibration {key}")
    if raw.get("score_threshold") is not None:
        s = raw["score_threshold"]
        if not (isinstance(s, (int, float)) and not isinstance(s, bool) and 0.0 <= float(s) <= 1.0):
            raise ValueError(f"calibration score_threshold must be in [0, 1], got {s!r}")
        out["score_threshold"] = float(s)
    if raw.get("n_init") is not None:
        n = raw["n_init"]
        if not (isinstance(n, int) and not isinstance(n, bool) and 1 <= n <= 100):
            raise ValueError(f"calibration n_init must be an integer in 1..100, got {n!r}")
        out["n_init"] = int(n)
    if raw.get("min_area") is not None:
        a = raw["min_area"]
        if not (isinstance(a, int) and not isinstance(a, bool) and 0 <= a <= 100_000):
            raise ValueError(f"calibration min_area must be an integer px count in 0..100000, got {a!r}")
        out["min_area"] = int(a)
    if raw.get("merge_px") is not None:
        from .infer import check_merge_px       # the detector's own bounds (infer imports this module)

        out["merge_px"] = check_merge_px(raw["merge_px"], "calibration merge_px")
    if raw.get("min_aspect") is not None:
        from .infer import check_min_aspect     # the detector's own bounds (infer imports this module)

        a = raw["min_aspect"]
        if not isinstance(a, (int, float)):     # a number, not its text (bools: refused by the check)
            raise ValueError(f"calibration min_aspect must be a length / beam ratio, got {a!r}")
        out["min_aspect"] = check_min_aspect(a, "calibration min_aspect")
    if raw.get("low_score") is not None:
        s = raw["low_score"]
        if not (isinstance(s, (int, float)) and not isinstance(s, bool) and 0.0 <= float(s) <= 1.0):
            raise ValueError(f"calibration low_score must be in [0, 1], got {s!r}")
        if float(s) > out.get("score_threshold", 1.0):
            raise ValueError(f"calibration low_score {s!r} is above its score_threshold {out['score_threshold']}")
        out["low_score"] = float(s)
    if raw.get("low_n_init") is not None:
        n = raw["low_n_init"]
        if not (isinstance(n, int) and not isinstance(n, bool) and out.get("n_init", 1) <= n <= 1000):
            raise ValueError(f"calibration low_n_init must be an integer in {out.get('n_init', 1)}..1000 "
                             f"(not below n_init), got {n!r}")
        if "low_score" not in out:
            raise ValueError("calibration low_n_init needs the low_score it was chosen with")
        out["low_n_init"] = int(n)
    if raw.get("tentative_max_age_s") is not None:
        from harborwatch.track.tracker import check_tentative_max_age     # the tracker's own bounds

        a = check_tentative_max_age(raw["tentative_max_age_s"], name="calibration tentative_max_age_s")
        if a > 0:
            out["tentative_max_age_s"] = a
    _flag(raw, "confirm_first_frame", out)
    if raw.get("flip") is not None:
        from .infer import check_flip           # the detector's own values (infer imports this module)

        f = check_flip(raw["flip"], "calibration flip")
        if f:
            out["flip"] = f
    _flag(raw, "refine", out)
    if raw.get("scale") is not None:
        v = raw["scale"]
        if not (isinstance(v, (int, float)) and not isinstance(v, bool) and 0.05 <= float(v) <= 4.0):
            raise ValueError(f"calibration scale must be a number in [0.05, 4] (network px per frame px), got {v!r}")
        if "box_scale_tiled" not in out:
            raise ValueError("calibration scale needs the box_scale_tiled it was chosen with")
        out["scale"] = float(v)
    if raw.get("chosen_on") is not None:
        out["chosen_on"] = str(raw["chosen_on"])
    return out


def tracker_params(detector: Any) -> dict[str, Any]:
    """Tracker parameters a detector asks for on top of the tracker's defaults: its calibration's ``n_init``
    (a learned model's false positives flicker, so its tracks are confirmed after more hits), and
    ``low_score`` when the detector returns detections under its threshold for the second stage
    (:func:`use_second_stage`), with the calibration's ``low_n_init`` if it has one, and its
    ``tentative_max_age_s`` and ``confirm_first_frame``; ``{}`` for a detector without any (any callable).

    >>> class D: calibration = {"n_init": 5, "score_threshold": 0.8, "low_n_init": 10}; low_score = 0.6
    >>> tracker_params(D()), tracker_params(print)
    ({'n_init': 5, 'low_score': 0.6, 'low_n_init': 10}, {})
    """
    cal = getattr(detector, "calibration", None) or {}
    out: dict[str, Any] = {"n_init": int(cal["n_init"])} if "n_init" in cal else {}
    if "tentative_max_age_s" in cal:
        out["tentative_max_age_s"] = float(cal["tentative_max_age_s"])
    if cal.get("confirm_first_frame"):
        out["confirm_first_frame"] = True
    low = getattr(detector, "low_score", None)
    if low is not None and low < getattr(detector, "score_threshold", 1.0):
        out["low_score"] = float(low)
        if "low_n_init" in cal:
            out["low_n_init"] = int(cal["low_n_init"])
    return out


def use_second_stage(detector: Any) -> Any:
    """Set a :class:`~harborwatch.detect.Detector`'s ``low_score`` to its calibration's, so that it also
    returns the detections a tracker's second stage takes (a no-op without one, when the detector was given
    its own, or when it is not below the detector's threshold); returns the detector.  For tracking pipelines (``table1 --detector model``,
    ``harborwatch run --detector model``); a detector used for detections alone leaves it off."""
    low = (getattr(detector, "calibration", None) or {}).get("low_score")
    if low is not None and hasattr(detector, "low_score") and detector.low_score is None:   # explicit one stays
        detector.low_score = low
    return detector


def tracking_settings(detector: Any) -> dict[str, Any]:
    """A learned :class:`~harborwatch.detect.Detector` made ready for tracking at its file's operating point:
    :func:`use_second_stage` on it, then the :class:`harborwatch.Tracker` keywords that go with it, its score
    threshold as ``min_score`` and :func:`tracker_params` (what ``harborwatch run --detector model`` and a
    ``Pipeline`` built without a tracker use)."""
    use_second_stage(detector)
    return {"min_score": float(detector.score_threshold), **tracker_params(detector)}


def read_calibration(session_or_path: Any) -> dict[str, Any]:
    """The operating point of an ONNX Runtime session or model file (``{}`` when it carries none)."""
    if isinstance(session_or_path, (str, os.PathLike)):
        import onnxruntime as ort

        session_or_path = ort.InferenceSession(str(session_or_path), providers=["CPUExecutionProvider"])
    meta = session_or_path.get_modelmeta().custom_metadata_map
    return parse_calibration(meta.get(METADATA_KEY))


def write_calibration(path: Union[str, os.PathLike], calibration: Mapping[str, Any]) -> dict[str, Any]:
    """Write ``calibration`` (checked by :func:`parse_calibration`) into the ONNX file at ``path``, replacing
    any earlier one; the graph and weights are untouched.  Written through a temporary file, so a failure
    leaves the model as it was.  Returns the calibration as stored."""
    import onnx

    stored = parse_calibration(json.dumps({k: (list(v) if isinstance(v, tuple) else v)
                                           for k, v in calibration.items()}))
    text = json.dumps({k: (list(v) if isinstance(v, tuple) else v) for k, v in stored.items()})   # known keys
    path = Path(path)
    model = onnx.load(str(path))
    props = [p for p in model.metadata_props if p.key != METADATA_KEY]
    del model.metadata_props[:]
    model.metadata_props.extend(props)
    model.metadata_props.add(key=METADATA_KEY, value=text)
    tmp = path.with_suffix(".calibrating.onnx")
    try:
        onnx.save(model, str(tmp))
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return stored
