"""A bench job is a record: what decides its result, keyed by a digest (optimizers.configuration, bench jobs)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from helpers import install_fake_plugin, readable

import optimizers
from hand_fit_env.benchmarks.jobs import BenchJob, job_stem, run_job
from hand_fit_env.camera import Camera
from hand_fit_env.cli import main
from hand_fit_env.settings import CLI_DEFAULTS
from optimizers.configuration import configuration, method_label, parse_method_spec, split_methods

JITTER = '''"""A plugin optimizer without params(): random steps of ``step`` around its best pose."""
import numpy as np

from optimizers import Optimizer


class Jitter(Optimizer):
    """Random steps around the best pose so far."""

    def __init__(self, step=1.0, batch=10):
        self.step, self.batch = float(step), int(batch)

    def start(self, space, initial_pose, budget, rng):
        self.space, self.best, self.rng = space, np.array(initial_pose, dtype=float), rng

    def begin_frame(self):
        self.best_error = np.inf

    def ask(self):
        noise = self.rng.normal(0.0, self.step, (self.batch, self.space.dim))
        self.poses = np.clip(self.best + noise, self.space.lower, self.space.upper)
        return self.poses

    def tell(self, errors):
        i = int(np.argmin(errors))
        if errors[i] < self.best_error:
            self.best_error, self.best = float(errors[i]), self.poses[i].copy()

    def estimate(self):
        return self.best


def make(**params):
    return Jitter(**params)
'''
SMALL = ["--seeds", "1", "--frames", "2", "--scale", "0.25", "--backend", "raycast", "--threads", "1", "--no-plots"]


def test_method_specs_split_parse_and_print_one_way():
    assert split_methods("a,b(x=1,y=[2,3]),ng:NGOpt, c ,") == ["a", "b(x=1,y=[2,3])", "ng:NGOpt", "c"]
    assert parse_method_spec("psopf-map(prior_weight=0, name=abc)") == ("psopf-map", {"prior_weight": 0,
                                                                                     "name": "abc"})
    assert parse_method_spec("cma") == ("cma", {})
    assert method_label("cma", {"sigma": [1, 2], "popsize": 20}) == "cma(popsize=20,sigma=[1,2])"
    assert method_label(*parse_method_spec("cma( sigma=[1, 2],popsize=20 )")) == "cma(popsize=20,sigma=[1,2])"
    for bad, message in [("a(b", "not closed"), ("a)", "opens nothing")]:
        with pytest.raises(ValueError, match=message):
            split_methods(bad)
    for bad, message in [("a(x)", "not KEY=VALUE"), ("a(x=1,x=2)", "given twice"), ("a b", "expected NAME")]:
        with pytest.raises(ValueError, match=message):
            parse_method_spec(bad)


def test_configuration_is_the_bound_constructor_call_with_defaults(tmp_path, monkeypatch):
    install_fake_plugin(tmp_path, monkeypatch, "jitter_config", JITTER, "jitter-config = jitter_config:make")
    one, five = optimizers.make("jitter-config", step=1.0), optimizers.make("jitter-config", step=5)
    assert configuration(one) == {"class": "jitter_config.Jitter", "arguments": {"step": 1.0, "batch": 10}}
    assert configuration(five)["arguments"] == {"step": 5, "batch": 10}
    assert one.params() == {"step": 1.0, "batch": 10}  # derived: no params() written
    wrapped = optimizers.make("psopf-map", prior_weight=0)
    arguments = configuration(wrapped)["arguments"]
    assert arguments["weight"] == 0 and arguments["inner"]["class"] == "optimizers.refined_es.ESRefinedPSOPF"
    assert configuration(optimizers.make("psopf-map")) != configuration(wrapped)


def test_a_plugin_without_params_reruns_on_a_changed_argument_not_on_a_docstring(tmp_path, monkeypatch, capsys):
    pytest.importorskip("numba", reason="the [raycast] extra is part of [dev]")
    install_fake_plugin(tmp_path, monkeypatch, "jitter_plug", JITTER, "jitter = jitter_plug:make")
    out = tmp_path / "out"

    def bench(*extra: str) -> str:
        capsys.readouterr()
        assert main(["bench", "--methods", "jitter", "--evaluations-per-frame", "20", *SMALL, "--out", str(out),
                     *extra]) == 0
        return capsys.readouterr().err

    assert "1 jobs: 0 already finished" in bench("--method-param", "step=1.0")
    assert "1 jobs: 1 already finished" in bench("--method-param", "step=1.0")
    assert "1 jobs: 0 already finished" in bench("--method-param", "step=5.0")
    assert len(list((out / "jobs").glob("*.npz"))) == 2
    source = tmp_path / "jitter_plug.py"
    source.write_text(source.read_text().replace("Random steps around the best pose so far.",
                                                 "Gaussian steps about the best pose found."))
    assert "1 jobs: 1 already finished" in bench("--method-param", "step=5.0")  # a docstring is not code
    source.write_text(source.read_text().replace("self.best_error = np.inf", "self.best_error = 1e30"))
    err = bench("--method-param", "step=5.0")
    assert "1 jobs: 0 already finished" in err and "the method changed" in err


def test_two_configurations_of_one_method_share_one_leaderboard(tmp_path, capsys):
    pytest.importorskip("numba", reason="the [raycast] extra is part of [dev]")
    out = tmp_path / "out"
    assert main(["bench", "--methods", "psopf-map,psopf-map(prior_weight=0)", "--reference", "psopf-map",
                 "--evaluations-per-frame", "120", *SMALL, "--out", str(out)]) == 0
    rows = json.loads((out / "summary.json").read_text())["rows"]
    assert [r["method"] for r in rows] == ["psopf-map", "psopf-map(prior_weight=0)"]
    leaderboard = (out / "leaderboard.csv").read_text()
    assert "psopf-map(prior_weight=0)" in leaderboard and leaderboard.count("psopf-map") >= 2
    names = sorted(readable(p.name) for p in (out / "jobs").glob("*.npz"))
    assert names == ["paper-synthetic__psopf-map__e120__seed0.npz",
                     "paper-synthetic__psopf-map_prior_weight_0___e120__seed0.npz"]
    from hand_fit_env import TrackResult

    metas = [TrackResult.load_meta(p)["bench_job"] for p in sorted((out / "jobs").glob("*.npz"))]
    assert sorted(m["configuration"]["arguments"]["weight"] for m in metas) == [0, 0.3]
    with pytest.raises(SystemExit):  # the same configuration twice
        main(["bench", "--methods", "cma(popsize=20),cma(popsize=20)", *SMALL, "--out", str(out)])
    assert "lists a method twice" in capsys.readouterr().err


def test_method_names_alike_in_file_names_get_files_of_their_own():
    make = optimizers.registry.LazyFactory("optimizers.pso:GaussianPSO")
    for name in ("a/b", "a_b"):
        optimizers.register(name, make)
    try:
        env = CLI_DEFAULTS.replace(camera=Camera().scaled(0.25))
        slash, underscore = BenchJob("a/b", 0, 60, env, frames=1), BenchJob("a_b", 0, 60, env, frames=1)
        assert job_stem("paper-synthetic", "a/b", 60, 0) == job_stem("paper-synthetic", "a_b", 60, 0)
        assert slash.key != underscore.key and readable(slash.key) == readable(underscore.key)
    finally:
        for name in ("a/b", "a_b"):
            optimizers.unregister(name)


def test_a_worker_refuses_a_sequence_other_than_the_planned_one():
    env = CLI_DEFAULTS.replace(camera=Camera().scaled(0.25), backend="raycast", tessellation=None, threads=1)
    job = BenchJob("pso", 0, 60, env, frames=1, content={"sequence": "0" * 16, "method": "x"})
    with pytest.raises(ValueError, match="is not the one planned"):
        run_job(job)


def test_the_summary_names_each_method_s_parameters(tmp_path):
    pytest.importorskip("numba", reason="the [raycast] extra is part of [dev]")
    out = tmp_path / "out"
    assert main(["bench", "--methods", "pso,pso(particles=12)", "--method-param", "iterations=5",
                 "--evaluations-per-frame", "60", *SMALL, "--quiet", "--out", str(out)]) == 0
    rows = json.loads((out / "summary.json").read_text())["rows"]
    assert [json.loads(r["method_params"]) for r in rows] == [{"iterations": 5}, {"iterations": 5, "particles": 12}]
    text = (out / "summary.md").read_text()
    assert '- `pso(particles=12)`: `{"iterations": 5, "particles": 12}`' in text
    assert "method_params" in (out / "summary.csv").read_text().splitlines()[0]


def test_seeds_as_a_count_or_as_the_seeds_themselves():
    from hand_fit_env.benchmarks.bench import seed_list
    from hand_fit_env.cli.options import parse_seeds

    assert seed_list(3) == [0, 1, 2] and seed_list([101, 100]) == [100, 101]
    assert parse_seeds("3") == 3 and parse_seeds("100,101") == [100, 101] and parse_seeds("100-103,7") == [
        100, 101, 102, 103, 7]
    for bad in ([], [1, 1], [-1]):
        with pytest.raises(ValueError):
            seed_list(bad)
    import argparse

    for bad in ("0", "a", "5-3", "1,1", "-2"):
        with pytest.raises(argparse.ArgumentTypeError):
            parse_seeds(bad)


def test_a_track_run_and_a_bench_job_share_one_record_and_one_result(tmp_path):
    pytest.importorskip("numba", reason="the [raycast] extra is part of [dev]")
    from hand_fit_env import TrackResult

    common = ["--scale", "0.25", "--backend", "raycast", "--threads", "1", "--evaluations-per-frame", "60",
              "--frames", "2"]
    assert main(["track", "--method", "pso", "--seed", "0", "--reinitialise", "auto", *common, "--no-video",
                 "--quiet", "--out", str(tmp_path / "run")]) == 0
    assert main(["bench", "--methods", "pso", "--seeds", "1", *common, "--no-plots", "--quiet",
                 "--out", str(tmp_path / "bench")]) == 0
    run = tmp_path / "run" / "estimates.npz"
    (job,) = (tmp_path / "bench" / "jobs").glob("*.npz")
    ran, benched = TrackResult.load_meta(run)["bench_job"], TrackResult.load_meta(job)["bench_job"]
    assert ran["format"] == 2 and ran == benched  # the record, the arguments given, the content digests
    np.testing.assert_array_equal(TrackResult.load(run).estimates, TrackResult.load(job).estimates)
