"""HandShape: parameters, JSON, the compiled model at a shape, every backend drawing it, and where it travels
(gym.make, run.json, a bench job's identity, the command line)."""

from __future__ import annotations

import importlib.util
import json

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from helpers import SMALL

import hand_fit_env
from hand_fit_env import EnvSettings, HandModel, HandShape
from hand_fit_env.benchmarks.jobs import BenchJob
from hand_fit_env.cli import main
from hand_fit_env.evaluation import FrameEvaluator
from hand_fit_env.render import EGLDepthRenderer, make_renderer
from hand_fit_env.sequences import population_shape
from hand_fit_env.settings import CLI_DEFAULTS

LONG = HandShape(lengths=np.full((5, 3), 1.25), widths=np.full(5, 0.8), palm_length=1.1, palm_width=0.9,
                 palm_thickness=1.2, thumb_base_mm=[4.0, -6.0, 3.0])


def silhouette_iou(a: np.ndarray, b: np.ndarray) -> float:
    sa, sb = a > 0, b > 0
    union = np.count_nonzero(sa | sb)
    return 1.0 if union == 0 else np.count_nonzero(sa & sb) / union


def depth_p95(a: np.ndarray, b: np.ndarray) -> float:
    both = (a > 0) & (b > 0)
    return float(np.percentile(np.abs(a[both] - b[both]), 95)) if both.any() else 0.0


# ------------------------------------------------------------------------------------------ the parameters
def test_the_identity_is_the_bundled_hand_bit_for_bit(hand):
    shaped = HandModel(shape=HandShape())
    assert shaped.shape is None  # the identity is no shape
    spec = mujoco.MjSpec.from_file(str(hand.path))
    from hand_fit_env.shape import apply_shape

    apply_shape(spec, HandShape())
    compiled = spec.compile()
    for name in ("geom_size", "geom_pos", "geom_quat", "body_pos", "body_quat", "geom_rbound", "geom_aabb"):
        assert np.array_equal(getattr(compiled, name), getattr(hand.mj_model, name)), name


def test_vector_and_json_round_trip_and_bounds(tmp_path):
    shape = population_shape(2)
    assert HandShape.from_vector(shape.to_vector()) == shape
    assert HandShape.from_json(json.loads(json.dumps(shape.to_json()))) == shape
    path = shape.save(tmp_path / "shape.json")
    assert HandShape.load(path) == shape and hash(HandShape.load(path)) == hash(shape)
    assert len(HandShape.parameter_names()) == 26 == shape.to_vector().shape[0]
    lower, upper = HandShape.bounds()
    assert np.all(lower <= shape.to_vector()) and np.all(shape.to_vector() <= upper)
    partial = HandShape.from_json({"lengths": {"index": [1.1, 1.0, 1.0]}})
    assert partial.lengths[1, 0] == 1.1 and partial.lengths.sum() == 15.1 and partial.widths.sum() == 5.0


@pytest.mark.parametrize(("data", "message"), [
    ({"lengths": {"index": [1.4, 1, 1]}}, r"lengths must be scales within \[0.75, 1.3\]"),
    ({"palm": {"width": 0.5}}, r"palm_width must be scales within"),
    ({"thumb_base_mm": [0, 0, 20]}, r"thumb_base_mm must lie within \+-15.0 mm"),
    ({"fingers": {}}, r"unknown keys \['fingers'\]"),
    ({"lengths": {"pinky": [1, 1, 1]}}, r"lengths: unknown keys \['pinky'\]"),
    ({"widths": {"index": float("nan")}}, r"widths.index must be a finite number, got nan"),
    ({"widths": {"index": True}}, r"widths.index must be a finite number, got True"),
    ({"lengths": {"index": 1.1}}, r"lengths.index must be a list of 3 numbers, got 1.1"),
    ({"thumb_base_mm": [1, 2]}, r"thumb_base_mm must be a list of 3 numbers"),
])
def test_bad_shapes_are_refused_naming_what_is_wrong(data, message, tmp_path):
    with pytest.raises(ValueError, match=message):
        HandShape.from_json(data)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data, allow_nan=True))
    with pytest.raises(ValueError, match="bad.json"):
        HandShape.load(path)


