"""The ray-casting backend (:mod:`hand_fit_env.render.raycast`): agreement with MuJoCo's EGL renderer, exactness.

References. The hand is compared with EGL at MuJoCo's default meshes (28 slices x 16 stacks), as the
benchmark renders it. EGL's meshes are inscribed in the exact primitives, so EGL draws a little less:
on the bundled hand, whose area is mostly the (exact) palm box, that costs well under 1 % of a
silhouette, but a lone sphere loses about 1 % of its disc (a 28-gon has 0.992 of a circle's area)
and a surface seen at a grazing angle (a long capsule along the optical axis) differs in depth by
more than 0.5 mm at the 95th percentile. Where a test is about the ray caster's geometry (single
primitives, a moved camera, the near plane, geometry behind the camera), EGL is therefore drawn with
meshes fine enough (``FINE``) that their facets are far below a pixel; the default meshes are then
checked only for what an inscribed mesh must satisfy (EGL draws no pixel the exact primitive does
not cover).

Test models are tiny MJCF files in ``tmp_path``: every geom sits on its own body with a slide
joint along x, so a pose "shows" some geoms by leaving them at 0 and moves the others 1 m aside,
out of the image.
"""

from __future__ import annotations

import ast
import json
import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import gymnasium as gym
import mujoco
import numpy as np
import pytest

pytest.importorskip("numba", reason="the [raycast] extra (numba) is part of [dev]")

from helpers import SMALL  # noqa: E402

import hand_fit_env  # noqa: E402, F401  (registers HandFit-v0)
import hand_fit_env.render.raycast_kernels as kernels  # noqa: E402
from hand_fit_env import Camera, FrameEvaluator, HandModel, RegionOfInterest  # noqa: E402
from hand_fit_env.objective import pixel_sums, unknown_pixels  # noqa: E402
from hand_fit_env.render import EGLDepthRenderer, RendererError, make_renderer  # noqa: E402
from hand_fit_env.render.raycast import _SUPPORTED, RaycastDepthRenderer, max_threads  # noqa: E402
from hand_fit_env.sequences import SyntheticSequence  # noqa: E402

PACKAGE_ROOT = Path(hand_fit_env.__file__).resolve().parents[1]  # subprocesses import this same hand_fit_env
MEDIUM = Camera().scaled(0.5)  # 320 x 240
FINE = (200, 100)  # EGL tessellation whose facets lie far below a pixel: the exact primitives, nearly
AWAY_MM = 1000.0  # a slide offset that moves a test geom out of every image used here
SUM_FIELDS = ("depth_residual", "union", "observed", "rendered", "missed", "extra")
CURL = {f"{finger}_{joint}": angle for finger in ("index", "middle", "ring", "little")
        for joint, angle in (("mcp_flex", 80.0), ("pip_flex", 95.0), ("dip_flex", 60.0))}


# --------------------------------------------------------------------------------------------- helpers
def silhouette_iou(a: np.ndarray, b: np.ndarray) -> float:
    """IoU of the silhouettes of two ``(H, W)`` depth images; 1.0 when both are empty."""
    either = (a > 0) | (b > 0)
    return float(((a > 0) & (b > 0)).sum() / either.sum()) if either.any() else 1.0


def depth_p95(a: np.ndarray, b: np.ndarray) -> float:
    """95th percentile of ``|a - b|`` (mm) where both images see something; 0.0 where they share no pixel."""
    both = (a > 0) & (b > 0)
    return float(np.percentile(np.abs(a.astype(np.float64) - b)[both], 95)) if both.any() else 0.0


def assert_agrees(traced: np.ndarray, reference: np.ndarray, min_iou: float = 0.99, max_p95: float = 0.5) -> None:
    """Each image of ``traced`` ``(N, H, W)`` agrees with ``reference``: silhouette IoU and depth p95 (mm)."""
    for k, (a, b) in enumerate(zip(traced, reference, strict=True)):
        assert (a > 0).any() and (b > 0).any(), f"image {k}: nothing drawn ({(a > 0).sum()} vs {(b > 0).sum()} px)"
        iou, p95 = silhouette_iou(a, b), depth_p95(a, b)
        assert iou >= min_iou, f"image {k}: silhouette IoU {iou:.4f} < {min_iou}"
        assert p95 <= max_p95, f"image {k}: depth p95 {p95:.3f} mm > {max_p95} mm"


def ranks(x: np.ndarray) -> np.ndarray:
    """Ranks of ``x`` from 0, ties getting their average rank (as Spearman's coefficient wants)."""
    order = np.argsort(x, kind="stable")
    r = np.empty(len(x))
    r[order] = np.arange(len(x))
    _, inverse, counts = np.unique(x, return_inverse=True, return_counts=True)
    return (np.bincount(inverse, weights=r) / counts)[inverse]


def spearman(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.corrcoef(ranks(a), ranks(b))[0, 1])


def special_poses(hand: HandModel, base: np.ndarray, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Hard cases around ``base``, each jittered (1.5 mm / 1.5 degrees) off the axis-aligned configurations
    in which a whole row of pixel centres lies on a capsule's silhouette (see
    :func:`test_axis_aligned_hand_differs_only_by_the_inscribed_meshes`)."""
    cases = {
        "base": {},
        "near": {"global_tz": 300.0},
        "far": {"global_tz": 1100.0},
        "cut_right": {"global_tx": 290.0},
        "cut_top_left": {"global_tx": -150.0, "global_ty": -215.0},
        "outside": {"global_tx": 300.0, "global_ty": 250.0, "global_tz": 250.0},
        "curled": CURL,
        "curled_tilted": {**CURL, "global_rx": 25.0},
        "edge_on": {"global_ry": 85.0},
        "curled_edge_on": {**CURL, "global_ry": 80.0, "global_rz": 30.0},
    }
    poses = {}
    for name, values in cases.items():
        pose = base + rng.normal(0.0, 1.5, hand.dim)
        for dof, value in values.items():
            pose[hand.index(dof)] = value
        poses[name] = np.clip(pose, hand.lower, hand.upper)
    return poses


def scattered(hand: HandModel, around: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` poses around ``around``: normal noise of 5 mm (translations) and 3 degrees (angles)."""
    sigma = np.full(hand.dim, 3.0)
    sigma[hand.translation_dofs] = 5.0
    return np.clip(around + rng.normal(0.0, 1.0, (n, hand.dim)) * sigma, hand.lower, hand.upper)


DEFAULT_CAMERA = '<camera name="depth" pos="0 0 0" xyaxes="1 0 0 0 -1 0"/>'  # OpenCV axes = world axes


def write_model(folder: Path, name: str, geoms: list[str], *, camera: str = DEFAULT_CAMERA, world: str = "",
                assets: str = "") -> HandModel:
    """A test model: ``geoms[k]`` (one or more ``<geom>`` elements) on body ``b{k}`` with a slide ``s{k}`` along
    x; near plane 50 mm (``znear`` 0.05 x ``extent`` 1, as the bundled hand), far plane 5 m."""
    bodies = "\n".join(f'<body name="b{k}"><joint name="s{k}" type="slide" axis="1 0 0" range="-1 1"/>{g}</body>'
                       for k, g in enumerate(geoms))
    xml = f"""<mujoco model="{name}">
  <statistic extent="1" center="0 0 0.4"/>
  <visual><map znear="0.05" zfar="5"/></visual>
  <asset>{assets}</asset>
  <worldbody>
    {camera}
    {world}
    {bodies}
  </worldbody>
</mujoco>"""
    path = folder / f"{name}.xml"
    path.write_text(xml)
    return HandModel(path)


def showing(model: HandModel, *shown: int) -> np.ndarray:
    """The pose of a test model in which the geoms on bodies ``shown`` stay and all others move away."""
    pose = np.full(model.dim, AWAY_MM)
    pose[list(shown)] = 0.0
    return pose


