"""Small charts drawn with OpenCV (no plotting library): grouped bars with
confidence whiskers and line charts side by side, for reports people would
rather look at than read."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ovgjax.files import write_image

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
    return write_image(path, img)


GREY = (150, 150, 150)


def line_panels(
    path: str | Path, title: str, panels: list[tuple[str, list[tuple[str, list, list, int | None, bool]]]]
) -> Path:
    """Write a PNG of line charts side by side, sharing one title; returns the
    path. ``panels``: (y label, lines) each, a line being (name, x, y, colour,
    dashed) with colour an index into the series colours (None: grey, for a
    baseline). Non-finite points are left out; a panel without a finite
    point is drawn empty."""
    import cv2

    pw, ph, left, right, top, bottom, legend_row = 420, 280, 60, 16, 56, 36, 16
    n_lines = max((len(lines) for _, lines in panels), default=0)
    height = top + ph + bottom + legend_row * n_lines + 8
    img = np.full((height, max(1, len(panels)) * (pw + left + right), 3), 255, np.uint8)
    font = cv2.FONT_HERSHEY_SIMPLEX
    cv2.putText(img, title, (left, 24), font, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
    for k, (y_label, lines) in enumerate(panels):
        x0 = k * (pw + left + right) + left
        pts = [(float(a), float(b)) for _, xs, ys, _, _ in lines for a, b in zip(xs, ys) if np.isfinite([a, b]).all()]
        cv2.rectangle(img, (x0, top), (x0 + pw, top + ph), (200, 200, 200), 1)
        cv2.putText(img, y_label, (x0, top - 6), font, 0.4, (60, 60, 60), 1, cv2.LINE_AA)
        if pts:
            xs_all, ys_all = np.array(pts).T
            x_lo, x_hi = xs_all.min(), max(xs_all.max(), xs_all.min() + 1e-9)
            pad = 0.05 * max(ys_all.max() - ys_all.min(), 1e-9)
            y_lo, y_hi = ys_all.min() - pad, ys_all.max() + pad

            def px(x: float, y: float, x0=x0, x_lo=x_lo, x_hi=x_hi, y_lo=y_lo, y_hi=y_hi) -> tuple[int, int]:
                return (
                    int(round(x0 + pw * (x - x_lo) / (x_hi - x_lo))),
                    int(round(top + ph * (1 - (y - y_lo) / (y_hi - y_lo)))),
                )

            for j in range(5):
                v = y_lo + (y_hi - y_lo) * j / 4
                y = px(x_lo, v)[1]
                cv2.line(img, (x0, y), (x0 + pw, y), (235, 235, 235), 1)
                cv2.putText(img, f"{v:.3g}", (x0 - 56, y + 4), font, 0.35, (60, 60, 60), 1, cv2.LINE_AA)
            for v in (x_lo, x_hi):
                cv2.putText(img, f"{v:g}", (px(v, y_lo)[0] - 10, top + ph + 16), font, 0.35, (60, 60, 60), 1)
            for _, xs, ys, colour, dashed in lines:
                c = GREY if colour is None else _COLOURS[colour % len(_COLOURS)]
                seg = [px(a, b) for a, b in zip(xs, ys) if np.isfinite([a, b]).all()]
                for p, q in zip(seg, seg[1:]):
                    _line(img, p, q, c, 2 if colour is not None else 1, dashed)
                if len(seg) == 1:
                    cv2.circle(img, seg[0], 3, c, -1)
        cv2.putText(img, "step", (x0 + pw - 30, top + ph + 30), font, 0.35, (60, 60, 60), 1)
        for i, (name, _, _, colour, dashed) in enumerate(lines):
            y = top + ph + bottom + legend_row * i + 8
            c = GREY if colour is None else _COLOURS[colour % len(_COLOURS)]
            _line(img, (x0, y - 4), (x0 + 22, y - 4), c, 2, dashed)
            cv2.putText(img, name[:60], (x0 + 28, y), font, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    return write_image(path, img)


def _line(img: np.ndarray, p: tuple[int, int], q: tuple[int, int], colour, width: int, dashed: bool) -> None:
    """A line from p to q, dashed (6 px on, 4 off) or solid."""
    import cv2

    if not dashed:
        cv2.line(img, p, q, colour, width, cv2.LINE_AA)
        return
    a, b = np.asarray(p, float), np.asarray(q, float)
    n = np.linalg.norm(b - a)
    for s in np.arange(0.0, n, 10.0):
        u, v = a + (b - a) * s / max(n, 1e-9), a + (b - a) * min(s + 6.0, n) / max(n, 1e-9)
        cv2.line(img, tuple(int(round(x)) for x in u), tuple(int(round(x)) for x in v), colour, width, cv2.LINE_AA)