def test_lengths_widths_palm_and_thumb_move_the_model_as_documented(hand):
    rest = hand.rest_pose
    names = list(hand.keypoint_names)
    base = hand.keypoints(rest)[0]
    index_long = HandShape.from_json({"lengths": {"index": [1.1, 1.0, 1.0]}})
    moved = hand.keypoints(rest, index_long)[0]
    # at rest the index finger points along -y: a 10 % longer proximal phalanx (40 mm) moves the PIP, DIP and
    # tip 4 mm along -y and nothing else
    for name in ("index_pip", "index_dip", "index_tip"):
        np.testing.assert_allclose(moved[names.index(name)] - base[names.index(name)], [0.0, -4.0, 0.0], atol=1e-9)
    others = [i for i, n in enumerate(names) if n not in ("index_pip", "index_dip", "index_tip")]
    np.testing.assert_allclose(moved[others], base[others], atol=1e-9)
    thin = HandModel(shape=HandShape.from_json({"widths": {"middle": 0.8}}))
    geom = mujoco.mj_name2id(thin.mj_model, mujoco.mjtObj.mjOBJ_GEOM, "middle_proximal")
    assert thin.mj_model.geom_size[geom, 0] == pytest.approx(0.8 * hand.mj_model.geom_size[geom, 0])
    wide = hand.keypoints(rest, HandShape(palm_width=1.2, thumb_base_mm=[0.0, 5.0, 0.0]))[0]
    index_mcp, thumb_tm = names.index("index_mcp"), names.index("thumb_tm")
    assert wide[index_mcp, 0] - 0.0 == pytest.approx(1.2 * (base[index_mcp, 0] - 0.0))  # palm centre at x = 0
    np.testing.assert_allclose(wide[thumb_tm] - base[thumb_tm], [0.2 * base[thumb_tm, 0], 5.0, 0.0], atol=1e-9)


def test_a_shape_needs_the_bundled_hands_names(tmp_path, hand):
    xml = hand.path.read_text().replace('name="index_middle"', 'name="index_second"')
    path = tmp_path / "renamed.xml"
    path.write_text(xml)
    HandModel(path)  # fine without a shape
    with pytest.raises(ValueError, match="missing: index_middle"):
        HandModel(path, population_shape(0))


# ------------------------------------------------------------------------------ every backend draws it
@pytest.fixture(scope="module", params=[1, "long"], ids=["population-1", "long-thin"])
def shaped(request):
    return HandModel(shape=population_shape(1) if request.param == 1 else LONG)


