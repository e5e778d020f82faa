"""Pictures (:mod:`hand_fit_env.drawing`): one depth range and one crop per picture, header, colour bar.

Exact tests on tiny synthetic depth frames; only the last one renders (``env.render()`` on the ray caster).
"""

from __future__ import annotations

import cv2
import gymnasium as gym
import numpy as np
import pytest

from hand_fit_env import drawing
from hand_fit_env.drawing import (
    GAP_PX,
    HEADER_HEIGHT,
    colorize_depth,
    depth_colour_bar,
    draw_header,
    draw_rows,
    make_view,
    panel_origin,
    side_by_side,
    zoom_to_view,
)

TURBO = cv2.applyColorMap(np.arange(256, dtype=np.uint8)[:, None], cv2.COLORMAP_TURBO)[:, 0, ::-1]  # (256, 3) RGB


def frame(*blocks: tuple[int, int, int, int, float], shape: tuple[int, int] = (30, 40)) -> np.ndarray:
    """A ``shape`` depth frame (mm) that is 0 except for ``blocks`` ``(y0, y1, x0, x1, depth_mm)``."""
    depth = np.zeros(shape, np.float32)
    for y0, y1, x0, x1, value in blocks:
        depth[y0:y1, x0:x1] = value
    return depth


def colour_at(picture: np.ndarray, view: drawing.View, row: int, column: int, y: int, x: int) -> np.ndarray:
    """The colour ``picture`` gives frame pixel ``(y, x)`` in panel ``column`` of row ``row`` (at the
    middle of the pixel's zoomed block)."""
    marker = np.zeros(tuple(reversed(view.frame_size)), bool)
    marker[y, x] = True
    ys, xs = np.nonzero(zoom_to_view(marker, view))
    top, left = panel_origin(view, row, column)
    return picture[top + int(ys.mean()), left + int(xs.mean())]


def turbo_index(colours: np.ndarray) -> np.ndarray:
    """The colormap entry of each ``(N, 3)`` RGB colour, -1 where it is not one."""
    hits = (colours[:, None, :] == TURBO[None]).all(axis=-1)
    return np.where(hits.any(axis=1), hits.argmax(axis=1), -1)


def test_the_same_depth_has_the_same_colour_in_every_row():
    a = frame((5, 10, 5, 10, 500.0), (5, 10, 20, 25, 600.0))
    b = frame((5, 10, 5, 10, 600.0), (5, 10, 20, 25, 900.0))
    # drawn alone, 600 mm is the far end of a's range and the near end of b's
    assert not np.array_equal(colorize_depth(a)[7, 22], colorize_depth(b)[7, 7])
    view = make_view([a, a, b, b])
    picture = draw_rows([(a, a, "frame 0"), (b, b, "frame 1")], view)
    for column in (0, 1):
        same = colour_at(picture, view, 0, column, 7, 22), colour_at(picture, view, 1, column, 7, 7)
        np.testing.assert_array_equal(*same)
        np.testing.assert_array_equal(same[0], colorize_depth(np.float32([[600.0]]), view.near_mm, view.far_mm)[0, 0])
    assert view.near_mm <= 500.0 and view.far_mm >= 890.0
    # a given range is used as it is
    fixed = make_view([a, b], (400.0, 1000.0))
    assert (fixed.near_mm, fixed.far_mm) == (400.0, 1000.0)
    np.testing.assert_array_equal(draw_rows([(a, a, None)], near_far_mm=(400.0, 1000.0)),
                                  draw_rows([(a, a, None)], fixed))


