"""Pictures of depth frames and estimates (used by ``env.render()`` and the CLI).

:func:`draw_rows` draws a whole picture: a header (column titles "observed depth (+ estimate contour)",
"estimate", "overlay"; a depth colour bar in mm; the overlay legend, red observed only, green estimate
only, yellow both; a line stating the crop and the depth range) above one row per frame. Every row
shares one :class:`View`: one fixed depth range (so a depth has the same colour in every row) and one
crop around the hand, zoomed to a readable panel size. :func:`side_by_side` is the older bare
three-panel row (per-frame colours, full frame), kept for callers that use it.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np


def colorize_depth(depth_mm: np.ndarray, near_mm: float | None = None, far_mm: float | None = None) -> np.ndarray:
    """``(H, W)`` depth in mm -> ``(H, W, 3)`` uint8 RGB; no data is black.

    ``cv2.COLORMAP_TURBO`` entries 255 (near, dark red) down to 40 (far, blue) over
    ``[near_mm, far_mm]`` (default: the valid pixels' range); depths outside it are clipped.
    """
    depth = np.asarray(depth_mm, dtype=np.float32)
    valid = depth > 0
    rgb = np.zeros(depth.shape + (3,), dtype=np.uint8)
    if not valid.any():
        return rgb
    near = float(depth[valid].min()) if near_mm is None else near_mm
    far = float(depth[valid].max()) if far_mm is None else far_mm
    span = max(far - near, 1e-6)
    scaled = np.clip((far - depth) / span, 0.0, 1.0)
    gray = (40 + 215 * scaled).astype(np.uint8)
    bgr = cv2.applyColorMap(gray, cv2.COLORMAP_TURBO)
    rgb[valid] = bgr[valid][:, ::-1]
    return rgb


def silhouette_overlay(observed_mm: np.ndarray, rendered_mm: np.ndarray) -> np.ndarray:
    """Observed silhouette in red, rendered in green, overlap yellow: ``(H, W, 3)`` uint8."""
    rgb = np.zeros(np.shape(observed_mm) + (3,), dtype=np.uint8)
    rgb[..., 0] = np.where(np.asarray(observed_mm) > 0, 230, 0)
    rgb[..., 1] = np.where(np.asarray(rendered_mm) > 0, 230, 0)
    return rgb


def side_by_side(observed_mm: np.ndarray, rendered_mm: np.ndarray, label: str | None = None) -> np.ndarray:
    """Observed depth | rendered estimate | silhouette overlay, ``(H, 3W, 3)`` uint8 RGB.

    The observed panel carries the estimate's silhouette contour in white; ``label``
    (e.g. ``"frame 12"``) is written on every panel.
    """
    observed_mm = np.asarray(observed_mm, dtype=np.float32)
    rendered_mm = np.asarray(rendered_mm, dtype=np.float32)
    both = np.concatenate([observed_mm[observed_mm > 0], rendered_mm[rendered_mm > 0]])
    near = float(both.min()) if both.size else None
    far = float(both.max()) if both.size else None
    panels = _three_panels(observed_mm, rendered_mm, near, far)
    width = observed_mm.shape[1]
    image = np.ascontiguousarray(np.concatenate(panels, axis=1))
    if label:
        scale = max(0.3, observed_mm.shape[0] / 480.0)
        for k in range(3):
            cv2.putText(image, label, (k * width + 4, int(18 * scale) + 2), cv2.FONT_HERSHEY_SIMPLEX, 0.6 * scale,
                        (255, 255, 255), 1, cv2.LINE_AA)
    return image


def contour_width_px(panel_height: int) -> int:
    """The estimate contour's white line width in px on a panel ``panel_height`` px tall: 2 px up to 480 px
    tall, one more per further 240 px (with a 1 px dark rim on each side)."""
    return max(2, int(panel_height) // 240)


def _three_panels(observed_mm: np.ndarray, rendered_mm: np.ndarray, near_mm: float | None,
                  far_mm: float | None) -> list[np.ndarray]:
    """Observed depth with the estimate's contour (white), the rendered estimate, the silhouette overlay:
    three ``(H, W, 3)`` uint8 RGB panels of ``(H, W)`` mm frames, depth coloured over ``[near_mm, far_mm]``."""
    observed_panel = np.ascontiguousarray(colorize_depth(observed_mm, near_mm, far_mm))
    contours, _ = cv2.findContours((rendered_mm > 0).astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    width = contour_width_px(observed_mm.shape[0])
    cv2.drawContours(observed_panel, contours, -1, (0, 0, 0), width + 2)  # a dark rim keeps it seen on any colour
    cv2.drawContours(observed_panel, contours, -1, _WHITE, width)
    return [observed_panel, colorize_depth(rendered_mm, near_mm, far_mm), silhouette_overlay(observed_mm, rendered_mm)]


# ------------------------------------------------------------------ annotated pictures (one view per run)
Box = tuple[int, int, int, int]
"""A crop ``(x0, y0, x1, y1)`` in frame pixels, ends exclusive."""

HEADER_HEIGHT = 112
"""Height in px of the header (column titles, depth colour bar, overlay legend, crop line) of :func:`draw_rows`."""
GAP_PX = 2
"""Width in px of the grey lines between panels and between rows of :func:`draw_rows`."""
COLUMN_TITLES = (("observed depth", "(+ estimate contour)"), ("estimate",), ("overlay",))
OVERLAY_LEGEND = (((230, 0, 0), "observed only"), ((0, 230, 0), "estimate only"), ((230, 230, 0), "both"))
NO_HAND_RANGE_MM = (200.0, 1200.0)
"""The depth range of a view that has no valid pixel at all (only the colour bar shows it)."""
NO_HAND_TEXT, NO_HAND_COLOUR = "no hand seen", (255, 80, 80)
"""Written across the observed panel of a row whose observed frame has no hand pixel."""
_BAR_TOP, _BAR_HEIGHT = 44, 12
_HEADER_BG, _GAP_GREY, _WHITE = (32, 32, 32), (80, 80, 80), (255, 255, 255)
_FONT, _FONT_SCALE = cv2.FONT_HERSHEY_SIMPLEX, 0.45


@dataclass(frozen=True)
class View:
    """One depth range and one crop, shared by every row (and video frame) of a picture.

    ``near_mm``/``far_mm``: the colour range (mm), ``box``: the crop in frame pixels,
    ``frame_size``: ``(W, H)`` of the full frame, ``panel_size``: ``(w, h)`` of one drawn panel
    (the crop resized, nearest neighbour).
    """

    near_mm: float
    far_mm: float
    box: Box
    frame_size: tuple[int, int]
    panel_size: tuple[int, int]

    @property
    def zoom(self) -> float:
        """Panel pixels per frame pixel (vertically)."""
        return self.panel_size[1] / (self.box[3] - self.box[1])

    def describe(self) -> str:
        """E.g. ``"crop x 40-119, y 20-99 of 160x120, zoom 3x"`` (inclusive pixel ranges)."""
        x0, y0, x1, y1 = self.box
        width, height = self.frame_size
        zoom = f"{self.zoom:.0f}" if abs(self.zoom - round(self.zoom)) < 1e-6 else f"{self.zoom:.2f}"
        if self.box == (0, 0, width, height):
            return f"full frame {width}x{height}, zoom {zoom}x"
        return f"crop x {x0}-{x1 - 1}, y {y0}-{y1 - 1} of {width}x{height}, zoom {zoom}x"


def depth_range(values_mm: np.ndarray, percentiles: tuple[float, float] = (1.0, 99.0),
                step_mm: float = 10.0, min_span_mm: float = 20.0) -> tuple[float, float]:
    """``(near_mm, far_mm)`` for depth values ``(N,)`` mm (valid ones only, ``> 0``).

    The ``percentiles`` of the values, rounded outwards to ``step_mm`` and widened about their
    middle to at least ``min_span_mm``; :data:`NO_HAND_RANGE_MM` when there are no values.
    """
    values = np.asarray(values_mm, dtype=np.float64).ravel()
    values = values[values > 0]
    if values.size == 0:
        return NO_HAND_RANGE_MM
    low, high = np.percentile(values, percentiles)
    near, far = np.floor(low / step_mm) * step_mm, np.ceil(high / step_mm) * step_mm
    if far - near < min_span_mm:
        middle = (near + far) / 2
        near, far = middle - min_span_mm / 2, middle + min_span_mm / 2
    return float(max(near, 0.0)), float(far)


def _grow(lo: int, hi: int, size: int, limit: int) -> tuple[int, int]:
    """The interval ``[lo, hi)`` grown about its middle to ``size`` (at most ``limit``), kept in ``[0, limit)``."""
    size = min(max(size, hi - lo), limit)
    lo = (lo + hi - size) // 2
    lo = min(max(lo, 0), limit - size)
    return lo, lo + size


def hand_box(shape: tuple[int, int], rows: np.ndarray, cols: np.ndarray, margin: float = 0.15,
             min_margin_px: int = 6, min_size_px: int = 32, min_aspect: float = 0.75,
             aspect: float | None = None) -> Box:
    """The crop around the hand pixels of a ``(H, W)`` frame.

    ``rows`` ``(H,)`` / ``cols`` ``(W,)`` bool: whether any hand pixel lies in that row / column
    (over all drawn frames). The hand's bounding box gets a margin of ``margin`` times its larger
    side (at least ``min_margin_px``), a size of at least ``min_size_px`` and a width of at least
    ``min_aspect`` times its height, or exactly the width/height ratio ``aspect`` where given, all
    within the frame. No hand pixel at all: the full frame.
    """
    height, width = shape
    if not rows.any():
        return (0, 0, width, height)
    y0, y1 = np.flatnonzero(rows)[[0, -1]]
    x0, x1 = np.flatnonzero(cols)[[0, -1]]
    pad = max(min_margin_px, int(round(margin * max(x1 - x0 + 1, y1 - y0 + 1))))
    y0, y1 = max(int(y0) - pad, 0), min(int(y1) + 1 + pad, height)
    x0, x1 = max(int(x0) - pad, 0), min(int(x1) + 1 + pad, width)
    y0, y1 = _grow(y0, y1, min_size_px, height)
    x0, x1 = _grow(x0, x1, max(min_size_px, int(np.ceil(min_aspect * (y1 - y0)))), width)
    if aspect is not None:
        y0, y1 = _grow(y0, y1, int(round((x1 - x0) / aspect)), height)
        x0, x1 = _grow(x0, x1, int(round((y1 - y0) * aspect)), width)
    return (x0, y0, x1, y1)


def make_view(depths_mm: Iterable[np.ndarray], near_far_mm: tuple[float, float] | None = None, *,
              min_panel_height: int = 240, max_zoom: int = 8, panel_height: int | None = None,
              aspect: float | None = None, max_values_per_frame: int = 20000, **box_options: Any) -> View:
    """The :class:`View` of a picture from all the depth frames it will draw.

    ``depths_mm``: ``(H, W)`` mm depth frames (observed and rendered alike, 0 = no data), read once.
    The depth range is ``near_far_mm`` or :func:`depth_range` of the valid pixels (at most
    ``max_values_per_frame`` per frame, evenly strided); the crop is :func:`hand_box` of the union of
    all frames' valid pixels (``box_options`` and ``aspect`` go there). Panels are the crop zoomed by
    the smallest integer (at most ``max_zoom``) that makes them ``min_panel_height`` px tall, or, with
    ``panel_height``, exactly that tall (float zoom; width ``panel_height * aspect`` when ``aspect`` is
    given, so that the panel size does not depend on the crop).
    """
    shape, rows, cols, values = None, None, None, []
    for depth in depths_mm:
        depth = np.asarray(depth)
        if shape is None:
            shape, rows, cols = depth.shape, np.zeros(depth.shape[0], bool), np.zeros(depth.shape[1], bool)
        elif depth.shape != shape:
            raise ValueError(f"depth frames differ in shape: {depth.shape} and {shape}")
        valid = depth > 0
        rows |= valid.any(axis=1)
        cols |= valid.any(axis=0)
        found = depth[valid]
        values.append(found[:: max(1, -(-found.size // max_values_per_frame))])
    if shape is None:
        raise ValueError("make_view needs at least one depth frame")
    if near_far_mm is None:
        near_far_mm = depth_range(np.concatenate(values))
    near, far = (float(v) for v in near_far_mm)
    if not 0 <= near < far:
        raise ValueError(f"the depth range must have 0 <= near < far, got {near_far_mm}")
    box = hand_box(shape, rows, cols, aspect=aspect, **box_options)
    box_w, box_h = box[2] - box[0], box[3] - box[1]
    if panel_height is not None:
        size = (int(round(panel_height * aspect)) if aspect else int(round(box_w * panel_height / box_h)), panel_height)
    else:
        zoom = int(min(max(1, -(-min_panel_height // box_h)), max_zoom))
        size = (box_w * zoom, box_h * zoom)
    return View(near, far, box, (shape[1], shape[0]), size)


def zoom_to_view(array: np.ndarray, view: View) -> np.ndarray:
    """A ``(H, W, ...)`` frame-sized array cropped to ``view.box`` and resized (nearest neighbour,
    pixel centres) to the panel: ``(h, w, ...)``."""
    array = np.asarray(array)
    if array.shape[:2] != view.frame_size[::-1]:
        raise ValueError(f"frame has shape {array.shape[:2]}, the view is for {view.frame_size[::-1]}")
    x0, y0, x1, y1 = view.box
    width, height = view.panel_size
    rows = y0 + ((np.arange(height) + 0.5) * (y1 - y0) / height).astype(np.intp)
    cols = x0 + ((np.arange(width) + 0.5) * (x1 - x0) / width).astype(np.intp)
    return array[rows[:, None], cols[None, :]]


def panel_origin(view: View, row: int, column: int) -> tuple[int, int]:
    """``(y, x)`` px of the top-left pixel of panel ``column`` (0 observed, 1 estimate, 2 overlay) of
    row ``row`` in a :func:`draw_rows` picture."""
    width, height = view.panel_size
    return HEADER_HEIGHT + row * (height + GAP_PX), column * (width + GAP_PX)


def depth_colour_bar(near_mm: float, far_mm: float, width: int, height: int) -> np.ndarray:
    """``(height, width, 3)`` uint8 RGB: :func:`colorize_depth` of depths running linearly from
    ``near_mm`` (left column) to ``far_mm`` (right column)."""
    depths = np.maximum(np.linspace(near_mm, far_mm, width, dtype=np.float32), 1e-3)
    return colorize_depth(np.broadcast_to(depths, (height, width)), near_mm, far_mm)


def depth_ticks(near_mm: float, far_mm: float, max_ticks: int) -> np.ndarray:
    """Round depths (mm) in ``[near_mm, far_mm]``, a step of 1, 2 or 5 times a power of ten, at most
    ``max_ticks`` (>= 2) of them."""
    span = far_mm - near_mm
    for step in (m * 10.0 ** k for k in range(-1, 6) for m in (1, 2, 5)):
        if span / step <= max(max_ticks, 2) - 1:
            break
    return np.arange(np.ceil(near_mm / step) * step, far_mm + 1e-6 * step, step)


def _text(image: np.ndarray, text: str, x: int, baseline: int, max_width: int, centre: bool = False,
          colour: tuple[int, int, int] = _WHITE) -> None:
    """Write ``text`` at ``(x, baseline)`` px, shrunk to ``max_width`` px where needed (centred on ``x``)."""
    (width, _), _ = cv2.getTextSize(text, _FONT, _FONT_SCALE, 1)
    scale = _FONT_SCALE * min(1.0, max(max_width, 1) / max(width, 1))
    if centre:
        (width, _), _ = cv2.getTextSize(text, _FONT, scale, 1)
        x -= width // 2
    cv2.putText(image, text, (int(x), int(baseline)), _FONT, scale, colour, 1, cv2.LINE_AA)


def _draw_colour_bar(header: np.ndarray, view: View, x0: int, x1: int) -> None:
    """The depth colour bar with mm ticks into ``header`` between columns ``x0`` and ``x1`` px."""
    width = max(x1 - x0, 2)
    header[_BAR_TOP:_BAR_TOP + _BAR_HEIGHT, x0:x0 + width] = depth_colour_bar(view.near_mm, view.far_mm, width,
                                                                             _BAR_HEIGHT)
    span = view.far_mm - view.near_mm
    for depth in depth_ticks(view.near_mm, view.far_mm, width // 45):
        x = x0 + int(round((depth - view.near_mm) / span * (width - 1)))
        cv2.line(header, (x, _BAR_TOP + _BAR_HEIGHT), (x, _BAR_TOP + _BAR_HEIGHT + 4), _WHITE, 1)
        _text(header, f"{depth:g}", x, _BAR_TOP + _BAR_HEIGHT + 17, 44, centre=True)
    _text(header, "mm", x0 + width + 4, _BAR_TOP + _BAR_HEIGHT - 2, 30)


def draw_header(view: View) -> np.ndarray:
    """``(HEADER_HEIGHT, 3w + 2 GAP_PX, 3)`` uint8 RGB: column titles, the depth colour bar (mm)
    under the two depth columns, the overlay legend under the overlay column and a line stating
    the crop and the depth range."""
    panel_w = view.panel_size[0]
    header = np.empty((HEADER_HEIGHT, 3 * panel_w + 2 * GAP_PX, 3), np.uint8)
    header[:] = _HEADER_BG
    for column, lines in enumerate(COLUMN_TITLES):
        for k, line in enumerate(lines):
            _text(header, line, column * (panel_w + GAP_PX) + panel_w // 2, 16 + 16 * k, panel_w - 8, centre=True)
    _draw_colour_bar(header, view, 16, 2 * panel_w + GAP_PX - 36)
    legend_x = 2 * (panel_w + GAP_PX) + 10
    for k, (colour, name) in enumerate(OVERLAY_LEGEND):
        top = 42 + 16 * k
        header[top:top + 10, legend_x:legend_x + 10] = colour
        _text(header, f"{name}", legend_x + 16, top + 10, panel_w - 30)
    _text(header, f"{view.describe()}; depth {view.near_mm:g}-{view.far_mm:g} mm, one range for all rows",
          6, HEADER_HEIGHT - 10, header.shape[1] - 12)
    return header


def draw_row(observed_mm: np.ndarray, rendered_mm: np.ndarray, view: View, label: str | None = None) -> np.ndarray:
    """One row, ``(h, 3w + 2 GAP_PX, 3)`` uint8 RGB: observed depth with the estimate's contour (white) |
    rendered estimate | silhouette overlay, each the ``view``'s crop and colours; ``label`` on the first panel.

    ``observed_mm``/``rendered_mm``: ``(H, W)`` depth in mm (0 = no data) of the full frame.
    """
    observed = zoom_to_view(np.asarray(observed_mm, dtype=np.float32), view)
    rendered = zoom_to_view(np.asarray(rendered_mm, dtype=np.float32), view)
    panels = _three_panels(observed, rendered, view.near_mm, view.far_mm)
    first = panels[0]
    if label:
        cv2.putText(first, label, (5, 17), _FONT, 0.5, (0, 0, 0), 3, cv2.LINE_AA)
        cv2.putText(first, label, (5, 17), _FONT, 0.5, _WHITE, 1, cv2.LINE_AA)
    if not np.any(np.asarray(observed_mm) > 0):  # say it, rather than leave a black panel unexplained
        _text(first, NO_HAND_TEXT, first.shape[1] // 2, first.shape[0] // 2, first.shape[1] - 10, centre=True,
              colour=NO_HAND_COLOUR)
    gap = np.empty((observed.shape[0], GAP_PX, 3), np.uint8)
    gap[:] = _GAP_GREY
    return np.concatenate([panels[0], gap, panels[1], gap, panels[2]], axis=1)


def draw_rows(rows: Sequence[tuple[np.ndarray, np.ndarray, str | None]], view: View | None = None,
              near_far_mm: tuple[float, float] | None = None) -> np.ndarray:
    """The whole picture of ``rows`` of ``(observed_mm, rendered_mm, label)`` (``(H, W)`` mm depth, 0 = no
    data; label e.g. ``"frame 12"``): :func:`draw_header` above the rows (:func:`draw_row`), grey lines between
    rows; ``(HEADER_HEIGHT + n h + (n - 1) GAP_PX, 3w + 2 GAP_PX, 3)`` uint8 RGB.

    ``view``: the shared depth range and crop; default :func:`make_view` of all rows' observed and rendered
    frames (with ``near_far_mm`` as the depth range where given).
    """
    if not rows:
        raise ValueError("draw_rows needs at least one row")
    if view is None:
        view = make_view((depth for observed, rendered, _ in rows for depth in (observed, rendered)), near_far_mm)
    parts = [draw_header(view)]
    for observed, rendered, label in rows:
        if len(parts) > 1:
            line = np.empty((GAP_PX, parts[0].shape[1], 3), np.uint8)
            line[:] = _GAP_GREY
            parts.append(line)
        parts.append(draw_row(observed, rendered, view, label))
    return np.concatenate(parts, axis=0)


def frame_view(observed_mm: np.ndarray, rendered_mm: np.ndarray) -> View:
    """The :class:`View` of :func:`draw_frame`: range and crop from this one frame, the crop widened to the
    frame's aspect ratio, panels ``max(240, H)`` px tall, so the picture's size depends only on the camera."""
    height, width = np.shape(observed_mm)
    return make_view([observed_mm, rendered_mm], aspect=width / height, panel_height=max(240, height))


def draw_frame(observed_mm: np.ndarray, rendered_mm: np.ndarray, label: str | None = None) -> np.ndarray:
    """:func:`draw_rows` of one frame with :func:`frame_view` (what ``env.render()`` shows)."""
    return draw_rows([(observed_mm, rendered_mm, label)], frame_view(observed_mm, rendered_mm))