def render_both(model: HandModel, camera: Camera, poses: np.ndarray, tessellation=FINE):
    """``(raycast, EGL)`` depth of ``poses`` ``(N, D)``."""
    with RaycastDepthRenderer(model, camera) as traced, EGLDepthRenderer(
            model, camera, buffer_size=(camera.width, camera.height), tessellation=tessellation) as gl:
        return traced.render(poses), gl.render(poses)


def run_script(script: str, *args: str, extra_env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    env = {**os.environ, "MUJOCO_GL": "egl", **(extra_env or {})}
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(PACKAGE_ROOT), os.environ.get("PYTHONPATH")) if p)
    done = subprocess.run([sys.executable, "-c", textwrap.dedent(script), *args], capture_output=True, text=True,
                          timeout=180, cwd=PACKAGE_ROOT, env=env)
    assert done.returncode == 0, f"script failed ({done.returncode}):\n{done.stdout}\n{done.stderr}"
    return done


# -------------------------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def traced(hand):
    with RaycastDepthRenderer(hand, SMALL) as r:
        yield r


@pytest.fixture(scope="module")
def traced_medium(hand):
    with RaycastDepthRenderer(hand, MEDIUM) as r:
        yield r


@pytest.fixture(scope="module")
def renderer_medium(hand):
    with EGLDepthRenderer(hand, MEDIUM) as r:
        yield r


@pytest.fixture(params=["160x120", "320x240"])
def pair(request, traced, renderer, traced_medium, renderer_medium):
    """``(raycast, EGL at MuJoCo's default meshes)`` for the bundled hand at one of the two image sizes."""
    return (traced, renderer) if request.param == "160x120" else (traced_medium, renderer_medium)


@pytest.fixture(scope="module")
def frame_pose(hand):
    return SyntheticSequence.paper(hand).ground_truth[60]


@pytest.fixture(scope="module")
def hand_batch(hand):
    """The hard cases around the rest pose, then four noisy rest poses; ``names`` index the hard cases."""
    rng = np.random.default_rng(2024)
    special = special_poses(hand, hand.rest_pose, rng)
    noisy = np.clip(hand.rest_pose + rng.normal(0.0, 4.0, (4, hand.dim)), hand.lower, hand.upper)
    return list(special), np.vstack([*special.values(), noisy])


# ----------------------------------------------------------------------- 1. the hand against EGL
def test_hand_depth_agrees_with_egl(pair, hand_batch):
    traced, gl = pair
    names, batch = hand_batch
    a, b = traced.render(batch), gl.render(batch)
    assert a.shape == b.shape == (len(batch), *traced.camera.shape) and a.dtype == np.float32
    outside = names.index("outside")
    assert not (a[outside] > 0).any() and not (b[outside] > 0).any()  # wholly outside: both empty
    visible = [k for k in range(len(batch)) if k != outside]
    assert_agrees(a[visible], b[visible], min_iou=0.99, max_p95=0.5)
    cut = names.index("cut_right")
    assert (a[cut][:, -1] > 0).any() and (b[cut][:, -1] > 0).any()  # really cut by the image border
    # EGL's meshes are inscribed in the exact primitives: EGL draws (almost) no pixel the ray caster does not
    egl_only = ((b > 0) & ~(a > 0)).sum(axis=(1, 2))
    assert egl_only.max() <= 1, egl_only


def test_axis_aligned_hand_differs_only_by_the_inscribed_meshes(hand, traced, renderer):
    """Unjittered axis-aligned poses at 160 x 120: a row or column of pixel centres can lie within 0.06 mm
    of a capsule's silhouette (EGL's 28-gon is inside it), so EGL misses a whole line of pixels there
    (IoU 0.976 for this curled, tilted hand); with fine meshes the two agree."""
    rest, near, tilted = (hand.rest_pose.copy() for _ in range(3))
    near[hand.index("global_tz")] = 300.0
    for dof, value in {**CURL, "global_rx": 25.0}.items():
        tilted[hand.index(dof)] = value
    batch = np.stack([rest, near, tilted])
    a, b = traced.render(batch), renderer.render(batch)
    for k in range(len(batch)):
        assert silhouette_iou(a[k], b[k]) >= 0.97
        assert not ((b[k] > 0) & ~(a[k] > 0)).any()  # every difference is a pixel only the exact primitive covers
    with EGLDepthRenderer(hand, SMALL, buffer_size=(160, 120), tessellation=FINE) as fine:
        assert_agrees(a, fine.render(batch), min_iou=0.99, max_p95=0.5)


def test_matching_errors_agree_with_egl(hand, pair, frame_pose):
    """Scattered hypotheses around a paper-synthetic ground truth, scored against EGL's rendering of it."""
    traced, gl = pair
    rng = np.random.default_rng(77)
    reference = FrameEvaluator(gl, roi_margin_px=None)
    observed = reference.draw_observation(frame_pose)
    hypotheses = np.vstack([scattered(hand, frame_pose, 48, rng), *special_poses(hand, frame_pose, rng).values()])
    reference.set_frame(observed, None)
    fused = FrameEvaluator(traced)
    assert fused.fused
    fused.set_frame(observed, None)
    e, r = reference.terms(hypotheses), fused.terms(hypotheses)
    assert np.all(np.abs(r.E - e.E) <= 0.02 * e.E + 0.05), np.max(np.abs(r.E - e.E) - 0.02 * e.E - 0.05)
    assert np.argmin(r.E) == np.argmin(e.E)  # the jittered truth ("base")
    assert spearman(r.E, e.E) >= 0.99
    assert np.argmin(r.E[:48]) == np.argmin(e.E[:48])  # among the scattered ones alone (E gap 1.0-1.2 here)
    assert spearman(r.E[:48], e.E[:48]) >= 0.99
    # the ground truth itself: 0 for EGL (its own rendering); for the ray caster the meshes' floor, about
    # 0.1 mm of depth and a pixel or two of silhouette (the 0.05 above is not meant for it)
    e0, r0 = reference.terms(frame_pose[None]), fused.terms(frame_pose[None])
    assert e0.E[0] == 0.0
    assert 0.0 < r0.E[0] <= 0.25 and r0.Es[0] <= 0.01


# ------------------------------------------------------- 2. a raycast synthetic frame's ground truth
@pytest.mark.slow
def test_ground_truth_of_a_raycast_frame_scores_exactly_zero(hand):
    env = gym.make("HandFit-v0", backend="raycast", camera=SMALL)
    try:
        _, info = env.reset(seed=0)
        truth = info["initial_pose"]
        rng = np.random.default_rng(5)
        at = [0, 5, 11, 19]
        for frame, pose in ((0, truth), (1, env.unwrapped.sequence.ground_truth[1])):
            batch = scattered(hand, pose, 20, rng)
            batch[at] = pose
            terms = env.unwrapped.evaluate_terms(batch)
            assert np.all(terms.Ed[at] == 0.0) and np.all(terms.Es[at] == 0.0), (frame, terms.Ed[at], terms.Es[at])
            others = np.setdiff1d(np.arange(len(batch)), at)
            assert np.all(terms.Ed[others] > 0.0)
            if frame == 0:
                _, _, _, _, step_info = env.step(truth)
                assert step_info["Ed"] == 0.0 and step_info["Es"] == 0.0
                assert env.unwrapped.frame_index == 1
    finally:
        env.close()


