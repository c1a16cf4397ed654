"""Contact sheet (PNG) of a few simulated frames with their truth: oriented boxes, ids, visibility, time.

>>> import numpy as np
>>> sheet = contact_sheet([(0, 0.0, np.zeros((72, 128, 3), np.uint8), None)], cols=1, tile_width=64)
>>> sheet.shape[1], sheet.dtype
(64, dtype('uint8'))
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

__all__ = ["contact_sheet", "write_preview"]

_COLORS = [(0, 255, 255), (255, 200, 0), (0, 200, 255), (255, 0, 255), (0, 255, 0), (255, 128, 128),
           (128, 255, 128), (128, 128, 255)]


def _annotate(img: np.ndarray, truth) -> np.ndarray:
    from ..geometry import box_corners

    out = img.copy()
    if truth is None or len(truth.ids) == 0:
        return out
    corners = box_corners(truth.boxes)
    thick = max(1, img.shape[1] // 640)
    for i, vid in enumerate(truth.ids):
        c = _COLORS[int(vid) % len(_COLORS)]
        if not np.isfinite(corners[i]).all():
            continue
        pts = np.round(corners[i] * 16).astype(np.int32)
        style = cv2.LINE_AA if truth.visibility[i] >= 0.5 else cv2.LINE_4
        cv2.polylines(out, [pts], True, c, thick, style, shift=4)
        # bow marker: the front side (A-B) is drawn thicker
        cv2.line(out, tuple(pts[0]), tuple(pts[1]), c, thick + 1, cv2.LINE_AA, shift=4)
        org = tuple(int(v) for v in np.round(truth.boxes[i, :2]))
        cv2.putText(out, f"{int(vid)} {truth.visibility[i]:.2f}", org, cv2.FONT_HERSHEY_SIMPLEX,
                    0.45 * thick + 0.1, c, thick, cv2.LINE_AA)
    return out


def contact_sheet(frames, cols: int = 4, tile_width: int = 480, title: str = "") -> np.ndarray:
    """Tile annotated frames into one BGR image.

    ``frames``: sequence of ``(index, time_s, image (H, W, 3) uint8, truth or None)`` where ``truth`` has
    ``ids``, ``boxes`` (N, 5) px and ``visibility`` (N,) (an :class:`harborwatch.sim.export.FrameTruth`).
    Returns (rows * tile_h + title bar, cols * tile_width, 3) uint8; raises ``ValueError`` on no frames.
    """
    frames = list(frames)
    if not frames:
        raise ValueError("contact_sheet needs at least one frame")
    cols = max(1, min(cols, len(frames)))
    h0, w0 = frames[0][2].shape[:2]
    tile_h = max(1, int(round(tile_width * h0 / w0)))
    rows = (len(frames) + cols - 1) // cols
    bar = 28 if title else 0
    sheet = np.zeros((bar + rows * tile_h, cols * tile_width, 3), np.uint8)
    if title:
        cv2.putText(sheet, title, (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 255), 1, cv2.LINE_AA)
    for n, (index, t, img, truth) in enumerate(frames):
        tile = cv2.resize(_annotate(img, truth), (tile_width, tile_h), interpolation=cv2.INTER_AREA)
        cv2.putText(tile, f"#{index}  t={t:.2f}s", (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1,
                    cv2.LINE_AA)
        r, c = divmod(n, cols)
        sheet[bar + r * tile_h: bar + (r + 1) * tile_h, c * tile_width:(c + 1) * tile_width] = tile
    return sheet


def write_preview(path, frames, cols: int = 4, tile_width: int = 480, title: str = "") -> Path:
    """Write :func:`contact_sheet` of ``frames`` to ``path`` (PNG); raises ``OSError`` if it cannot."""
    path = Path(path)
    sheet = contact_sheet(frames, cols=cols, tile_width=tile_width, title=title)
    if not cv2.imwrite(str(path), sheet):
        raise OSError(f"could not write the preview {path}")
    return path
