"""Small in-place uint8 compositing helpers built from OpenCV primitives (fast on one core: every call writes
into its destination, no float copies; ``roi`` may be a view into a frame).

Example::

    >>> roi = np.zeros((2, 2, 3), np.uint8); a = np.full((2, 2), 255, np.uint8)
    >>> blend_image(roi, a, np.full((2, 2, 3), 7, np.uint8)); roi[0, 0].tolist()
    [7, 7, 7]
    >>> roi[:] = 200; darken(roi, np.full((2, 2), 255, np.uint8), 0.25); roi[0, 0].tolist()
    [150, 150, 150]
"""

from __future__ import annotations

import cv2
import numpy as np


def gray3(a: np.ndarray) -> np.ndarray:
    """(h, w) uint8 -> (h, w, 3) uint8 with the same value in every channel."""
    return cv2.cvtColor(a, cv2.COLOR_GRAY2BGR)


def blend_image(roi: np.ndarray, alpha: np.ndarray, src: np.ndarray) -> None:
    """``roi = roi * (1 - alpha/255) + src * alpha/255`` in place (``src`` (h, w, 3) uint8)."""
    a3 = gray3(alpha)
    keep = cv2.multiply(roi, a3, scale=1.0 / 255.0)
    cv2.subtract(roi, keep, dst=roi)
    cv2.add(roi, cv2.multiply(src, a3, scale=1.0 / 255.0), dst=roi)


def darken(roi: np.ndarray, alpha: np.ndarray, strength: float) -> None:
    """``roi *= 1 - strength * alpha/255`` in place (``alpha`` (h, w) uint8, ``strength`` 0..1): one
    single-channel gain map, one 3-channel multiply."""
    gain = cv2.convertScaleAbs(alpha, alpha=-float(strength), beta=255.0)    # 255 * (1 - strength * a/255)
    cv2.multiply(roi, gray3(gain), dst=roi, scale=1.0 / 255.0)