# ------------------------------------------------------------- 3. fused sums = sums of the images
@pytest.mark.parametrize("size", ["160x120", "320x240"])
def test_pixel_sums_equal_the_sums_of_rendered_images(hand, traced, traced_medium, frame_pose, size):
    r = traced if size == "160x120" else traced_medium
    rng = np.random.default_rng(31)
    shifted = frame_pose.copy()
    shifted[hand.index("global_tx")] += 40.0
    observed = r.render(shifted)[0]
    observed[rng.random(observed.shape) < 0.1] = 0.0  # holes inside the hand
    speckle = rng.random(observed.shape) < 0.01
    observed[speckle] = rng.uniform(300.0, 1500.0, speckle.sum())  # observed pixels no hypothesis draws
    special = special_poses(hand, frame_pose, rng)
    batch = np.vstack([frame_pose, scattered(hand, frame_pose, 20, rng), *special.values()])
    rows = np.flatnonzero((observed > 0).any(axis=1))
    one_sided = (observed > 0) & (np.arange(observed.shape[0])[:, None] > np.percentile(rows, 70))  # a strip
    for clamp, rim, strip in ((40.0, 0, None), (17.5, 0, None), (40.0, 2, None), (40.0, 0, one_sided),
                              (17.5, 2, one_sided)):
        unknown = unknown_pixels(observed, rim)
        fused = r.pixel_sums(batch, r.observe(observed, clamp, unknown, strip))
        images = pixel_sums(observed, r.render(batch), clamp, unknown, strip)
        for name in SUM_FIELDS[1:]:
            np.testing.assert_array_equal(getattr(fused, name), getattr(images, name), err_msg=name)
        # the fused rows' residuals are summed in float32 lanes of at most W / 8 pixels each, then in float64:
        # at most (W / 8) float32 epsilons (2**-24) of the sum apart
        np.testing.assert_allclose(fused.depth_residual, images.depth_residual, rtol=observed.shape[1] / 8 * 2**-24,
                                   atol=0)
        assert (images.extra > 0).any() and (images.missed > 0).any() and (images.rendered == 0).any()
    paper = pixel_sums(observed, r.render(batch), 40.0)
    assert np.all(fused.rendered <= paper.rendered) and np.any(fused.rendered < paper.rendered)
    with pytest.raises(ValueError, match="only no-data pixels"):
        r.observe(observed, 40.0, observed > 0)
    with pytest.raises(ValueError, match="only observed hand pixels can be one-sided"):
        r.observe(observed, 40.0, None, observed == 0)


def test_observe_prefix_sums_are_numpys_cumulative_sums(traced_medium, frame_pose):
    """observe()'s one-pass kernel adds the same float64 values in the same order as np.cumsum would."""
    r = traced_medium
    observed = r.render(frame_pose)[0]
    rng = np.random.default_rng(5)
    observed[rng.random(observed.shape) < 0.05] = 0.0
    speckle = rng.random(observed.shape) < 0.01
    observed[speckle] = rng.uniform(300.0, 1500.0, speckle.sum())
    unknown = unknown_pixels(observed, 2)
    frame = r.observe(observed, 17.5, unknown)
    depth = np.where(unknown, np.float32(-1), observed)
    missed = np.minimum(np.maximum(depth, 0), np.float32(17.5)).astype(np.float64)
    row_prefix = np.zeros((depth.shape[0], depth.shape[1] + 1))
    np.cumsum(missed, axis=1, out=row_prefix[:, 1:])
    np.testing.assert_array_equal(frame.row_prefix, row_prefix)
    np.testing.assert_array_equal(frame.rows_prefix, np.concatenate([[0.0], np.cumsum(row_prefix[:, -1])]))
    assert frame.pixels == np.count_nonzero(observed > 0) and unknown.any()


# ------------------------------------------------------------------------------ 4. determinism
def test_one_and_two_threads_give_identical_results(hand, frame_pose):
    if max_threads() < 2:
        pytest.skip("numba may use one thread only here (NUMBA_NUM_THREADS)")
    rng = np.random.default_rng(8)
    batch = np.vstack([scattered(hand, frame_pose, 15, rng), *special_poses(hand, frame_pose, rng).values()])
    with RaycastDepthRenderer(hand, SMALL, threads=1) as one, RaycastDepthRenderer(hand, SMALL, threads=2) as two:
        assert (one.threads, two.threads) == (1, 2)
        images = one.render(batch)
        np.testing.assert_array_equal(two.render(batch), images)
        observed = images[0]
        a, b = one.pixel_sums(batch, one.observe(observed, 40.0)), two.pixel_sums(batch, two.observe(observed, 40.0))
        for name in SUM_FIELDS:
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
        np.testing.assert_array_equal(one.render(batch), images)  # and run to run


def test_the_work_counters_count_each_hypothesis_and_at_least_every_drawn_pixel(hand, frame_pose):
    """Ray tests: at least one per drawn pixel (a pixel is drawn only by a ray test that hit), at most the sum of
    the geoms' pixel boxes' areas padded to whole SIMD vectors; pixels summed: at least the drawn ones; both the
    same in one and two threads."""
    rng = np.random.default_rng(3)
    batch = scattered(hand, frame_pose, 12, rng)
    counts = []
    for threads in (1, 2):
        with RaycastDepthRenderer(hand, SMALL, threads=threads) as renderer:
            assert renderer.work_counts() == {"hypotheses": 0, "ray_tests": 0, "pixels_summed": 0}
            images = renderer.render(batch)
            rendered = renderer.work_counts()
            renderer.pixel_sums(batch, renderer.observe(images[0], 40.0))
            counts.append((rendered, renderer.work_counts()))
            boxes = np.zeros(len(batch), dtype=np.int64)
            geoms = np.empty((1, len(renderer.scene.geom_ids), kernels.GEOM_FLOATS))
            bodies = np.empty((1, len(renderer.scene.arrays.body_parent), kernels.BODY_FLOATS))
            for i, qpos in enumerate(hand.pose_to_qpos(batch)):
                kernels.kinematics_serial(qpos[None, :], renderer.scene.arrays, renderer._view, bodies, geoms)
                pixel_boxes = np.zeros((geoms.shape[1], kernels.BOX_INTS), dtype=np.int64)
                kernels._pixel_boxes(geoms[0], renderer.scene.arrays, renderer._view, renderer._full, pixel_boxes)
                heights = np.maximum(pixel_boxes[:, 1] - pixel_boxes[:, 0], 0)
                widths = np.maximum(pixel_boxes[:, 3] - pixel_boxes[:, 2], 0)
                simd = kernels.SIMD_WIDTH
                padded = (widths + simd - 1) // simd * simd + simd
                boxes[i] = int(np.sum(heights * padded))
        assert rendered["hypotheses"] == len(batch) and counts[-1][1]["hypotheses"] == 2 * len(batch)
        drawn = int(np.count_nonzero(images > 0))
        assert drawn <= rendered["ray_tests"] <= int(boxes.sum())
        summed = counts[-1][1]["pixels_summed"]
        assert drawn <= summed <= rendered["ray_tests"] and counts[-1][1]["ray_tests"] == 2 * rendered["ray_tests"]
    assert counts[0] == counts[1]


def test_a_hypothesis_owes_nothing_to_those_traced_before_it(hand, frame_pose):
    """The z-buffer is reset by whoever reads it: each pose, scored or rendered alone in a fresh renderer,
    equals the same pose after a batch of others, through either path, and after a region's render."""
    rng = np.random.default_rng(11)
    batch = np.vstack([scattered(hand, frame_pose, 6, rng), *special_poses(hand, frame_pose, rng).values()])
    with RaycastDepthRenderer(hand, SMALL, threads=1) as used:
        observed = used.render(batch[:1])[0]
        frame = used.observe(observed, 40.0)
        used.render(batch[::-1], RegionOfInterest(50, 30, 90, 90))  # the SIMD padding reaches past a region
        after_render = used.pixel_sums(batch, frame)
        used.pixel_sums(batch[::-1], frame)
        images_after_sums = used.render(batch)
    for i, pose in enumerate(batch):
        with RaycastDepthRenderer(hand, SMALL, threads=1) as fresh:
            alone = fresh.pixel_sums(pose[None], fresh.observe(observed, 40.0))
            np.testing.assert_array_equal(fresh.render(pose[None])[0], images_after_sums[i], err_msg=f"pose {i}")
        for name in SUM_FIELDS:
            np.testing.assert_array_equal(getattr(alone, name)[0], getattr(after_render, name)[i],
                                          err_msg=f"{name}, pose {i}")


