"""The benchmark suite (:mod:`hand_fit_env.sequences.suite`): each sequence as documented, by name everywhere.

For every entry: deterministic, inside the bundled hand's joint limits, its frame count and largest
frame-to-frame change as :class:`SuiteEntry` and the module docstring's table state them. Then what
each harder sequence is for (fast motion, a wrist turn, a thumb crossing in front of the fingers),
checked on the ground truth with MuJoCo forward kinematics; the names in ``make_sequence`` and in
``hand-fit bench --sequence suite``.
"""

from __future__ import annotations

import json
import re

import mujoco
import numpy as np
import pytest
from helpers import readable

import hand_fit_env.sequences.suite as suite
from hand_fit_env.benchmarks import bench
from hand_fit_env.cli import main
from hand_fit_env.noise import SensorNoise
from hand_fit_env.sequences import (
    PAPER_FRAMES_PER_SEGMENT,
    SUITE,
    SUITE_ENTRIES,
    SyntheticSequence,
    largest_steps,
    make_sequence,
    paper_key_poses,
    suite_sequence,
)
from hand_fit_env.settings import CLI_DEFAULTS

ENTRIES = {entry.name: entry for entry in SUITE_ENTRIES}
CLEAN = tuple(ENTRIES)
TOLERANCE = 0.05  # the documented steps are rounded: within 0.05 deg / 0.05 mm of the exact ones


def documented_table() -> dict[str, tuple[int, float, float]]:
    """The module docstring's table: name -> (frames, largest step deg, largest step mm)."""
    lines = suite.__doc__.splitlines()
    rules = [i for i, line in enumerate(lines) if re.fullmatch(r"=+( +=+)+", line.strip())]
    assert len(rules) == 3, "expected a reST simple table: top rule, header rule, bottom rule"
    rows: list[list[str]] = []
    for line in lines[rules[1] + 1: rules[2]]:
        match = re.match(r"(\S+)\s+(\d+)\s+(.*)$", line)
        if match:
            rows.append([match[1], match[2], match[3]])
        else:  # a continuation of the last row's description
            assert rows and line.startswith(" "), line
            rows[-1][2] += " " + line.strip()
    table = {}
    for name, frames, text in rows:
        step = re.search(r";\s*([\d.]+) deg, ([\d.]+) mm$", text)
        assert step, f"row {name!r} does not end with '<deg> deg, <mm> mm': {text!r}"
        assert name not in table, f"row {name!r} twice"
        table[name] = (int(frames), float(step[1]), float(step[2]))
    return table


def decimals(value: float) -> int:
    text = repr(float(value))
    return len(text.split(".")[1].rstrip("0")) if "." in text else 0


def forward(model, pose: np.ndarray) -> mujoco.MjData:
    data = mujoco.MjData(model.mj_model)
    data.qpos[:] = model.pose_to_qpos(pose)
    mujoco.mj_kinematics(model.mj_model, data)
    return data


# ----------------------------------------------------------------------------- 1. every entry as documented
def test_the_suite_names():
    assert CLEAN == ("paper-synthetic", "fast-motion", "wrist-turn", "crossing-fingers")
    assert SUITE == tuple(n for name in CLEAN for n in (name, name + "-noisy"))
    assert len(set(SUITE)) == 8


@pytest.mark.parametrize("name", CLEAN)
def test_an_entry_is_deterministic(hand, name):
    first = ENTRIES[name].sequence(hand).ground_truth
    again = ENTRIES[name].sequence(hand).ground_truth
    assert first is not again
    np.testing.assert_array_equal(first, again)
    np.testing.assert_array_equal(suite_sequence(name, hand).ground_truth, first)
    np.testing.assert_array_equal(ENTRIES[name].key_poses(hand), ENTRIES[name].key_poses(hand))


@pytest.mark.parametrize("name", CLEAN)
def test_an_entry_lies_within_the_joint_limits(hand, name):
    truth = ENTRIES[name].sequence(hand).ground_truth
    assert truth.shape[1] == hand.dim
    assert np.all(np.isfinite(truth))
    assert not np.any(hand.out_of_bounds(truth))
    assert np.all(truth >= hand.lower) and np.all(truth <= hand.upper)


