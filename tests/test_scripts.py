"""The measurement scripts of ``scripts/``: what they build and split is what they say."""

from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import SMALL

from hand_fit_env.model import HandModel

SCRIPTS = Path(__file__).resolve().parents[1] / "scripts"


def _load(name: str):
    spec = importlib.util.spec_from_file_location(f"scripts_{name}", SCRIPTS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_doubled_model_draws_every_geom_twice_and_the_same_depth(tmp_path, hand, paper_frames):
    pytest.importorskip("numba")
    from hand_fit_env.render.raycast import RaycastDepthRenderer

    doubled = HandModel(_load("scaling").doubled_model(tmp_path))
    assert doubled.mj_model.ngeom == 2 * hand.mj_model.ngeom
    assert doubled.dof_names == hand.dof_names
    poses = paper_frames[1][:3]
    with RaycastDepthRenderer(hand, SMALL, threads=1) as once, RaycastDepthRenderer(doubled, SMALL, threads=1) as twice:
        once_depth, twice_depth = once.render(poses), twice.render(poses)
    assert np.count_nonzero(once_depth) > 100
    np.testing.assert_array_equal(twice_depth, once_depth)


@pytest.mark.slow
def test_adapter_cost_splits_a_frame_into_library_scoring_and_ours():
    pytest.importorskip("cma")
    pytest.importorskip("numba")
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    out = subprocess.run([sys.executable, str(SCRIPTS / "adapter_cost.py"), "--methods", "psopf,cma", "--frames", "1",
                          "--evaluations-per-frame", "130", "--threads", "1"], capture_output=True, text=True,
                         env=env, timeout=300, check=True).stdout
    rows = {m.group(1): [float(g) for g in m.groups()[1:]] for m in re.finditer(
        r"^(\w+): total ([\d.]+) = scoring ([\d.]+) \+ library ([\d.]+) \+ ours (-?[\d.]+)", out, re.M)}
    assert set(rows) == {"psopf", "cma"}, out
    for total, scoring, library, ours in rows.values():
        assert scoring > 0 and ours > 0
        assert total == pytest.approx(scoring + library + ours, abs=2e-3)  # printed to 3 decimals
    assert rows["psopf"][2] == 0.0  # no library
    assert rows["cma"][2] > 0.0


def test_the_tuning_script_parses_its_variants_and_refuses_the_reported_seeds():
    tune = _load("tune_search")
    assert tune.parse_variant("psopf-es") == ("psopf-es", {})
    assert tune.parse_variant('psopf-es:popsize=24,es_step=0.5,name="x"') == (
        "psopf-es", {"popsize": 24, "es_step": 0.5, "name": "x"})
    with pytest.raises(ValueError, match="expected NAME=VALUE"):
        tune.parse_variant("psopf-es:popsize")
    assert tune.parse_variant("prior:psopf-es") == ("prior:psopf-es", {})  # a family member's name
    assert tune.parse_variant("ng:NGOpt") == ("ng:NGOpt", {})
    assert tune.parse_variant('prior:psopf-es:prior_sigma=[1,2.5],popsize=24,name="a,b"') == (
        "prior:psopf-es", {"prior_sigma": [1, 2.5], "popsize": 24, "name": "a,b"})
    for unbalanced in ("psopf-es:sigma=[1,2", "psopf-es:sigma=1]", 'psopf-es:name="a'):
        with pytest.raises(ValueError, match="unbalanced|unclosed"):
            tune.parse_variant(unbalanced)
    assert tune.parse_variant("prior:psopf-es:prior_weight=0.1,popsize=24") == (
        "prior:psopf-es", {"prior_weight": 0.1, "popsize": 24})
    done = subprocess.run([sys.executable, str(SCRIPTS / "tune_search.py"), "pso", "--seeds", "100,3"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and "seeds 0-9 are the reported ones" in done.stderr


@pytest.mark.slow
def test_the_tuning_script_tracks_each_variant_on_the_tuning_seeds_through_the_bench(tmp_path):
    pytest.importorskip("numba")
    command = [sys.executable, str(SCRIPTS / "tune_search.py"), "pso:particles=10", "pso(particles=12)",
               "--sequences", "paper-synthetic-noisy", "--seeds", "100", "--frames", "2", "--budget", "20",
               "--jobs", "1", "--env", "dropout_rim_px=2", "--out", str(tmp_path / "tuning")]
    done = subprocess.run(command, capture_output=True, text=True, timeout=600, env=os.environ | {"MUJOCO_GL": "egl"})
    assert done.returncode == 0, done.stderr
    for variant in (r"pso:particles=10", r"pso\(particles=12\)"):
        row = re.search(rf"^\| {variant} \| ([0-9.]+) \| ([0-9.]+) \|$", done.stdout, re.M)
        assert row is not None and row.group(1) == row.group(2) and float(row.group(1)) > 0, done.stdout
    assert "env {'dropout_rim_px': 2}" in done.stdout
    jobs = {p.name: p.stat().st_mtime_ns for p in (tmp_path / "tuning" / "jobs").glob("*.npz")}
    assert len(jobs) == 2 and all("seed100" in name for name in jobs)  # bench job files, the tuning seed
    again = subprocess.run(command, capture_output=True, text=True, timeout=600, env=os.environ | {"MUJOCO_GL": "egl"})
    assert again.returncode == 0 and again.stdout.split("wall time")[0] == done.stdout.split("wall time")[0]
    assert {p.name: p.stat().st_mtime_ns for p in (tmp_path / "tuning" / "jobs").glob("*.npz")} == jobs  # read back


def test_the_joint_slice_refuses_bad_offsets_and_groups():
    joint_slice = _load("joint_slice")
    np.testing.assert_array_equal(joint_slice.offsets_of("-4:4:2"), [-4, -2, 0, 2, 4])
    for bad in ("-4:4", "1:4:1", "-4:4:0", "a:b:c", "-5:5:3"):
        with pytest.raises(ValueError, match="--offsets"):
            joint_slice.offsets_of(bad)
    with pytest.raises(ValueError, match="--group must be one of dip, pip"):
        joint_slice.slice_sequence("paper-synthetic", "distal", np.array([0.0]), 0, None, {}, frames=1)


def test_the_joint_slice_is_lowest_at_the_truth_of_a_clean_sequence_and_zero_at_an_estimate_that_is_the_truth(hand):
    pytest.importorskip("numba")
    from hand_fit_env.settings import CLI_DEFAULTS

    joint_slice = _load("joint_slice")
    offsets = joint_slice.offsets_of("-6:6:3")
    at_truth = joint_slice.slice_sequence("paper-synthetic", "dip", offsets, 0, None, {}, frames=3)
    assert at_truth["rise"].shape == (3, 5)
    assert np.all(at_truth["rise"][:, 2] == 0)
    assert np.all(at_truth["rise"][np.isfinite(at_truth["rise"])] >= 0)  # E = 0 at the truth of a clean frame
    assert np.nanmin(at_truth["rise"][:, [0, 1, 3, 4]]) > 0 and np.all(at_truth["best"] == 0)
    truth = CLI_DEFAULTS.replace(sequence="paper-synthetic").load_sequence(hand).ground_truth[:3]
    at_estimate = joint_slice.slice_sequence("paper-synthetic", "dip", offsets, 0, truth, {}, frames=3)
    np.testing.assert_array_equal(at_estimate["rise"], at_truth["rise"])
    assert np.all(at_estimate["truth_rise"] == 0) and np.all(at_estimate["truth_group_rise"] == 0)


def test_the_decoupled_fingers_script_moves_only_the_dip_joints_off_the_coupling_line(hand):
    decoupled = _load("decoupled_fingers")
    from hand_fit_env.sequences import make_sequence

    truth = make_sequence("fast-motion", hand).ground_truth
    dip = [hand.index(f"{f}_dip_flex") for f in ("index", "middle", "ring", "little")]
    pip = [hand.index(f"{f}_pip_flex") for f in ("index", "middle", "ring", "little")]
    others = np.setdiff1d(np.arange(truth.shape[1]), dip)
    straight = decoupled.decoupled_poses(truth, hand.dof_names, hand.upper, "straight")
    hooked = decoupled.decoupled_poses(truth, hand.dof_names, hand.upper, "hooked")
    np.testing.assert_array_equal(straight[:, others], truth[:, others])
    np.testing.assert_array_equal(hooked[:, others], truth[:, others])
    assert np.all(straight[:, dip] == decoupled.STRAIGHT_DIP_DEG)
    np.testing.assert_array_equal(hooked[:, dip], np.minimum(truth[:, pip], hand.upper[dip]))
    assert np.max(np.abs(straight[:, dip] - 2 / 3 * truth[:, pip])) > 40  # far off the prior's line
    assert np.all((hooked >= hand.lower) & (hooked <= hand.upper))
    with pytest.raises(ValueError, match="mode must be one of straight, hooked"):
        decoupled.decoupled_poses(truth, hand.dof_names, hand.upper, "bent")
    with pytest.raises(SystemExit):
        decoupled.parse_args(["--modes", "bent"])
    rows = [{"sequence": "s", "method": m, "seed": k, "deg": d, "dip": d, "tips": d}
            for m, ds in (("a", [1.0, 2.0]), ("b", [2.0, 3.0])) for k, d in enumerate(ds)]
    lines = decoupled.table(rows, ["a", "b"]).splitlines()
    assert lines[2].startswith("| s | 1.50 / 1.50 / 1.50 | 2.50 (")
