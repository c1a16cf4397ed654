"""Oriented boxes ``(cx, cy, length, beam, angle)``: corners, boxes from masks, rotated IoU and NMS.

Conventions (DESIGN.md): pixels; ``length >= beam``; ``angle`` in radians in ``[-pi/2, pi/2)`` from the
image +x axis towards +y (image y points down).  Corners are ordered A front-left, B front-right,
C rear-right, D rear-left with ``e = (cos a, sin a)`` and "left" ``n = (-sin a, cos a)`` (on screen, y down,
``n`` is the right-hand side of ``e``).  Side k runs from corner k to corner k+1: front, right, rear, left.

>>> import numpy as np
>>> from harborwatch.geometry import box_corners, rotated_iou
>>> box_corners(np.array([[0.0, 0.0, 4.0, 2.0, 0.0]])).shape
(1, 4, 2)
"""

from .boxes import (
    CORNER_NAMES,
    SIDE_NAMES,
    box_axes,
    box_corners,
    box_patch_transforms,
    boxes_from_corners,
    boxes_from_cv_rects,
    boxes_to_cv_rects,
    move_outline,
    normalize_boxes,
    wrap_angle,
)
from .iou import rotated_iou, rotated_iou_pairs
from .mask import box_from_mask, box_from_points, convex_hull, extent_centres, min_area_box
from .nms import rotated_nms
from .polygon import (
    clip_convex,
    convex_intersection_area,
    pad_polygons,
    polygon_area,
    polygon_centroid,
    polygon_signed_area,
)

__all__ = [
    "CORNER_NAMES",
    "SIDE_NAMES",
    "box_axes",
    "box_corners",
    "box_patch_transforms",
    "boxes_from_corners",
    "boxes_from_cv_rects",
    "boxes_to_cv_rects",
    "move_outline",
    "normalize_boxes",
    "wrap_angle",
    "rotated_iou",
    "rotated_iou_pairs",
    "box_from_mask",
    "box_from_points",
    "convex_hull",
    "min_area_box",
    "extent_centres",
    "rotated_nms",
    "clip_convex",
    "convex_intersection_area",
    "pad_polygons",
    "polygon_area",
    "polygon_centroid",
    "polygon_signed_area",
]