def test_one_crop_holds_every_hand_pixel_and_the_size_follows_the_zoom():
    shape = (150, 200)
    observed = [frame((40, 60, 50, 70, 700.0), shape=shape), frame(shape=shape)]
    rendered = [frame((45, 62, 52, 71, 710.0), shape=shape),
                frame((80, 100, 120, 140, 720.0), shape=shape)]
    rows = [(o, r, f"frame {t}") for t, (o, r) in enumerate(zip(observed, rendered, strict=True))]
    view = make_view(d for o, r in zip(observed, rendered, strict=True) for d in (o, r))
    x0, y0, x1, y1 = view.box
    ys, xs = np.nonzero(np.sum(observed + rendered, axis=0))
    assert ys.min() >= y0 and ys.max() < y1 and xs.min() >= x0 and xs.max() < x1
    assert (x1 - x0, y1 - y0) != (200, 150)  # a crop, not the full frame
    zoom = view.zoom
    assert zoom == int(zoom) >= 2 and (y1 - y0) * zoom >= 240
    assert view.panel_size == ((x1 - x0) * zoom, (y1 - y0) * zoom)
    picture = draw_rows(rows, view)
    width, height = view.panel_size
    assert picture.shape == (HEADER_HEIGHT + 2 * height + GAP_PX, 3 * width + 2 * GAP_PX, 3)
    assert picture.dtype == np.uint8
    np.testing.assert_array_equal(picture, draw_rows(rows))  # the default view is this one
    assert view.describe() == f"crop x {x0}-{x1 - 1}, y {y0}-{y1 - 1} of 200x150, zoom {zoom:.0f}x"
    # the overlay panel: red where only observed, green where only rendered, yellow where both
    assert tuple(colour_at(picture, view, 0, 2, 41, 51)) == (230, 0, 0)
    assert tuple(colour_at(picture, view, 0, 2, 61, 55)) == (0, 230, 0)
    assert tuple(colour_at(picture, view, 0, 2, 50, 60)) == (230, 230, 0)
    assert tuple(colour_at(picture, view, 1, 2, 90, 130)) == (0, 230, 0)


def test_render_view_has_a_fixed_size_for_any_crop():
    shape = (120, 160)
    small = frame((50, 60, 70, 80, 600.0), shape=shape)
    large = frame((5, 115, 10, 60, 600.0), shape=shape)
    views = [drawing.frame_view(depth, depth) for depth in (small, large, np.zeros(shape, np.float32))]
    assert {v.panel_size for v in views} == {(320, 240)}
    assert views[0].box != (0, 0, 160, 120) and views[2].box == (0, 0, 160, 120)
    assert {drawing.draw_frame(d, d, "frame 3").shape for d in (small, large)} == {(HEADER_HEIGHT + 240, 964, 3)}


def test_colour_bar_runs_through_the_colormap_from_near_to_far():
    bar = depth_colour_bar(500.0, 900.0, 200, 10)
    assert bar.shape == (10, 200, 3) and (bar == bar[:1]).all()
    index = turbo_index(bar[0])
    assert (index >= 0).all() and index[0] == 255 and index[-1] == 40 and (np.diff(index) <= 0).all()


def test_header_has_titles_colour_bar_and_legend():
    depth = frame((5, 25, 10, 30, 650.0))
    view = make_view([depth])
    header = draw_header(view)
    picture = draw_rows([(depth, depth, "frame 0")], view)
    np.testing.assert_array_equal(picture[:HEADER_HEIGHT], header)
    assert header.shape == (HEADER_HEIGHT, 3 * view.panel_size[0] + 2 * GAP_PX, 3)
    # the colour bar: the header row with the longest run of colormap colours, near (255) to far (40)
    runs = []
    for y in range(HEADER_HEIGHT):
        index = turbo_index(header[y])
        inside = np.flatnonzero(index >= 0)
        if inside.size:
            runs.append((inside.size, y, index[inside]))
    length, _, index = max(runs, key=lambda run: run[0])
    assert length >= view.panel_size[0]  # spans most of the two depth columns
    assert index[0] == 255 and index[-1] == 40 and (np.diff(index) <= 0).all()
    # the legend's swatches and white title text
    for colour, _ in drawing.OVERLAY_LEGEND:
        assert (header == colour).all(axis=-1).sum() >= 100
    assert (header == 255).all(axis=-1)[:36].sum() > 50