def test_a_failing_part_of_a_batch_is_raised_after_every_part_finished(hand):
    """The renderer's threads score parts of a batch into the caller's arrays: an error in one part is raised
    only once the other parts are done (else a part could still write into the next call's buffers), and a
    batch is scored by as many threads as it has hypotheses (at most the renderer's), each with a scratch row
    of its own and all taking hypotheses from one counter."""
    from hand_fit_env.render.workers import PartWorkers

    finished = []

    def fail():
        raise ValueError("this part failed")

    def slow():
        time.sleep(0.3)
        finished.append(True)

    workers = PartWorkers(2, "test")
    threads = list(workers._threads)
    try:
        # the first part fails at once, the second and the calling thread's take long: all finish first
        with pytest.raises(ValueError, match="this part failed"):
            workers.run(slow, [(fail, ()), (slow, ())])
        assert finished == [True, True]
        with pytest.raises(KeyError):  # the calling thread's own error comes first
            workers.run(lambda: {}["missing"], [(fail, ())])
        workers.run(slow, [(slow, ())])  # and they go on working after a failure
        assert finished == [True] * 4
        with pytest.raises(ValueError, match="3 parts for 2 threads"):
            workers.run(slow, [(slow, ())] * 3)
    finally:
        workers.close()
    assert len(threads) == 2 and not any(thread.is_alive() for thread in threads)
    if max_threads() < 2:
        pytest.skip("numba may use one thread only here (NUMBA_NUM_THREADS)")
    with RaycastDepthRenderer(hand, SMALL, threads=2) as r:
        for batch, threads in ((7, 2), (1, 1)):
            calls = []
            r._run(lambda rows, taken, calls=calls: calls.append((rows.zbufs.shape[0], rows.zbufs.ctypes.data, taken)),
                   batch)
            assert len(calls) == threads and all(rows == 1 for rows, _, _ in calls)
            assert len({address for _, address, _ in calls}) == threads  # a scratch row each
            assert all(taken is calls[0][2] for _, _, taken in calls) and calls[0][2].tolist() == [0]


@pytest.mark.slow
def test_another_process_gives_identical_results(hand, traced, frame_pose, tmp_path):
    rng = np.random.default_rng(9)
    batch = np.vstack([scattered(hand, frame_pose, 12, rng), *special_poses(hand, frame_pose, rng).values()])
    observed = traced.render(frame_pose)[0]
    np.save(tmp_path / "poses.npy", batch)
    np.save(tmp_path / "observed.npy", observed)
    run_script("""
        import sys
        from pathlib import Path
        import numpy as np
        from hand_fit_env import Camera, HandModel
        from hand_fit_env.render.raycast import RaycastDepthRenderer
        folder = Path(sys.argv[1])
        poses, observed = np.load(folder / "poses.npy"), np.load(folder / "observed.npy")
        with RaycastDepthRenderer(HandModel(), Camera().scaled(0.25)) as r:
            np.save(folder / "images.npy", r.render(poses))
            sums = r.pixel_sums(poses, r.observe(observed, 40.0))
            np.save(folder / "sums.npy", np.stack([getattr(sums, name) for name in sys.argv[2:]]))
        """, str(tmp_path), *SUM_FIELDS)
    np.testing.assert_array_equal(np.load(tmp_path / "images.npy"), traced.render(batch))
    sums = traced.pixel_sums(batch, traced.observe(observed, 40.0))
    np.testing.assert_array_equal(np.load(tmp_path / "sums.npy"), np.stack([getattr(sums, n) for n in SUM_FIELDS]))


# ----------------------------------------------------------------------------------- 5. regions
def test_a_region_is_the_full_images_pixels_there(hand, traced, hand_batch):
    _, batch = hand_batch
    full = traced.render(batch)
    w, h = SMALL.width, SMALL.height
    for region in (RegionOfInterest(50, 20, 110, 90), RegionOfInterest(0, 0, w, h), RegionOfInterest(0, 0, 1, 1),
                   RegionOfInterest(w - 37, h - 20, w, h), RegionOfInterest(63, 0, 64, h),
                   RegionOfInterest(0, 41, w, 42)):
        np.testing.assert_array_equal(traced.render(batch, region), full[:, region.slices[0], region.slices[1]],
                                      err_msg=str(region))
    with pytest.raises(ValueError, match="outside"):
        traced.render(batch, RegionOfInterest(0, 0, w + 1, h))


# ---------------------------------------------------------------------------- 6. forward kinematics
def check_kinematics(model: HandModel, r: RaycastDepthRenderer, poses: np.ndarray) -> None:
    bodies, geoms = r.kinematics(poses)
    m = model.mj_model
    ids = r.scene.geom_ids
    assert bodies.shape == (len(poses), m.nbody, kernels.BODY_FLOATS)
    assert geoms.shape == (len(poses), len(ids), kernels.GEOM_FLOATS)
    xpos, xquat, xmat = (slice(k, k + n) for k, n in ((kernels.BODY_XPOS, 3), (kernels.BODY_XQUAT, 4),
                                                      (kernels.BODY_XMAT, 9)))
    centre, rotation = (slice(k, k + n) for k, n in ((kernels.GEOM_CENTRE, 3), (kernels.GEOM_ROT, 9)))
    data = mujoco.MjData(m)
    cam = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, "depth")
    flip = np.diag([1.0, -1.0, -1.0])  # MuJoCo's camera (y up, looking along -z) -> OpenCV's
    for k, qpos in enumerate(model.pose_to_qpos(poses)):
        data.qpos[:] = qpos
        mujoco.mj_kinematics(m, data)
        mujoco.mj_camlight(m, data)
        np.testing.assert_allclose(bodies[k, :, xpos], data.xpos, rtol=0, atol=1e-9)  # m
        np.testing.assert_allclose(bodies[k, :, xmat], data.xmat, rtol=0, atol=1e-9)
        sign = np.where(np.sum(bodies[k, :, xquat] * data.xquat, axis=1) < 0, -1.0, 1.0)
        np.testing.assert_allclose(bodies[k, :, xquat] * sign[:, None], data.xquat, rtol=0, atol=1e-9)
        to_camera = flip @ data.cam_xmat[cam].reshape(3, 3).T  # rows: the OpenCV axes in the world
        centres = 1000.0 * (data.geom_xpos[ids] - data.cam_xpos[cam]) @ to_camera.T
        np.testing.assert_allclose(geoms[k, :, centre], centres, rtol=0, atol=1e-6)  # mm
        rotations = to_camera @ data.geom_xmat[ids].reshape(-1, 3, 3)
        np.testing.assert_allclose(geoms[k, :, rotation], rotations.reshape(-1, 9), rtol=0, atol=1e-9)


def test_forward_kinematics_agree_with_mujoco(hand, traced):
    rng = np.random.default_rng(4)
    poses = rng.uniform(hand.lower, hand.upper, (25, hand.dim))
    check_kinematics(hand, traced, np.vstack([hand.rest_pose, poses]))


# --------------------------------------------------------------------------- 7. what is refused
MESH_ASSET = '<mesh name="tet" vertex="0 0 0  0.02 0 0  0 0.02 0  0 0 0.02"/>'
HFIELD_ASSET = '<hfield name="hf" nrow="3" ncol="3" size="0.1 0.1 0.01 0.01" elevation="0 0 0 0 1 0 0 0 0"/>'
SPHERE = '<geom name="ball" type="sphere" size="0.02" pos="0.013 -0.007 0.3"/>'


@pytest.mark.parametrize("kind, geom, world", [  # planes and height fields must be on the world body
    ("mesh", '<geom name="thing" type="mesh" mesh="tet" pos="0 0 0.3"/>', ""),
    ("plane", "", '<geom name="thing" type="plane" size="1 1 0.1" pos="0 0 0.6"/>'),
    ("hfield", "", '<geom name="thing" type="hfield" hfield="hf" pos="0 0 0.6"/>'),
])
def test_drawn_unsupported_geoms_are_refused(tmp_path, kind, geom, world):
    model = write_model(tmp_path, kind, [SPHERE + geom], world=world, assets=MESH_ASSET + HFIELD_ASSET)
    with pytest.raises(ValueError, match=f"geom 'thing' is a {kind}") as info:
        RaycastDepthRenderer(model, SMALL)
    assert "backend='egl'" in str(info.value)
    with pytest.raises(ValueError, match="backend='egl'"):
        make_renderer(model, SMALL, "raycast")


