"""Small charts drawn with OpenCV (no plotting library): grouped bars with
confidence whiskers, for reports people would rather look at than read."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ovgjax.files import write_atomic

# Distinct colours (BGR) for up to ten series, then they repeat.
_COLOURS = [
    (180, 119, 31),
    (14, 127, 255),
    (44, 160, 44),
    (40, 39, 214),
    (189, 103, 148),
    (75, 86, 140),
    (194, 119, 227),
    (127, 127, 127),
    (34, 189, 188),
    (207, 190, 23),
]


def grouped_bars(
    path: str | Path,
    title: str,
    groups: list[str],
    series: list[str],
    values: np.ndarray,
    errors: np.ndarray | None = None,
    y_max: float = 100.0,
    y_label: str = "SR %",
) -> Path:
    """Write a PNG of ``values`` float[S, G] (NaN: no bar) as bars grouped by
    ``groups``, one colour per series, with ± ``errors`` whiskers; returns
    the path."""
    import cv2

    values = np.asarray(values, float)
    s_n, g_n = values.shape
    if len(series) != s_n or len(groups) != g_n:
        raise ValueError(f"values {values.shape} do not match {len(series)} series x {len(groups)} groups")
    left, right, top, bottom = 70, 20 + 170, 40, 50
    width = max(480, left + right + g_n * (s_n * 22 + 30))
    height = 360
    img = np.full((height, width, 3), 255, np.uint8)
    plot_h = height - top - bottom

    def y_px(v: float) -> int:
        return int(round(top + plot_h * (1 - min(max(v, 0.0), y_max) / y_max)))

    font = cv2.FONT_HERSHEY_SIMPLEX
    cv2.putText(img, title, (left, 24), font, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
    for k in range(6):
        v = y_max * k / 5
        y = y_px(v)
        cv2.line(img, (left, y), (width - right, y), (225, 225, 225), 1)
        cv2.putText(img, f"{v:g}", (left - 40, y + 4), font, 0.4, (60, 60, 60), 1, cv2.LINE_AA)
    cv2.putText(img, y_label, (6, top - 10), font, 0.4, (60, 60, 60), 1, cv2.LINE_AA)
    group_w = (width - right - left) / g_n
    bar_w = max(4, int(min(22, (group_w - 20) / s_n)))
    for g in range(g_n):
        x0 = int(left + g * group_w + (group_w - bar_w * s_n) / 2)
        for s in range(s_n):
            v = values[s, g]
            if not np.isfinite(v):
                continue
            colour = _COLOURS[s % len(_COLOURS)]
            xa = x0 + s * bar_w
            cv2.rectangle(img, (xa, y_px(v)), (xa + bar_w - 2, y_px(0)), colour, -1)
            if errors is not None and np.isfinite(errors[s, g]):
                xm = xa + bar_w // 2 - 1
                lo, hi = y_px(v - errors[s, g]), y_px(v + errors[s, g])
                cv2.line(img, (xm, lo), (xm, hi), (0, 0, 0), 1)
        label = groups[g]
        cv2.putText(img, label, (int(left + g * group_w + 6), height - bottom + 18), font, 0.4, (0, 0, 0), 1)
    for s, name in enumerate(series):
        y = top + 8 + 18 * s
        x = width - right + 12
        cv2.rectangle(img, (x, y - 8), (x + 12, y + 2), _COLOURS[s % len(_COLOURS)], -1)
        cv2.putText(img, name[:22], (x + 18, y + 2), font, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    ok, png = cv2.imencode(".png", img)
    if not ok:
        raise OSError(f"could not encode {path}")
    return write_atomic(path, png.tobytes())