@pytest.mark.parametrize("name", CLEAN)
def test_frames_and_largest_steps_match_the_entry(hand, name):
    entry = ENTRIES[name]
    truth = entry.sequence(hand).ground_truth
    keys = entry.key_poses(hand)
    assert len(truth) == (keys.shape[0] - 1) * entry.frames_per_segment
    deg, mm = largest_steps(truth, hand)
    assert abs(deg - entry.largest_step_deg) <= TOLERANCE, (deg, entry.largest_step_deg)
    assert abs(mm - entry.largest_step_mm) <= TOLERANCE, (mm, entry.largest_step_mm)
    # and the documented value is the exact one rounded to the digits it shows
    assert round(deg, decimals(entry.largest_step_deg)) == entry.largest_step_deg
    assert round(mm, decimals(entry.largest_step_mm)) == entry.largest_step_mm


def test_the_docstring_table_lists_every_entry_once():
    assert list(documented_table()) == list(CLEAN)


@pytest.mark.parametrize("name", CLEAN)
def test_frames_and_largest_steps_match_the_docstring_table(hand, name):
    frames, deg_doc, mm_doc = documented_table()[name]
    entry = ENTRIES[name]
    truth = entry.sequence(hand).ground_truth
    deg, mm = largest_steps(truth, hand)
    assert frames == len(truth)
    assert abs(deg - deg_doc) <= TOLERANCE, (deg, deg_doc)
    assert abs(mm - mm_doc) <= TOLERANCE, (mm, mm_doc)
    assert (deg_doc, mm_doc) == (entry.largest_step_deg, entry.largest_step_mm)


def test_largest_steps(hand):
    assert largest_steps(hand.rest_pose[None], hand) == (0.0, 0.0)
    poses = np.repeat(hand.rest_pose[None], 3, axis=0)
    poses[1, hand.index("global_ty")] -= 2.5  # mm
    poses[2, hand.index("index_pip_flex")] += 7.0  # deg
    poses[2, hand.index("global_rz")] -= 4.0  # deg
    assert largest_steps(poses, hand) == (7.0, 2.5)


# ------------------------------------------------------------------------------ 2. what each one is for
def test_fast_motion_has_the_paper_key_poses_in_a_third_of_the_frames(hand):
    fast = make_sequence("fast-motion", hand).ground_truth
    paper = make_sequence("paper-synthetic", hand).ground_truth
    keys = paper_key_poses(hand)
    n = ENTRIES["fast-motion"].frames_per_segment
    assert n == 17 and len(fast) == 51
    # segment s runs from key s (frame s*n) to key s+1 (frame s*n + n - 1) inclusive
    for k, frames in enumerate([(0,), (n - 1, n), (2 * n - 1, 2 * n), (3 * n - 1,)]):
        for t in frames:
            np.testing.assert_array_equal(fast[t], keys[k], err_msg=f"key {k} at frame {t}")
    np.testing.assert_array_equal(fast[[0, 16, 33, 50]], keys)
    np.testing.assert_array_equal(paper[[0, 49, 99, 149]], keys)
    assert 0.3 <= len(fast) / len(paper) <= 0.36
    fast_deg, fast_mm = largest_steps(fast, hand)
    paper_deg, paper_mm = largest_steps(paper, hand)
    assert fast_deg >= 2.9 * paper_deg and fast_mm >= 2.9 * paper_mm


def rotation_angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    cos = (np.trace(a.T @ b) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))


def test_wrist_turn_turns_the_palm_by_at_least_90_degrees(hand):
    truth = make_sequence("wrist-turn", hand).ground_truth
    palm = [forward(hand, pose).body("palm").xmat.reshape(3, 3).copy() for pose in truth]
    turns = [rotation_angle_deg(palm[0], r) for r in palm]
    assert max(turns) >= 90.0
    ry = truth[:, hand.index("global_ry")]
    assert ry.max() - ry.min() >= 90.0
    # the palm normal (the hand's z axis; -z faces the camera at rest) ends up edge-on: nearly across the view
    turned = palm[int(np.argmax(turns))]
    assert abs(turned[2, 2]) < np.cos(np.radians(75.0))


def test_crossing_fingers_ends_with_the_thumb_in_front_of_index_and_middle(hand):
    """The camera sits at the origin looking along +z: a smaller world z is nearer the camera."""
    truth = make_sequence("crossing-fingers", hand).ground_truth
    start, fist = forward(hand, truth[0]), forward(hand, truth[-1])
    thumb = fist.body("thumb_distal").xpos
    for finger in ("index_middle", "middle_middle"):
        gap_mm = 1000.0 * (fist.body(finger).xpos[2] - thumb[2])
        assert gap_mm >= 20.0, (finger, gap_mm)
        gap_at_start = 1000.0 * (start.body(finger).xpos[2] - start.body("thumb_distal").xpos[2])
        assert gap_mm > gap_at_start + 20.0, (finger, gap_at_start, gap_mm)
    for geom in ("index_middle", "middle_middle", "index_distal", "middle_distal"):
        assert fist.geom("thumb_distal").xpos[2] < fist.geom(geom).xpos[2], geom
    # and it crosses them in the image: the thumb's image x spans the middle finger's
    image_x = {name: fist.geom(name).xpos[0] / fist.geom(name).xpos[2]
               for name in ("thumb_proximal", "thumb_distal", "middle_middle")}
    assert image_x["thumb_distal"] < image_x["middle_middle"] < image_x["thumb_proximal"]


