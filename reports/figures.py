"""Figure plumbing: a headless matplotlib (Agg) figure → embedded PNG, with its axis labels
recorded and checked (every numeric axis names its unit in parentheses).

Plotting modules build a ``matplotlib.figure.Figure`` and hand it to :func:`finish`, which checks
the labels, renders PNG at :data:`DPI` and returns a :class:`Fig` record.
"""
from __future__ import annotations

import base64
import io
import re
from dataclasses import dataclass

import numpy as np

import matplotlib

matplotlib.use("Agg")
from matplotlib.figure import Figure  # noqa: E402  (after choosing the backend)

DPI = 110
MAX_POINTS = 4000  # per plotted series; long flights are decimated to this
WIDTH_IN = 7.2
_UNIT = re.compile(r"\(([^()]+)\)\s*$")


@dataclass(frozen=True)
class Fig:
    """One rendered figure: ``key`` (stable id), ``caption``, ``png`` bytes, ``labels``
    (one ``(xlabel, ylabel[, zlabel])`` per axes)."""

    key: str
    caption: str
    png: bytes
    labels: tuple[tuple[str, ...], ...]

    @property
    def data_uri(self) -> str:
        return "data:image/png;base64," + base64.b64encode(self.png).decode("ascii")


def new_figure(height_in: float, width_in: float = WIDTH_IN, layout: str | None = "constrained") -> Figure:
    """A figure not attached to pyplot (no global state, thread-safe, fast).  ``layout=None``
    for figures that place their axes themselves (:func:`fixed_margins`): constrained layout
    measures every text box on every draw, half the cost of a many-panel figure."""
    return Figure(figsize=(width_in, height_in), dpi=DPI, layout=layout)


def fixed_margins(fig: Figure, left_in: float, right_in: float, top_in: float, bottom_in: float,
                  wspace_in: float = 0.0, hspace_in: float = 0.0, cols: int = 1, rows: int = 1) -> None:
    """Place a ``rows`` × ``cols`` grid of subplots with margins and gaps given in inches."""
    w, h = fig.get_size_inches()
    ax_w = (w - left_in - right_in - (cols - 1) * wspace_in) / cols
    ax_h = (h - top_in - bottom_in - (rows - 1) * hspace_in) / rows
    fig.subplots_adjust(left=left_in / w, right=1 - right_in / w, bottom=bottom_in / h, top=1 - top_in / h,
                        wspace=wspace_in / ax_w if cols > 1 else 0.2, hspace=hspace_in / ax_h if rows > 1 else 0.2)


def stride(n: int, max_points: int = MAX_POINTS) -> int:
    """Decimation step so that ``n`` samples plot as at most ``max_points``."""
    return max(1, -(-n // max_points))


def decimate(t: np.ndarray, *ys: np.ndarray, max_points: int = MAX_POINTS):
    """Every ``stride``-th sample plus the last one (for smooth series; use
    :func:`minmax_envelope` where peaks matter)."""
    n = len(t)
    k = stride(n, max_points)
    if k == 1:
        return (t, *ys)
    idx = np.arange(0, n, k)
    if idx[-1] != n - 1:
        idx = np.append(idx, n - 1)
    return (t[idx], *(y[idx] for y in ys))


def minmax_envelope(t: np.ndarray, y: np.ndarray, max_points: int = MAX_POINTS):
    """``(t, y)`` reduced to the min and max of each window, interleaved (peaks survive)."""
    n = len(t)
    k = stride(n, max_points // 2)
    if k == 1:
        return t, y
    m = n // k
    yy = y[: m * k].reshape(m, k)
    tt = t[: m * k].reshape(m, k)
    lo, hi = yy.argmin(axis=1), yy.argmax(axis=1)
    first_lo = lo < hi
    i1 = np.where(first_lo, lo, hi)
    i2 = np.where(first_lo, hi, lo)
    rows = np.arange(m)
    t_out = np.column_stack([tt[rows, i1], tt[rows, i2]]).ravel()
    y_out = np.column_stack([yy[rows, i1], yy[rows, i2]]).ravel()
    return np.append(t_out, t[-1]), np.append(y_out, y[-1])


def axis_labels(fig: Figure) -> tuple[tuple[str, ...], ...]:
    out = []
    for ax in fig.axes:
        if getattr(ax, "_report_colorbar", False):
            continue
        labels = [ax.get_xlabel(), ax.get_ylabel()]
        if hasattr(ax, "get_zlabel"):
            labels.append(ax.get_zlabel())
        out.append(tuple(labels))
    return tuple(out)


def check_labels(fig: Figure, key: str) -> tuple[tuple[str, ...], ...]:
    """Every axes has labels; every numeric axis label ends with ``(unit)``.  Categorical axes
    are marked by the plotting code with ``ax._report_categorical = {"x"}`` (or "y")."""
    labels = axis_labels(fig)
    for ax, lab in zip((a for a in fig.axes if not getattr(a, "_report_colorbar", False)), labels):
        cat = getattr(ax, "_report_categorical", set())
        for axis, text in zip("xyz", lab):
            shared = getattr(ax, "_report_shared_" + axis, False)
            if shared:
                continue
            if not text:
                raise ValueError(f"figure {key}: an axes has no {axis} label")
            if axis not in cat and not _UNIT.search(text):
                raise ValueError(f"figure {key}: {axis} label {text!r} names no unit '(...)'")
    return labels


def finish(fig: Figure, key: str, caption: str) -> Fig:
    """Check the labels, render to PNG (opaque RGB: the figures have a white background, and a
    PDF needs an alpha channel split into a separate mask), return the record."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from PIL import Image

    labels = check_labels(fig, key)
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    rgb = np.asarray(canvas.buffer_rgba())[..., :3]
    buf = io.BytesIO()
    Image.fromarray(rgb, "RGB").save(buf, format="PNG", dpi=(DPI, DPI))
    return Fig(key=key, caption=caption, png=buf.getvalue(), labels=labels)
