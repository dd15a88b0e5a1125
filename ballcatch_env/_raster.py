"""Anti-aliased strokes and discs on a uint8 RGB image, in vectorized numpy.

Coordinates are pixels: ``(x, y)`` = (column, row), the pixel (r, c) covering
[c, c + 1) x [r, r + 1). Each primitive builds a coverage mask over its bounding box
(the largest coverage wins where a stroke overlaps itself, so a translucent line is
not darker where its samples crowd) and blends one colour through it.
"""

from __future__ import annotations

import numpy as np

__all__ = ["blend_mask", "disc", "ring", "polyline", "text_mask"]

_STEP = 0.5  # px between the samples of a stroke


def blend_mask(img: np.ndarray, mask: np.ndarray, top: int, left: int, color: np.ndarray,
               alpha: float = 1.0) -> None:
    """img[top:, left:] = (1 - a) img + a color with a = alpha * mask (clipped to the image)."""
    h, w = mask.shape
    r0, c0 = max(top, 0), max(left, 0)
    r1, c1 = min(top + h, img.shape[0]), min(left + w, img.shape[1])
    if r0 >= r1 or c0 >= c1:
        return
    a = (alpha * mask[r0 - top:r1 - top, c0 - left:c1 - left])[:, :, None]
    region = img[r0:r1, c0:c1]
    region[...] = (region * (1.0 - a) + color * a + 0.5).astype(np.uint8)


def _radial(cx: float, cy: float, reach: float) -> tuple[np.ndarray, int, int]:
    """Distances of the pixel centres around (cx, cy) within ``reach``, and the box's corner."""
    top, left = int(np.floor(cy - reach)), int(np.floor(cx - reach))
    n = int(np.ceil(2 * reach)) + 2
    rows = top + np.arange(n) + 0.5 - cy
    cols = left + np.arange(n) + 0.5 - cx
    return np.hypot(rows[:, None], cols[None, :]), top, left


def disc(img: np.ndarray, center: np.ndarray, radius: float, color: np.ndarray, alpha: float = 1.0) -> None:
    """A filled disc."""
    if not np.all(np.isfinite(center)):
        return
    d, top, left = _radial(float(center[0]), float(center[1]), radius + 1.0)
    blend_mask(img, np.clip(radius + 0.5 - d, 0.0, 1.0), top, left, color, alpha)


def ring(img: np.ndarray, center: np.ndarray, radius: float, width: float, color: np.ndarray,
         alpha: float = 1.0) -> None:
    """A circle outline of the given line width."""
    if not np.all(np.isfinite(center)):
        return
    d, top, left = _radial(float(center[0]), float(center[1]), radius + width + 1.0)
    blend_mask(img, np.clip(0.5 * width + 0.5 - np.abs(d - radius), 0.0, 1.0), top, left, color, alpha)


def _samples(points: np.ndarray) -> np.ndarray:
    """Points every ~0.5 px along the polyline (its vertices included)."""
    if len(points) == 1:
        return points
    seg = points[1:] - points[:-1]
    counts = np.maximum(np.ceil(np.hypot(seg[:, 0], seg[:, 1]) / _STEP).astype(np.int64), 1)
    idx = np.repeat(np.arange(len(seg)), counts)
    starts = np.cumsum(counts) - counts
    frac = (np.arange(idx.size) - starts[idx]) / counts[idx]
    return np.vstack([points[:-1][idx] + seg[idx] * frac[:, None], points[-1:]])


def polyline(img: np.ndarray, points: np.ndarray, width: float, color: np.ndarray,
             alpha: float = 1.0) -> None:
    """A stroke through ``points`` (k, 2) of the given width (px); non-finite points are skipped."""
    points = np.asarray(points, dtype=np.float64)
    points = points[np.all(np.isfinite(points), axis=1)]
    if len(points) == 0:
        return
    s = _samples(points)
    reach = 0.5 * width + 1.0
    top, left = int(np.floor(s[:, 1].min() - reach)), int(np.floor(s[:, 0].min() - reach))
    bottom, right = int(np.ceil(s[:, 1].max() + reach)), int(np.ceil(s[:, 0].max() + reach))
    # Only the part on the image matters: keep the mask small for strokes that leave it.
    top, left = max(top, -1), max(left, -1)
    bottom, right = min(bottom, img.shape[0] + 1), min(right, img.shape[1] + 1)
    if top >= bottom or left >= right:
        return
    k = int(np.ceil(reach))
    off = np.arange(-k, k + 1)
    base_r = np.floor(s[:, 1]).astype(np.int64)
    base_c = np.floor(s[:, 0]).astype(np.int64)
    shape = (len(s), off.size, off.size)
    rr = np.broadcast_to(base_r[:, None, None] + off[None, :, None], shape)
    cc = np.broadcast_to(base_c[:, None, None] + off[None, None, :], shape)
    cover = np.clip(0.5 * width + 0.5 - np.hypot(rr + 0.5 - s[:, 1, None, None],
                                                  cc + 0.5 - s[:, 0, None, None]), 0.0, 1.0)
    inside = (cover > 0) & (rr >= top) & (rr < bottom) & (cc >= left) & (cc < right)
    mask = np.zeros((bottom - top, right - left))
    np.maximum.at(mask, (rr[inside] - top, cc[inside] - left), cover[inside])
    blend_mask(img, mask, top, left, color, alpha)


def text_mask(font: object, text: str, size_pt: float, dpi: float) -> np.ndarray:
    """Coverage (0..1) of ``text`` rendered by a matplotlib ``FT2Font``."""
    font.set_size(size_pt, dpi)
    font.set_text(text, 0.0)
    font.draw_glyphs_to_bitmap(antialiased=True)
    return np.asarray(font.get_image(), dtype=np.float64) / 255.0