# ----------------------------------------------------------------------------------------- 3. by name
@pytest.mark.parametrize("name", SUITE)
def test_every_suite_name_works_in_make_sequence(hand, name):
    sequence = make_sequence(name, hand)
    assert isinstance(sequence, SyntheticSequence)
    assert sequence.name == name
    clean = name.removesuffix("-noisy")
    assert len(sequence) == documented_table()[clean][0]
    if name.endswith("-noisy"):
        assert isinstance(sequence.noise, SensorNoise)
        assert vars(sequence.noise) == vars(SensorNoise())  # the default Kinect v1 noise
        np.testing.assert_array_equal(sequence.ground_truth, make_sequence(clean, hand).ground_truth)
    else:
        assert sequence.noise is None
    assert not sequence.ground_truth.flags.writeable


def test_the_noisy_variant_does_not_share_the_clean_array(hand):
    clean, noisy = make_sequence("wrist-turn", hand), make_sequence("wrist-turn-noisy", hand)
    assert not np.shares_memory(clean.ground_truth, noisy.ground_truth)


def test_paper_synthetic_is_the_paper_sequence_exactly(hand):
    named = make_sequence("paper-synthetic", hand)
    paper = SyntheticSequence.paper(hand)
    assert named.ground_truth.dtype == paper.ground_truth.dtype
    np.testing.assert_array_equal(named.ground_truth, paper.ground_truth)
    assert len(named) == 3 * PAPER_FRAMES_PER_SEGMENT == 150
    noisy = SyntheticSequence.paper(hand, noise=SensorNoise())
    assert make_sequence("paper-synthetic-noisy", hand).name == noisy.name


@pytest.mark.parametrize("name", ["suite", "wrist-turn-noisy-noisy", "Paper-Synthetic", "fast-motion-", "noisy"])
def test_other_names_are_not_in_the_suite(hand, name, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # no file of that name either
    assert suite_sequence(name, hand) is None
    with pytest.raises(ValueError, match="unknown sequence"):
        make_sequence(name, hand)


# -------------------------------------------------------------------------------- 4. bench --sequence suite
RAYCAST = CLI_DEFAULTS.replace(backend="raycast", tessellation=None)


def test_bench_sequence_suite_expands_to_the_eight_names(tmp_path):
    the_plan = bench.plan(["pso"], ["suite"], seeds=1, evaluations_per_frame=[60], env=RAYCAST, out=tmp_path,
                          plots=False)
    assert [job.sequence for job in the_plan.jobs] == list(SUITE)
    assert the_plan.frames == {name: documented_table()[name.removesuffix("-noisy")][0] for name in SUITE}


def test_bench_sequence_suite_with_a_repeated_name_runs_each_once(tmp_path):
    the_plan = bench.plan(["pso"], ["wrist-turn", "suite", "paper-synthetic"], seeds=1, evaluations_per_frame=[60],
                          env=RAYCAST, frames=2, out=tmp_path, plots=False)
    jobs, frames = the_plan.jobs, the_plan.frames
    names = [job.sequence for job in jobs]
    assert names[0] == "wrist-turn" and sorted(names) == sorted(SUITE) and len(names) == 8
    assert set(frames.values()) == {2}


def test_bench_runs_the_whole_suite(tmp_path):
    argv = ["--sequence", "suite", "--frames", "1", "--seeds", "1", "--methods", "pso", "--evaluations-per-frame",
            "60", "--backend", "raycast", "--scale", "0.25", "--no-plots", "--quiet", "--out", str(tmp_path)]
    assert main(["bench", *argv]) == 0
    files = sorted(readable(p.name) for p in (tmp_path / "jobs").glob("*.npz"))
    assert files == sorted(f"{name}__pso__e60__seed0.npz" for name in SUITE)
    rows = json.loads((tmp_path / "summary.json").read_text())["rows"]
    assert sorted(row["sequence"] for row in rows) == sorted(SUITE)
    assert all(row["frames"] == 1 for row in rows)