def test_undrawn_mesh_and_plane_are_accepted(tmp_path):
    world = '<geom name="floor" type="plane" size="1 1 0.1" pos="0 0 0.6" rgba="1 1 1 0"/>' \
            '<geom name="ground" type="hfield" hfield="hf" pos="0 0 0.5" group="4"/>'
    mesh = '<geom name="thing" type="mesh" mesh="tet" pos="0.01 0 0.3" group="3"/>'
    model = write_model(tmp_path, "hidden", [SPHERE, mesh], world=world, assets=MESH_ASSET + HFIELD_ASSET)
    plain = write_model(tmp_path, "plain", [SPHERE])
    pose = np.zeros(model.dim)
    with RaycastDepthRenderer(model, SMALL) as r, RaycastDepthRenderer(plain, SMALL) as p:
        assert [model.mj_model.geom(g).name for g in r.scene.geom_ids] == ["ball"]
        image = r.render(pose)
        np.testing.assert_array_equal(image, p.render(np.zeros(1)))  # as if they were not there
    _, gl = render_both(model, SMALL, pose[None])
    assert_agrees(image, gl)


def test_moving_cameras_are_refused(tmp_path):
    on_body = write_model(tmp_path, "carried", [SPHERE + '<camera name="depth" pos="0 0 0" xyaxes="1 0 0 0 -1 0"/>'],
                          camera="")
    with pytest.raises(ValueError, match="moves with the model"):
        RaycastDepthRenderer(on_body, SMALL)
    tracking = write_model(tmp_path, "tracking", [SPHERE],
                           camera='<camera name="depth" mode="targetbody" target="b0" pos="0 0 0"/>')
    with pytest.raises(ValueError, match="backend='egl'"):
        RaycastDepthRenderer(tracking, SMALL)


# ------------------------------------------------------------- 8. primitives and a moved camera
PRIMITIVES = {  # each on its own body, turned off every axis, in its own part of the image
    "sphere": '<geom name="sphere" type="sphere" size="0.025" pos="-0.06 -0.04 0.36"/>',
    "capsule": '<geom name="capsule" type="capsule" size="0.018 0.04" pos="0.05 -0.035 0.4" euler="30 40 50"/>',
    "ellipsoid": '<geom name="ellipsoid" type="ellipsoid" size="0.02 0.035 0.028" pos="-0.05 0.045 0.38" '
                 'euler="-20 35 70"/>',
    "cylinder": '<geom name="cylinder" type="cylinder" size="0.02 0.03" pos="0.055 0.05 0.42" euler="50 -30 15"/>',
    "box": '<geom name="box" type="box" size="0.03 0.02 0.025" pos="0.003 0.004 0.45" euler="25 -40 60"/>',
}


@pytest.fixture(scope="module")
def primitives(tmp_path_factory):
    """The five primitives, each alone (poses 0-4) and all together (pose 5): ``(model, raycast, EGL fine,
    EGL at MuJoCo's default meshes)`` depth images at 320 x 240."""
    model = write_model(tmp_path_factory.mktemp("primitives"), "primitives", list(PRIMITIVES.values()))
    poses = np.vstack([*(showing(model, k) for k in range(len(PRIMITIVES))), np.zeros(model.dim)])
    a, fine = render_both(model, MEDIUM, poses)
    _, default = render_both(model, MEDIUM, poses, tessellation=None)
    return model, a, fine, default


@pytest.mark.parametrize("k, kind", list(enumerate(PRIMITIVES)))
def test_each_primitive_agrees_with_egl(primitives, k, kind):
    _, a, fine, default = primitives
    assert_agrees(a[k:k + 1], fine[k:k + 1], min_iou=0.99, max_p95=0.5)
    # MuJoCo's default meshes are inscribed: EGL draws nothing outside the exact primitive and loses up to
    # about 1.2 % of its area (a 28-gon has 0.992 of a disc; a box is exact)
    assert not ((default[k] > 0) & ~(a[k] > 0)).any()
    assert silhouette_iou(a[k], default[k]) >= (0.9999 if kind == "box" else 0.98)


def test_primitives_together_agree_with_egl(primitives):
    _, a, fine, _ = primitives
    assert_agrees(a[5:], fine[5:])
    np.testing.assert_array_equal(a[5] > 0, (a[:5] > 0).any(axis=0))  # separate in the image


def camera_to_world(pos: np.ndarray, xyaxes: np.ndarray, point_mm: np.ndarray) -> np.ndarray:
    """A point given in a MuJoCo camera's OpenCV frame (mm) in world coordinates (m), from the MJCF ``pos`` and
    ``xyaxes`` (MuJoCo orthonormalises y against x; the camera looks along -z = -(x cross y))."""
    x = xyaxes[:3] / np.linalg.norm(xyaxes[:3])
    y = xyaxes[3:] - np.dot(xyaxes[3:], x) * x
    y /= np.linalg.norm(y)
    z = np.cross(x, y)
    p = np.asarray(point_mm) / 1000.0
    return pos + p[0] * x - p[1] * y - p[2] * z


def test_a_camera_off_the_origin_agrees_with_egl(tmp_path):
    pos, xyaxes = np.array([0.1, -0.05, 0.02]), np.array([0.96, 0.28, 0.0, -0.1, 0.3, -0.95])
    camera = f'<camera name="depth" pos="{" ".join(map(str, pos))}" xyaxes="{" ".join(map(str, xyaxes))}"/>'
    placed = {"capsule": ((-60, -30, 350), 'size="0.02 0.05" euler="20 0 30"'),
              "box": ((40, -40, 420), 'size="0.04 0.03 0.02" euler="10 50 0"'),
              "sphere": ((70, 50, 380), 'size="0.03"'),
              "ellipsoid": ((-50, 60, 400), 'size="0.02 0.04 0.03" euler="0 30 60"'),
              "cylinder": ((0, 5, 300), 'size="0.025 0.03" euler="45 45 0"')}
    geoms = [f'<geom type="{kind}" pos="{" ".join(f"{v:.9f}" for v in camera_to_world(pos, xyaxes, at))}" {attrs}/>'
             for kind, (at, attrs) in placed.items()]
    model = write_model(tmp_path, "moved_camera", geoms, camera=camera)
    poses = np.vstack([np.zeros(model.dim), *(showing(model, k) for k in range(len(geoms)))])
    a, b = render_both(model, SMALL, poses)
    assert_agrees(a, b)
    with RaycastDepthRenderer(model, SMALL) as r:
        check_kinematics(model, r, poses)
        _, in_camera = r.kinematics(np.zeros(model.dim))
    centre = slice(kernels.GEOM_CENTRE, kernels.GEOM_CENTRE + 3)
    np.testing.assert_allclose(in_camera[0, :, centre], [at for at, _ in placed.values()], atol=1e-4)  # mm


# ---------------------------------------------------------------------- 9. behind the camera
BEHIND = [
    '<geom type="sphere" size="0.02" pos="0.01 0 -0.2"/><geom type="box" size="0.05 0.05 0.02" pos="0.03 0 -0.3"/>',
    '<geom type="sphere" size="0.1" pos="0.01 0.02 0.03"/>',  # the camera inside a sphere: no front face
]
CROSSING = {  # long shapes along the optical axis, from behind the camera to the scene
    "capsule": '<geom type="capsule" size="0.01" fromto="0.03 0.01 -0.2 0.03 0.01 0.5"/>',
    "slanted_capsule": '<geom type="capsule" size="0.01" fromto="0.03 0.01 -0.2 0.05 0.02 0.5"/>',
    "cylinder": '<geom type="cylinder" size="0.012" fromto="-0.03 0.02 -0.3 -0.02 0.015 0.45"/>',
    "box": '<geom type="box" size="0.01 0.015 0.3" pos="0.03 -0.01 0.1" euler="3 2 20"/>',
    "ellipsoid": '<geom type="ellipsoid" size="0.012 0.01 0.35" pos="-0.03 -0.02 0.1" euler="-2 4 10"/>',
}