def _poses(model: HandModel, count: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.clip(model.rest_pose + rng.normal(0.0, 12.0, (count, model.dim)), model.lower, model.upper)


@pytest.mark.skipif(importlib.util.find_spec("numba") is None, reason="the ray caster needs numba")
def test_the_ray_caster_agrees_with_egl_at_other_shapes(shaped):
    poses = _poses(shaped, 8, 5)
    with EGLDepthRenderer(shaped, SMALL, tessellation=(48, 24)) as gl:
        reference = gl.render(poses)
    traced = make_renderer(shaped, SMALL, "raycast", threads=1)
    try:
        images = traced.render(poses)
    finally:
        traced.close()
    for k in range(len(poses)):
        assert silhouette_iou(images[k], reference[k]) >= 0.98, k
        assert depth_p95(images[k], reference[k]) <= 0.5, k


def test_a_shape_changes_what_is_drawn(hand, shaped):
    pose = hand.rest_pose
    with EGLDepthRenderer(hand, SMALL) as plain, EGLDepthRenderer(shaped, SMALL) as other:
        a, b = plain.render(pose[None])[0], other.render(pose[None])[0]
    assert silhouette_iou(a, b) < 0.95


@pytest.mark.slow
@pytest.mark.skipif(importlib.util.find_spec("mujoco_warp") is None, reason="the Warp backend needs mujoco-warp")
def test_warp_agrees_with_egl_at_another_shape():
    shaped = HandModel(shape=LONG)
    poses = _poses(shaped, 4, 6)
    with EGLDepthRenderer(shaped, SMALL, tessellation=(48, 24)) as gl:
        reference = gl.render(poses)
    warp = make_renderer(shaped, SMALL, "warp")
    try:
        images = warp.render(poses)
    finally:
        warp.close()
    for k in range(len(poses)):
        assert silhouette_iou(images[k], reference[k]) >= 0.97, k


# --------------------------------------------------------------------------- where the shape travels
def test_gym_make_takes_a_shape_or_its_file_and_scores_on_it(tmp_path):
    shape = population_shape(3)
    path = shape.save(tmp_path / "shape.json")
    envs = [gym.make("HandFit-v0", camera=SMALL, shape=s) for s in (shape, str(path), None)]
    try:
        assert envs[0].unwrapped.model.shape == shape and envs[1].unwrapped.settings.shape == shape
        assert envs[2].unwrapped.model.shape is None
        frames = [env.reset(seed=0)[0]["depth"] for env in envs]
        # the suite's frames are drawn by the bundled hand whatever the tracker's shape: the data stay the data
        assert np.array_equal(frames[0], frames[1]) and np.array_equal(frames[0], frames[2])
        truth = envs[0].unwrapped.sequence.ground_truth[0]
        errors = [env.unwrapped.evaluate(truth[None])[0] for env in envs]
        assert errors[0] == errors[1] > 0.5 and errors[2] == 0.0
    finally:
        for env in envs:
            env.close()
    with pytest.raises(TypeError, match="shape must be a HandShape"):
        gym.make("HandFit-v0", shape=3)


def test_settings_carry_the_shape_in_json_and_in_a_jobs_identity():
    shape = population_shape(0)
    settings = CLI_DEFAULTS.replace(shape=shape)
    assert settings.to_json()["shape"] == shape.to_json()
    assert EnvSettings.from_json(settings.to_json()).shape == shape
    assert "shape" not in CLI_DEFAULTS.identity()  # the default leaves job files as they were
    plain, shaped = (BenchJob("pso", 0, 60, s) for s in (CLI_DEFAULTS, settings))
    assert shaped.config()["shape"] == shape.to_json() and "shape" not in plain.config()


def test_track_and_bench_take_a_shape_file(tmp_path, capsys):
    shape = population_shape(4)
    path = shape.save(tmp_path / "shape.json")
    common = ["--backend", "raycast", "--threads", "1", "--scale", "0.25", "--evaluations-per-frame", "60",
              "--frames", "1", "--shape", str(path)]
    assert main(["track", "--method", "pso", "--no-video", "--quiet", "--out", str(tmp_path / "run"), *common]) == 0
    run = json.loads((tmp_path / "run" / "run.json").read_text())
    assert HandShape.from_json(run["shape"]) == shape
    assert main(["bench", "--methods", "pso", "--seeds", "1", "--no-plots", "--quiet", "--out",
                 str(tmp_path / "bench"), *common]) == 0
    job = next((tmp_path / "bench" / "jobs").glob("*.npz"))

    assert HandShape.from_json(hand_fit_env.TrackResult.load_meta(job)["bench_job"]["shape"]) == shape
    bad = tmp_path / "bad.json"
    bad.write_text("{")
    with pytest.raises(SystemExit):
        main(["track", "--shape", str(bad)])
    assert "argument --shape" in capsys.readouterr().err


def test_parallel_evaluation_workers_draw_the_same_shape():
    shape = population_shape(1)
    env = gym.make("HandFit-v0", camera=SMALL, shape=shape, eval_workers=2)
    single = gym.make("HandFit-v0", camera=SMALL, shape=shape)
    try:
        env.reset(seed=0)
        single.reset(seed=0)
        poses = _poses(env.unwrapped.model, 6, 9)
        np.testing.assert_allclose(env.unwrapped.evaluate(poses), single.unwrapped.evaluate(poses), atol=1e-3)
    finally:
        env.close()
        single.close()


def test_frame_evaluator_on_a_shaped_renderer_scores_its_own_truth_zero():
    shaped = HandModel(shape=LONG)
    with EGLDepthRenderer(shaped, SMALL) as renderer:
        evaluator = FrameEvaluator(renderer)
        observed = evaluator.draw_observation(shaped.rest_pose)
        evaluator.set_frame(observed, None)
        assert evaluator.terms(shaped.rest_pose[None]).E[0] == 0.0