def test_no_hand_at_all_draws_the_full_frame():
    empty = np.zeros((30, 40), np.float32)
    view = make_view([empty, empty])
    assert view.box == (0, 0, 40, 30) and view.describe().startswith("full frame 40x30")
    assert (view.near_mm, view.far_mm) == drawing.NO_HAND_RANGE_MM
    picture = draw_rows([(empty, empty, "frame 0"), (empty, empty, "frame 1")])
    width, height = view.panel_size
    assert (width, height) == (40 * 8, 30 * 8)
    assert picture.shape == (HEADER_HEIGHT + 2 * height + GAP_PX, 3 * width + 2 * GAP_PX, 3)
    observed = picture[HEADER_HEIGHT + 30:HEADER_HEIGHT + height, :width]
    said = np.all(observed == drawing.NO_HAND_COLOUR, axis=-1)
    assert said.any() and (observed[~said].max(axis=-1) < 255).all()  # "no hand seen" on black, nothing else
    hand = frame((10, 20, 10, 30, 600.0))
    seen = draw_rows([(hand, hand, "frame 0")])
    assert not np.all(seen == drawing.NO_HAND_COLOUR, axis=-1).any()


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="at least one row"):
        draw_rows([])
    with pytest.raises(ValueError, match="differ in shape"):
        make_view([np.zeros((3, 4)), np.zeros((4, 3))])
    with pytest.raises(ValueError, match="near < far"):
        make_view([np.zeros((3, 4))], (600.0, 500.0))
    with pytest.raises(ValueError, match="the view is for"):
        zoom_to_view(np.zeros((3, 4)), make_view([np.zeros((5, 5))]))


def test_side_by_side_is_observed_depth_with_contour_then_estimate_then_overlay():
    observed = frame((5, 10, 5, 10, 500.0))
    rendered = frame((8, 14, 7, 15, 600.0))
    picture = side_by_side(observed, rendered)
    assert picture.shape == (30, 120, 3) and picture.dtype == np.uint8
    first, estimate, overlay = picture[:, :40], picture[:, 40:80], picture[:, 80:]
    # one depth range for both depth panels: the near (500) and far (600) ends of what the two frames hold
    np.testing.assert_array_equal(estimate, colorize_depth(rendered, 500.0, 600.0))
    np.testing.assert_array_equal(overlay, drawing.silhouette_overlay(observed, rendered))
    # the observed panel: its depth, with the estimate's silhouette outline (its border pixels) as a white line
    # at least 2 px wide with a dark rim, and untouched farther than the rim from it
    hand = rendered > 0
    inside = hand & np.roll(hand, 1, 0) & np.roll(hand, -1, 0) & np.roll(hand, 1, 1) & np.roll(hand, -1, 1)
    outline = hand & ~inside
    assert (first[outline] == 255).all()
    white, black = (first == 255).all(axis=2), (first == 0).all(axis=2)
    assert white.sum() >= 2 * outline.sum() and black.sum() >= outline.sum()
    reach = drawing.contour_width_px(30) // 2 + 2
    near_line = cv2.dilate(outline.astype(np.uint8), np.ones((2 * reach + 1, 2 * reach + 1), np.uint8)) > 0
    np.testing.assert_array_equal(first[~near_line], colorize_depth(observed, 500.0, 600.0)[~near_line])
    assert tuple(first[6, 6]) == tuple(TURBO[255]) and tuple(estimate[11, 11]) == tuple(TURBO[40])  # near, far
    # a label goes on each panel, top left; below it the panels are unchanged
    labelled = side_by_side(observed, rendered, "frame 0")
    assert labelled.shape == picture.shape
    for k in range(3):
        assert not np.array_equal(labelled[:12, 40 * k:40 * k + 20], picture[:12, 40 * k:40 * k + 20]), k
    np.testing.assert_array_equal(labelled[16:], picture[16:])


def test_env_render_draws_the_header_layout():
    pytest.importorskip("numba", reason="the [raycast] extra (numba) is part of [dev]")
    from helpers import SMALL

    import hand_fit_env  # noqa: F401  (registers HandFit-v0)

    env = gym.make("HandFit-v0", backend="raycast", camera=SMALL, render_mode="rgb_array")
    try:
        env.reset(seed=0)
        image = env.render()
        assert image.dtype == np.uint8 and image.ndim == 3 and image.shape[2] == 3
        assert image.shape[0] > SMALL.height and image.shape[1] > 3 * SMALL.width  # bigger than before
        assert image.shape == (HEADER_HEIGHT + 240, 3 * 320 + 2 * GAP_PX, 3)
        header = image[:HEADER_HEIGHT]
        assert (turbo_index(header.reshape(-1, 3)) >= 0).sum() > 1000  # the colour bar
        overlay = image[HEADER_HEIGHT:, 2 * (320 + GAP_PX):]
        assert ((overlay[..., 0] == 230) & (overlay[..., 1] == 230)).sum() > 1000  # estimate == truth: yellow
        env.step(env.unwrapped.model.rest_pose)
        assert env.render().shape == image.shape  # one size whatever the crop
    finally:
        env.close()