def test_geometry_behind_the_camera(tmp_path):
    model = write_model(tmp_path, "behind", [*BEHIND, *CROSSING.values()])
    poses = np.stack([showing(model, k) for k in range(model.dim)])
    a, b = render_both(model, SMALL, poses)
    for k in range(len(BEHIND)):
        assert not (a[k] > 0).any() and not (b[k] > 0).any(), k
    crossing = a[len(BEHIND):]
    assert_agrees(crossing, b[len(BEHIND):])
    for image in crossing:  # seen from the near plane to the far end
        assert image[image > 0].min() < 60.0 and image.max() > 300.0


def test_geometry_behind_the_camera_at_default_meshes(tmp_path):
    """With MuJoCo's default meshes the long capsule differs where the exact surface enters just before the
    near plane and the inscribed mesh just after it: EGL alone draws those pixels, at depth 50.0-50.5 mm."""
    model = write_model(tmp_path, "behind_default", [CROSSING["capsule"]])
    a, b = render_both(model, SMALL, np.zeros((1, 1)), tessellation=None)
    assert silhouette_iou(a[0], b[0]) >= 0.99
    egl_only = (b[0] > 0) & ~(a[0] > 0)
    assert np.all(b[0][egl_only] < 51.0)
    assert not ((a[0] > 0) & ~(b[0] > 0)).any()


# ---------------------------------------------------------------------------- 10. the near plane
STRADDLING = {  # centred 60 mm away, their fronts before the 50 mm near plane
    "sphere": '<geom type="sphere" size="0.02" pos="0 0 0.06"/>',
    "capsule": '<geom type="capsule" size="0.015 0.03" pos="0.005 0 0.06" euler="10 70 0"/>',
    "ellipsoid": '<geom type="ellipsoid" size="0.015 0.03 0.02" pos="0.005 0 0.06" euler="10 70 0"/>',
    "cylinder": '<geom type="cylinder" size="0.015 0.03" pos="0.005 0 0.06" euler="10 70 0"/>',
    "box": '<geom type="box" size="0.02 0.02 0.02" pos="0.005 0 0.06" euler="10 20 0"/>',
}
WALL = '<geom type="box" size="0.3 0.3 0.01" pos="0 0 0.15"/>'  # its front at 140 mm fills the image
BEFORE_NEAR = ['<geom type="sphere" size="0.01" pos="0.002 0.001 0.025"/>',
               '<geom type="box" size="0.02 0.02 0.01" pos="0.005 0 0.03" euler="0 20 0"/>']


def test_near_plane_crossings_agree_with_egl(tmp_path):
    model = write_model(tmp_path, "near", [WALL, *STRADDLING.values(), *BEFORE_NEAR])
    wall = 0
    straddling = range(1, 1 + len(STRADDLING))
    before = range(1 + len(STRADDLING), model.dim)
    poses = np.stack([showing(model, wall, k) for k in straddling]
                     + [showing(model, *before)] + [showing(model, wall, *before)])
    a, b = render_both(model, SMALL, poses)
    assert_agrees(a[:len(STRADDLING)], b[:len(STRADDLING)])
    cy, cx = 60, 80  # the pixel centres nearest the optical axis
    for k, kind in enumerate(STRADDLING):
        for image in (a[k], b[k]):
            assert abs(image[cy, cx] - 140.0) < 0.05, kind  # the wall through the geom's front
            assert (image < 139.0).any() and image.min() >= 50.0 - 1e-3, kind  # the geom beyond the near plane
    assert not (a[-2] > 0).any() and not (b[-2] > 0).any()  # wholly before the near plane: nothing
    with RaycastDepthRenderer(model, SMALL) as r:
        np.testing.assert_array_equal(a[-1], r.render(showing(model, wall))[0])  # as if they were not there
    assert np.all(np.abs(b[-1] - 140.0) < 0.05)


# ------------------------------------------------------------------- 11. rays parallel to an axis
@pytest.mark.parametrize("kind, front_mm", [("capsule", 400.0 - 100.0 - 20.0), ("cylinder", 400.0 - 100.0)])
@pytest.mark.parametrize("fromto", ["0 0 0.3 0 0 0.5", "0 0 0.5 0 0 0.3"])
def test_rays_along_the_axis_of_a_capsule_or_cylinder(tmp_path, kind, front_mm, fromto):
    """Centre 400 mm away, half-length 100 mm, radius 20 mm, on the optical axis; the centre pixel's ray is
    exactly parallel to the axis."""
    camera = Camera(fx=200, fy=200, cx=40, cy=30, width=81, height=61)
    model = write_model(tmp_path, kind, [f'<geom type="{kind}" size="0.02" fromto="{fromto}"/>'])
    with RaycastDepthRenderer(model, camera) as r:
        image = r.render(np.zeros((1, 1)))[0]
        sums = r.pixel_sums(np.zeros((1, 1)), r.observe(image, 40.0))
    assert not np.isnan(image).any()
    assert abs(float(image[30, 40]) - front_mm) <= 1e-6
    assert sums.depth_residual[0] == 0.0 and sums.rendered[0] == (image > 0).sum() > 0
    _, b = render_both(model, camera, np.zeros((1, 1)))
    assert_agrees(image[None], b)


# ------------------------------------------------------------------ 11b. row spans leave out no pixel
def cast_each_geom(renderer: RaycastDepthRenderer, pose: np.ndarray, spans: bool) -> tuple[list[np.ndarray], int]:
    """Each drawn geom of ``pose`` cast alone into a fresh z-buffer (``(H, W)`` float32 mm, inf = nothing), the
    pixels of its box narrowed to its row spans where ``spans`` and it lies wholly in front of the camera; and
    how many pixels were cast (the z-buffers' row extents)."""
    arrays, view, camera = renderer.scene.arrays, renderer._view, renderer.camera
    _, geoms = renderer.kinematics(pose[None, :])
    boxes = np.zeros((len(arrays.geom_type), kernels.BOX_INTS), dtype=np.int64)
    kernels._pixel_boxes(geoms[0], arrays, view, renderer._full, boxes)
    images, cast = [], 0
    for g, box in enumerate(boxes):
        zbuf = np.full(camera.shape, np.inf, dtype=np.float32)
        extents = np.zeros((camera.height, 2), dtype=np.int64)
        extents[:, 0] = camera.width  # no pixel cast yet (as _trace sets them)
        bounds = np.empty((3, camera.height))
        if box[0] < box[1]:
            kernels._cast(int(arrays.geom_type[g]), geoms[0, g], arrays.geom_size[g], tuple(int(v) for v in box[:4]),
                          spans and box[kernels.BOX_IN_FRONT] == 1, view, zbuf, extents, bounds)
        images.append(zbuf)
        cast += int(np.maximum(extents[:, 1] - extents[:, 0], 0).sum())
    return images, cast


def test_row_spans_leave_out_no_pixel_a_ray_meets(hand, tmp_path):
    """Each geom cast within its row spans draws exactly what casting every pixel of its box draws (the same
    depth at every pixel), for every primitive, turned and moved across a 640 x 480 image, and for the hand in
    random poses: the spans only skip pixels that no ray test would hit."""
    rng = np.random.default_rng(7)
    shapes = write_model(tmp_path, "spans", list(PRIMITIVES.values()))
    offsets = rng.uniform(-0.08, 0.08, (6, shapes.dim)) * 1000.0  # slide offsets in mm, within the image
    poses = np.clip(hand.rest_pose + rng.normal(0.0, 15.0, (6, hand.dim)), hand.lower, hand.upper)
    compared = 0
    for model, batch in ((shapes, offsets), (hand, poses)):
        with RaycastDepthRenderer(model, Camera(), threads=1) as renderer:
            for pose in batch:
                (narrow, narrow_cast), (whole, whole_cast) = (cast_each_geom(renderer, pose, spans)
                                                              for spans in (True, False))
                for g, (a, b) in enumerate(zip(narrow, whole, strict=True)):
                    np.testing.assert_array_equal(a, b, err_msg=f"{model.path.name} geom {g}")
                    compared += int(np.isfinite(b).sum())
                assert narrow_cast < 0.8 * whole_cast, (narrow_cast, whole_cast)  # the spans did narrow the rows
    assert compared > 100_000  # the geoms were seen


