"""Points through a plane homography (or an affine map) and its local linear map.

``H`` is 3 x 3 (or a 2 x 3 affine matrix), acting on pixel or metre coordinates ``(x, y, 1)``.

>>> import numpy as np
>>> H = np.array([[2.0, 0.0, 1.0], [0.0, 2.0, 0.0], [0.0, 0.0, 1.0]])
>>> apply(H, np.array([[1.0, 1.0]])).tolist(), jacobian(H, np.array([[1.0, 1.0]]))[0].tolist()
([[3.0, 2.0]], [[2.0, 0.0], [0.0, 2.0]])
"""

from __future__ import annotations

import numpy as np

__all__ = ["as_3x3", "apply", "apply_with_jacobian", "jacobian"]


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
    return apply_with_jacobian(H, pts)[1]


def apply_with_jacobian(H: np.ndarray, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`apply` and :func:`jacobian` at once: the mapped points ``(N, 2)`` and the local linear maps
    ``(N, 2, 2)`` there, the projective divide done once."""
    H = as_3x3(H)
    pts = np.asarray(pts, dtype=np.float64).reshape(-1, 2)
    w = pts @ H[2, :2] + H[2, 2]                                  # (N,)
    q = (pts @ H[:2, :2].T + H[:2, 2]) / w[:, None]               # (N, 2)
    return q, (H[None, :2, :2] - q[:, :, None] * H[None, 2:3, :2]) / w[:, None, None]