def test_capsule_rows_entered_only_through_the_side_draw_what_the_whole_test_draws(tmp_path):
    """A long capsule seen from the side, upright and tilted: the rows whose plane meets neither rim circle and
    crosses the axis between them (cast with the side-only test) and the others draw exactly what casting every
    pixel with the whole capsule test draws, and both kinds of row occur."""
    geoms = ['<geom type="capsule" size="0.012" fromto="0 -0.09 0.35 0 0.09 0.4"/>',
             '<geom type="capsule" size="0.02" fromto="-0.06 0.07 0.5 0.05 -0.08 0.45"/>']
    model = write_model(tmp_path, "long", geoms)
    camera = Camera()
    with RaycastDepthRenderer(model, camera, threads=1) as renderer:
        (narrow, _), (whole, _) = (cast_each_geom(renderer, np.zeros(2), spans) for spans in (True, False))
        for g, (a, b) in enumerate(zip(narrow, whole, strict=True)):
            np.testing.assert_array_equal(a, b, err_msg=f"capsule {g}")
            assert np.isfinite(b).sum() > 2000
        _, geoms_in_camera = renderer.kinematics(np.zeros((1, 2)))
        boxes = np.zeros((2, kernels.BOX_INTS), dtype=np.int64)
        kernels._pixel_boxes(geoms_in_camera[0], renderer.scene.arrays, renderer._view, renderer._full, boxes)
        for g, box in enumerate(boxes):
            zbuf = np.full(camera.shape, np.inf, dtype=np.float32)
            extents = np.zeros((camera.height, 2), dtype=np.int64)
            extents[:, 0] = camera.width
            bounds = np.zeros((3, camera.height))
            kernels._cast(kernels.CAPSULE, geoms_in_camera[0, g], renderer.scene.arrays.geom_size[g],
                          tuple(int(v) for v in box[:4]), True, renderer._view, zbuf, extents, bounds)
            rows = slice(box[0], box[1])
            side_only = bounds[2, rows][bounds[0, rows] <= bounds[1, rows]]  # of the rows the capsule is in
            assert 0.3 < side_only.mean() < 0.95, (g, side_only.mean())  # side-only rows, and rows through an end


# ------------------------------------------------------------------------------ 12. what is drawn
DRAWN = {  # geom attributes -> drawn by MuJoCo's default visualisation (EGL checked below)
    'group="2"': True,
    'group="3"': False,
    'group="5"': False,
    'rgba="1 0 0 0"': False,
    'rgba="0.5 0.5 0.5 0"': False,
    'rgba="1 0 0 0.3"': True,
    'material="clear"': False,  # the default rgba: the material's alpha 0
    'material="clear" rgba="0.5 0.5 0.5 1"': False,  # the default rgba, written out: the same
    'material="clear" rgba="1 1 1 1"': True,  # the geom's own colour wins
    'material="solid" rgba="1 1 1 0"': False,
    'material="half"': True,
}
MATERIALS = '<material name="clear" rgba="1 0 0 0"/><material name="solid" rgba="0 1 0 1"/>' \
            '<material name="half" rgba="0 1 0 0.5"/>'


def test_what_is_drawn_follows_mujocos_default_visualisation(tmp_path):
    spots = [(-45 + 30 * (k % 4), -30 + 30 * (k // 4)) for k in range(len(DRAWN))]  # mm, at 400 mm
    geoms = [f'<geom name="g{k}" type="sphere" size="0.012" pos="{x / 1000} {y / 1000} 0.4" {attrs}/>'
             for k, ((x, y), attrs) in enumerate(zip(spots, DRAWN, strict=True))]
    model = write_model(tmp_path, "drawn", geoms, assets=MATERIALS)
    expected = list(DRAWN.values())
    with RaycastDepthRenderer(model, SMALL) as r:
        assert [model.mj_model.geom(g).name for g in r.scene.geom_ids] == \
            [f"g{k}" for k, drawn in enumerate(expected) if drawn]
    a, b = render_both(model, SMALL, np.zeros((1, model.dim)))
    assert_agrees(a, b)
    for (x, y), attrs, drawn in zip(spots, DRAWN, expected, strict=True):
        u, v = SMALL.project(np.array([x, y, 400.0]))
        pixel = round(v), round(u)
        assert (a[0][pixel] > 0) == (b[0][pixel] > 0) == drawn, attrs


def test_a_transparent_geom_hides_what_is_behind_it_as_in_egl(tmp_path):
    model = write_model(tmp_path, "transparent", ['<geom type="sphere" size="0.02" pos="0.01 0 0.3" rgba="1 0 0 0.3"/>',
                                                  '<geom type="box" size="0.05 0.05 0.01" pos="0 0 0.4"/>'])
    a, b = render_both(model, SMALL, np.zeros((1, 2)))
    assert_agrees(a, b)
    assert abs(a[0][60, 83] - b[0][60, 83]) < 0.5 and a[0][60, 83] < 300.0


# ------------------------------------------------------------------------------ 13. without numba
@pytest.mark.slow
def test_without_numba_the_error_names_the_extra():
    done = run_script("""
        import sys
        sys.modules["numba"] = None  # import numba fails
        import gymnasium as gym
        import hand_fit_env
        from hand_fit_env import Camera, HandModel
        from hand_fit_env.render import RendererError, make_renderer
        small = Camera().scaled(0.25)
        try:
            make_renderer(HandModel(), small, "raycast")
            print("make_renderer: no error")
        except RendererError as exc:
            print("make_renderer:", exc)
        env = gym.make("HandFit-v0", backend="raycast", camera=small)
        try:
            env.reset()
            print("reset: no error")
        except RendererError as exc:
            print("reset:", exc)
        """)
    lines = done.stdout.strip().splitlines()
    assert len(lines) == 2, done.stdout
    for line, prefix in zip(lines, ("make_renderer:", "reset:"), strict=True):
        assert line.startswith(prefix) and "hand-fit-env[raycast]" in line, line


# ----------------------------------------------------------------------------------- 14. options
@pytest.mark.parametrize("threads", [0, -1, 1.5, True, "2"])
def test_bad_thread_counts_are_refused(hand, threads):
    with pytest.raises(ValueError, match="threads"):
        RaycastDepthRenderer(hand, SMALL, threads=threads)
    with pytest.raises(ValueError, match="threads"):
        make_renderer(hand, SMALL, "raycast", None, threads)
    with pytest.raises(ValueError, match="threads"):
        gym.make("HandFit-v0", backend="raycast", camera=SMALL, threads=threads)


def test_options_of_other_backends_are_refused(hand):
    with pytest.raises(ValueError, match="threads applies to the 'raycast' backend"):
        make_renderer(hand, SMALL, "egl", None, 2)
    with pytest.raises(ValueError, match="threads applies to the 'raycast' backend"):
        gym.make("HandFit-v0", backend="egl", camera=SMALL, threads=2)
    with pytest.raises(ValueError, match="tessellation applies to the 'egl' backend"):
        make_renderer(hand, SMALL, "raycast", (12, 6))
    with pytest.raises(ValueError, match="tessellation applies to the 'egl' backend"):
        gym.make("HandFit-v0", backend="raycast", camera=SMALL, tessellation=(12, 6))
    with pytest.raises(ValueError, match="NUMBA_NUM_THREADS"):
        RaycastDepthRenderer(hand, SMALL, threads=max_threads() + 1)


def test_a_closed_renderer_raises(hand):
    r = make_renderer(hand, SMALL, "raycast", None, 1)
    assert isinstance(r, RaycastDepthRenderer) and r.threads == 1
    frame = r.observe(r.render(hand.rest_pose)[0], 40.0)
    r.close()
    r.close()
    assert r.closed
    with pytest.raises(RendererError, match="closed"):
        r.render(hand.rest_pose)
    with pytest.raises(RendererError, match="closed"):
        r.pixel_sums(hand.rest_pose[None], frame)
    with RaycastDepthRenderer(hand, SMALL) as r:
        pass
    assert r.closed


# ------------------------------------------------------------------------------- 15. forked children
@pytest.mark.slow
def test_a_forked_child_renders_the_same_with_its_threads_and_says_nothing(tmp_path):
    if not hasattr(os, "fork"):
        pytest.skip("no os.fork on this platform")
    done = run_script("""
        import json, logging, os, sys
        import numpy as np
        from hand_fit_env import Camera, HandModel
        from hand_fit_env.render.raycast import RaycastDepthRenderer
        hand, small = HandModel(), Camera().scaled(0.25)
        poses = np.clip(hand.rest_pose + np.random.default_rng(3).normal(0, 5, (6, hand.dim)), hand.lower, hand.upper)
        parent = RaycastDepthRenderer(hand, small, threads=2)
        image = parent.render(poses)  # the renderer's threads have run in this process
        read, write = os.pipe()
        pid = os.fork()
        if pid == 0:
            os.close(read)
            warnings = []
            handler = logging.Handler()
            handler.emit = lambda record: warnings.append(record.getMessage())
            logging.getLogger("hand_fit_env").addHandler(handler)
            report = {}
            renderers = [("one thread", lambda: RaycastDepthRenderer(hand, small, threads=1)),
                         ("new", lambda: RaycastDepthRenderer(hand, small, threads=2)),
                         ("inherited", lambda: parent)]  # its threads were the parent's: made again here
            for name, renderer in renderers:
                try:
                    report[name] = bool(np.array_equal(renderer().render(poses), image))
                except BaseException as exc:
                    report[name] = repr(exc)
            report["warnings"] = warnings
            os.write(write, json.dumps(report).encode())
            os._exit(0)
        os.close(write)
        with os.fdopen(read) as pipe:
            report = json.loads(pipe.read() or "{}")
        _, status = os.waitpid(pid, 0)
        parent.close()
        print(json.dumps({"status": status, "child": report}))
        """, extra_env={"NUMBA_NUM_THREADS": "2"})
    result = json.loads(done.stdout.strip().splitlines()[-1])
    assert result["status"] == 0, result
    child = result["child"]
    assert child["new"] is True and child["inherited"] is True and child["one thread"] is True, child
    assert child["warnings"] == [], child


@pytest.mark.slow
def test_an_async_vector_env_forked_after_raycast_threads_ran_just_works():
    kwargs = {"sequence": "paper-synthetic-noisy", "camera": Camera().scaled(0.25), "backend": "raycast",
              "threads": 2}
    single = gym.make("HandFit-v0", **kwargs)
    try:
        single.reset(seed=0)
        truth = single.unwrapped.sequence.ground_truth
        expected = [single.step(truth[t] + 1.0)[1] for t in range(2)]  # the renderer's threads ran here
    finally:
        single.close()
    vector = gym.make_vec("HandFit-v0", num_envs=2, vectorization_mode="async", **kwargs)  # fork on Linux
    try:
        vector.reset(seed=0)
        rewards = [vector.step(np.stack([truth[t] + 1.0] * 2))[1] for t in range(2)]
    finally:
        vector.close()
    np.testing.assert_allclose([r[0] for r in rewards], expected, rtol=1e-12)


# ------------------------------------------------------------------------------- 16. the kernels' constants
def test_kernel_constants_are_mujocos_enum_values():
    geoms = {"SPHERE": mujoco.mjtGeom.mjGEOM_SPHERE, "CAPSULE": mujoco.mjtGeom.mjGEOM_CAPSULE,
             "ELLIPSOID": mujoco.mjtGeom.mjGEOM_ELLIPSOID, "CYLINDER": mujoco.mjtGeom.mjGEOM_CYLINDER,
             "BOX": mujoco.mjtGeom.mjGEOM_BOX}
    joints = {"SLIDE": mujoco.mjtJoint.mjJNT_SLIDE, "HINGE": mujoco.mjtJoint.mjJNT_HINGE}
    for name, value in {**geoms, **joints}.items():
        constant = getattr(kernels, name)
        assert type(constant) is int and constant == int(value), name  # a plain int: numba folds it
    assert {getattr(kernels, name) for name in geoms} == set(_SUPPORTED)  # the kinds the kernels trace


def test_scratch_row_layouts_fit():
    """The sub-offsets of a body row (xpos 3, xquat 4, xmat 9) and a geom row (centre 3, rotation 9) tile
    their rows; a box row is (y0, y1, x0, x1) then the in-front flag."""
    assert (kernels.BODY_XPOS, kernels.BODY_XQUAT, kernels.BODY_XMAT, kernels.BODY_FLOATS) == (0, 3, 7, 16)
    assert (kernels.GEOM_CENTRE, kernels.GEOM_ROT, kernels.GEOM_FLOATS) == (0, 3, 12)
    assert (kernels.BOX_IN_FRONT, kernels.BOX_INTS) == (4, 5)


# ------------------------------------------------------------------------------- 17. import structure
def imports_of(path: Path) -> list[tuple[str, list[str]]]:
    """``(module, names)`` of every import statement in ``path``, inside functions too; relative imports are
    resolved against ``hand_fit_env.render``."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found += [(alias.name, []) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            module = node.module or ""
            if node.level:  # from . import x, from .x import y
                base = "hand_fit_env.render".rsplit(".", node.level - 1)[0]
                module = f"{base}.{module}" if module else base
            found.append((module, [alias.name for alias in node.names]))
    return found


def test_render_modules_do_not_import_their_own_package():
    """A module of ``hand_fit_env.render`` imports its siblings as submodules (``import
    hand_fit_env.render.x as x``, ``from hand_fit_env.render.x import y``), never through the package
    (``from hand_fit_env.render import x``), whose ``__init__`` imports them back: no import cycle."""
    folder = Path(kernels.__file__).parent
    modules = sorted(p for p in folder.glob("*.py") if p.name != "__init__.py")
    assert {p.stem for p in modules} >= {"base", "egl", "raycast", "raycast_kernels"}
    for path in modules:
        for module, names in imports_of(path):
            assert module != "hand_fit_env.render", f"{path.name}: from hand_fit_env.render import {names}"
    assert ("hand_fit_env.render.raycast_kernels", []) in imports_of(folder / "raycast.py")


# ------------------------------------------------------------------------------- 18. numba's cache
@pytest.mark.slow
def test_another_process_loads_the_kernels_from_numbas_cache(hand):
    """The kernels take NamedTuple records (cache=True): once compiled here, a new process loads all of them
    from the cache instead of compiling them again, whatever the thread count (the threads share them)."""
    for threads in (1, 2) if max_threads() >= 2 else (1,):
        with RaycastDepthRenderer(hand, SMALL, threads=threads) as r:
            r.pixel_sums(hand.rest_pose[None], r.observe(r.render(hand.rest_pose)[0], 40.0))
            r.kinematics(hand.rest_pose)
    done = run_script("""
        import json
        import numba
        import hand_fit_env.render.raycast_kernels as kernels
        from hand_fit_env import Camera, HandModel
        from hand_fit_env.render.raycast import RaycastDepthRenderer
        hand = HandModel()
        for threads in (1, 2) if numba.config.NUMBA_NUM_THREADS >= 2 else (1,):
            with RaycastDepthRenderer(hand, Camera().scaled(0.25), threads=threads) as r:
                r.pixel_sums(hand.rest_pose[None], r.observe(r.render(hand.rest_pose)[0], 40.0))
                r.kinematics(hand.rest_pose)
        names = ["score_batch", "render_batch", "kinematics_serial"]
        stats = {name: getattr(kernels, name).stats for name in names}
        print(json.dumps({name: [sum(s.cache_hits.values()), sum(s.cache_misses.values())]
                          for name, s in stats.items()}))
        """, extra_env={"NUMBA_NUM_THREADS": str(min(2, max_threads()))})
    stats = json.loads(done.stdout.strip().splitlines()[-1])
    for name, (hits, misses) in stats.items():
        assert hits == 1 and misses == 0, (name, stats)
