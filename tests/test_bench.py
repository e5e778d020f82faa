"""hand-fit bench: per-job files, resume, summaries, plots, executors, bad arguments."""

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import cv2
import numpy as np
import pytest
from helpers import install_fake_plugin, job_file, readable

import hand_fit_env
from hand_fit_env.benchmarks.jobs import BenchJob, job_stem
from hand_fit_env.benchmarks.report import TIMING_FIELDS
from hand_fit_env.camera import Camera
from hand_fit_env.cli import main
from hand_fit_env.settings import CLI_DEFAULTS

ROOT = Path(__file__).resolve().parents[1]
# 2 methods x 2 budgets x 2 seeds = 8 jobs of 2 frames at 160 x 120
TINY = ["--methods", "pso,psopf", "--seeds", "2", "--frames", "2", "--scale", "0.25",
        "--evaluations-per-frame", "60,120"]


def bench(out: Path, *extra: str) -> int:
    return main(["bench", *TINY, "--out", str(out), *extra])


def job_files(out: Path) -> dict[str, bytes]:
    """Each job file's bytes by its readable name (the record digest left out)."""
    return {readable(p.name): p.read_bytes() for p in sorted((out / "jobs").glob("*.npz"))}


def deterministic_rows(out: Path) -> list[dict]:
    rows = json.loads((out / "summary.json").read_text())["rows"]
    return [{k: v for k, v in r.items() if k not in TIMING_FIELDS} for r in rows]


@pytest.fixture(scope="module")
def serial_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("serial")
    assert bench(out, "--quiet") == 0
    return out


def test_every_job_has_a_file_and_the_summary_is_table_1(serial_run):
    files = job_files(serial_run)
    assert len(files) == 8
    assert "paper-synthetic__psopf__e120__seed1.npz" in files
    assert len(list((serial_run / "jobs").glob("*.timing.json"))) == 8

    rows = json.loads((serial_run / "summary.json").read_text())["rows"]
    assert [(r["method"], r["evaluations_per_frame"]) for r in rows] == [
        ("pso", 60), ("psopf", 60), ("pso", 120), ("psopf", 120)]
    # recompute one row from the per-job results
    results = [hand_fit_env.TrackResult.load(job_file(serial_run, f"paper-synthetic__psopf__e120__seed{k}"))
               for k in (0, 1)]
    means = [np.mean(r.joint_angle_error_deg) for r in results]
    maxes = [np.max(r.joint_angle_error_deg) for r in results]
    row = rows[3]
    assert row["seeds"] == 2 and row["frames"] == 2
    assert row["joint_angle_error_deg_mean"] == pytest.approx(np.mean(means), abs=1e-12)
    assert row["joint_angle_error_deg_mean_spread"] == pytest.approx(np.std(means), abs=1e-12)
    assert row["joint_angle_error_deg_max"] == pytest.approx(np.mean(maxes), abs=1e-12)
    assert row["matching_error_mean"] == pytest.approx(np.mean([np.mean(r.matching_error) for r in results]))
    assert row["evaluations_used_per_frame"] == 120 and row["evaluations_total"] == 2 * 2 * 120
    assert row["seconds_per_frame"] > 0
    assert results[0].wall_time_s is None  # timing lives in the .timing.json beside it

    with open(serial_run / "summary.csv") as handle:
        csv_rows = list(csv.DictReader(handle))
    assert len(csv_rows) == 4
    assert float(csv_rows[3]["joint_angle_error_deg_mean"]) == pytest.approx(row["joint_angle_error_deg_mean"])
    md = (serial_run / "summary.md").read_text()
    table_1 = md.split("\n\n")[0]  # the per-group table follows after a blank line
    assert table_1.count("| paper-synthetic |") == 4 and "± " in table_1


def test_plots_are_written(serial_run):
    names = sorted(p.name for p in serial_run.glob("*.png"))
    assert names == ["anytime-paper-synthetic-e120.png", "anytime-paper-synthetic-e60.png",
                     "budget_sweep-paper-synthetic.png", "ecdf-paper-synthetic-e120.png",
                     "ecdf-paper-synthetic-e60.png", "joint_error-paper-synthetic-e120.png",
                     "joint_error-paper-synthetic-e60.png", "keypoint_curve-paper-synthetic-e120.png",
                     "keypoint_curve-paper-synthetic-e60.png", "keypoint_error-paper-synthetic-e120.png",
                     "keypoint_error-paper-synthetic-e60.png", "matching_error-paper-synthetic-e120.png",
                     "matching_error-paper-synthetic-e60.png", "mean_error-paper-synthetic.png"]
    for name in names:
        image = cv2.imread(str(serial_run / name))
        assert image is not None and image.shape[0] > 100 and image.std() > 5  # a real, non-blank picture


def test_rerun_skips_finished_jobs_and_redoes_only_missing_ones(serial_run, tmp_path, capsys):
    out = tmp_path / "resume"
    (out / "jobs").mkdir(parents=True)
    for path in (serial_run / "jobs").glob("*.npz"):
        (out / "jobs" / path.name).write_bytes(path.read_bytes())
    missing = job_file(out, "paper-synthetic__pso__e60__seed1").name
    (out / "jobs" / missing).unlink()
    kept = {p.name: p.stat().st_mtime_ns for p in (out / "jobs").glob("*.npz")}
    capsys.readouterr()
    assert bench(out, "--no-plots") == 0
    assert "8 jobs: 7 already finished" in capsys.readouterr().err
    assert {p.name: p.stat().st_mtime_ns for p in (out / "jobs").glob("*.npz") if p.name != missing} == kept
    assert job_files(out) == job_files(serial_run)
    assert deterministic_rows(out) == deterministic_rows(serial_run)


def test_jobs_of_other_settings_run_apart_in_one_folder_and_are_never_reused(serial_run, tmp_path, capsys):
    out = tmp_path / "other"
    (out / "jobs").mkdir(parents=True)
    for path in (serial_run / "jobs").iterdir():
        (out / "jobs" / path.name).write_bytes(path.read_bytes())
    before = {p.name: p.read_bytes() for p in (out / "jobs").iterdir()}
    capsys.readouterr()
    assert main(["bench", *TINY[:-2], "--evaluations-per-frame", "60", "--tessellation", "default",
                 "--no-plots", "--out", str(out)]) == 0
    assert "4 jobs: 0 already finished" in capsys.readouterr().err  # the same names, other records
    assert {p.name: p.read_bytes() for p in (out / "jobs").iterdir() if p.name in before} == before
    assert len(list((out / "jobs").glob("*.npz"))) == 12
    rows = json.loads((out / "summary.json").read_text())["rows"]
    assert [(r["method"], r["evaluations_per_frame"]) for r in rows] == [("pso", 60), ("psopf", 60)]
    first = [r for r in json.loads((serial_run / "summary.json").read_text())["rows"]
             if r["evaluations_per_frame"] == 60]
    assert [r["matching_error_mean"] for r in rows] != [r["matching_error_mean"] for r in first]


def test_a_job_file_of_format_1_is_refused_naming_the_version(serial_run, tmp_path, capsys):
    out = tmp_path / "old"
    (out / "jobs").mkdir(parents=True)
    path = next((serial_run / "jobs").glob("*.npz"))
    (out / "jobs" / readable(path.name)).write_bytes(path.read_bytes())  # a name as format 1 wrote them
    with pytest.raises(SystemExit):
        bench(out, "--no-plots")
    err = capsys.readouterr().err
    assert "is a job file of format 1" in err and "reads format 2 only" in err and "fresh --out" in err


def test_a_job_file_whose_record_was_altered_is_refused_and_a_later_format_named(tmp_path):
    from hand_fit_env.benchmarks.jobs import (
        BenchJob,
        JobFormatError,
        StaleResultError,
        finished,
        result_path,
        run_job,
        write_output,
    )

    job = BenchJob("pso", 0, 60, CLI_DEFAULTS.replace(camera=Camera().scaled(0.25)), frames=1)
    write_output(tmp_path, run_job(job))
    path = result_path(tmp_path, job)
    assert finished(tmp_path, job)
    result = hand_fit_env.TrackResult.load(path)
    result.save(path, timing=False, extra_meta={"bench_job": {**job.config(), "seed": 5}})
    with pytest.raises(StaleResultError, match="another job's record.*seed=5 there, 0 now"):
        finished(tmp_path, job)
    result.save(path, timing=False, extra_meta={"bench_job": {**job.config(), "format": 3}})
    with pytest.raises(JobFormatError, match="format 3 .*reads format 2 only"):
        finished(tmp_path, job)


def damage_an_array(path: Path) -> None:
    """Flip one byte inside the estimates array of a saved result (its zip member then fails its CRC)."""
    data = bytearray(path.read_bytes())
    data[data.index(b"estimates.npy") + 200] ^= 0xFF
    path.write_bytes(bytes(data))


@pytest.mark.parametrize("damage", ["truncated", "inside an array", "timing"])
def test_a_damaged_job_file_is_set_aside_and_the_job_run_again(serial_run, tmp_path, capsys, damage):
    out = tmp_path / "damaged"
    (out / "jobs").mkdir(parents=True)
    for path in (serial_run / "jobs").iterdir():
        (out / "jobs" / path.name).write_bytes(path.read_bytes())
    bad = job_file(out, "paper-synthetic__pso__e60__seed0", ".timing.json" if damage == "timing" else ".npz")
    if damage == "truncated":
        bad.write_bytes(bad.read_bytes()[:-100])
    elif damage == "inside an array":
        damage_an_array(bad)
    else:
        bad.write_text('{"wall_time_s": [0.1, ')
    capsys.readouterr()
    assert bench(out, "--no-plots") == 0
    err = capsys.readouterr().err
    assert f"{bad} cannot be read" in err and f"kept as {bad.name}.corrupt" in err and "7 already finished" in err
    assert bad.with_name(bad.name + ".corrupt").exists()
    assert job_files(out) == job_files(serial_run)
    assert deterministic_rows(out) == deterministic_rows(serial_run)


def save_recording_of(path: Path, shift_deg: float = 0.0) -> Path:
    """Two frames of paper-synthetic at 160 x 120 saved as a PNG folder, its fingers bent by ``shift_deg``."""
    import gymnasium as gym

    from hand_fit_env import DepthSequence
    from hand_fit_env.sequences import save_png_folder

    small = Camera().scaled(0.25)
    env = gym.make("HandFit-v0", camera=small, backend="raycast", threads=1)
    try:
        truth = env.unwrapped.sequence.ground_truth[:2].copy()
        truth[:, 8] += shift_deg
        frames = np.round(np.stack([env.unwrapped.render_pose(p) for p in truth]))
    finally:
        env.close()
    return save_png_folder(DepthSequence(frames, small, truth, name=path.name), path)


def test_a_family_method_s_digest_covers_the_code_of_the_method_it_wraps(monkeypatch):
    import inspect

    from hand_fit_env.benchmarks import jobs

    before = {name: jobs.method_digest(name, {}) for name in ("prior:psopf-es", "prior:pso", "psopf-es")}
    assert before["prior:psopf-es"] != before["prior:pso"]  # the same wrapper, other inner methods
    source = inspect.getsource

    def edited(edit):  # as if refined_es.py had been edited
        def getsource(obj):
            text = source(obj)
            return edit(text) if getattr(obj, "__name__", "") == "optimizers.refined_es" else text
        return getsource

    monkeypatch.setattr(jobs.inspect, "getsource", edited(lambda text: text + "\n_EDITED = 1\n"))
    after = {name: jobs.method_digest(name, {}) for name in before}
    assert after["prior:psopf-es"] != before["prior:psopf-es"] and after["psopf-es"] != before["psopf-es"]
    assert after["prior:pso"] == before["prior:pso"]
    # a comment, a docstring, the layout: not code
    for edit in (lambda t: t + "\n# a comment\n", lambda t: t.replace('"""', '"""Reworded. ', 1),
                 lambda t: t.replace("\n\n\n", "\n\n\n\n")):
        monkeypatch.setattr(jobs.inspect, "getsource", edited(edit))
        assert jobs.method_digest("psopf-es", {}) == before["psopf-es"]


def test_recordings_of_one_folder_name_keep_their_own_jobs_and_a_changed_one_runs_again(tmp_path, capsys):
    first, second = save_recording_of(tmp_path / "a" / "rec1"), save_recording_of(tmp_path / "b" / "rec1", 25.0)
    out = tmp_path / "out"

    def run(*sequences: Path) -> dict[str, float]:
        assert main(["bench", "--methods", "pso", "--seeds", "1", "--evaluations-per-frame", "60", "--backend",
                     "raycast", "--no-plots", "--out", str(out), "--sequence", ",".join(map(str, sequences))]) == 0
        rows = json.loads((out / "summary.json").read_text())["rows"]
        return {r["sequence"]: r["joint_angle_error_deg_mean"] for r in rows}

    alone = run(first)[str(first)]
    both = run(first, second)
    assert len(list((out / "jobs").glob("rec1-*.npz"))) == 2
    assert both[str(first)] == alone and both[str(second)] != alone  # each scored on its own data
    capsys.readouterr()
    save_recording_of(first, 10.0)  # changed in place: its job runs again, the other's is reused
    again = run(first, second)
    err = capsys.readouterr().err
    assert "2 jobs: 1 already finished" in err and "the sequence changed" in err
    assert again[str(second)] == both[str(second)] and again[str(first)] != alone


@pytest.mark.slow
def test_local_processes_and_dask_give_byte_identical_jobs(serial_run, tmp_path):
    pytest.importorskip("distributed", reason="the [dask] extra is part of [dev]; CI installs it")
    for name, extra in (("processes", ["--jobs", "2"]), ("dask", ["--dask-local", "2"])):
        out = tmp_path / name
        assert bench(out, "--quiet", "--no-plots", *extra) == 0, name
        assert job_files(out) == job_files(serial_run), name
        assert deterministic_rows(out) == deterministic_rows(serial_run), name


@pytest.mark.slow
def test_an_interrupted_bench_resumes_where_it_stopped(serial_run, tmp_path):
    out = tmp_path / "killed"
    command = [sys.executable, "-m", "hand_fit_env", "bench", *TINY, "--out", str(out), "--no-plots"]
    env = {**os.environ, "MUJOCO_GL": "egl", "PYTHONPATH": str(ROOT)}
    # SIGINT at its default, so that the child's Python turns it into KeyboardInterrupt even where this run
    # was started in the background (a shell's `cmd &` starts it ignored, and children inherit that)
    process = subprocess.Popen(command, env=env, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 120
    while not list((out / "jobs").glob("*.npz")) and time.monotonic() < deadline and process.poll() is None:
        time.sleep(0.05)
    process.send_signal(signal.SIGINT)
    _, err = process.communicate(timeout=60)
    done = len(job_files(out))
    assert process.returncode == 130 and 1 <= done < 8, err
    assert "rerun the same command" in err
    assert not list((out / "jobs").glob("*.part"))  # no half-written file left behind

    rerun = subprocess.run(command, env=env, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert rerun.returncode == 0, rerun.stderr
    assert f"8 jobs: {done} already finished" in rerun.stderr
    assert job_files(out) == job_files(serial_run)
    assert deterministic_rows(out) == deterministic_rows(serial_run)


@pytest.mark.parametrize(("args", "message"), [
    (["--methods", "pso,nope"], "unknown ['nope']"),
    (["--methods", ""], "unknown empty list"),
    (["--sequence", "no-such-sequence"], "unknown sequence"),
    (["--frames", "151"], "has only 150 frames"),
    (["--frames", "0"], "argument --frames: expected an integer >= 1, got 0"),
    (["--evaluations-per-frame", "0"], "evaluations_per_frame must be an integer >= 1, got 0"),
    (["--evaluations-per-frame", "60,60"], "must be distinct integers >= 1"),
    (["--evaluations-per-frame", "abc"], "comma-separated integers"),
    (["--methods", "pso", "--evaluations-per-frame", "30"], "less than one iteration"),
    (["--seeds", "0"], "argument --seeds: expected a count such as 3, or seeds such as 100,101"),
    (["--jobs", "0"], "argument --jobs: expected an integer >= 1, got 0"),
    (["--method-param", "particles"], "expected NAME=VALUE"),
    (["--methods", "pso", "--method-param", "particles=0"], "particles must be an integer >= 1"),
    (["--methods", "pso", "--method-param", "swarm=3"], "unexpected keyword argument 'swarm'"),
    (["--methods", "pso", "--reference", "psopf"], "reference psopf: not among the methods pso"),
    (["--scale", "0.33"], "--scale"),
])
def test_bad_arguments_fail_before_any_work(args, message, tmp_path, capsys):
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as exc:
        main(["bench", "--out", str(out), "--seeds", "1", *args])
    assert exc.value.code == 2
    assert message in capsys.readouterr().err
    assert not (out / "jobs").exists()


def test_unwritable_out_and_unreachable_scheduler_fail_fast(tmp_path, capsys):
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    with pytest.raises(SystemExit):
        main(["bench", "--out", str(blocker / "sub"), "--seeds", "1"])
    assert "not a writable folder" in capsys.readouterr().err
    pytest.importorskip("distributed", reason="the [dask] extra is part of [dev]; CI installs it")
    started = time.monotonic()
    with pytest.raises(SystemExit):
        main(["bench", "--out", str(tmp_path / "o"), "--seeds", "1", "--scheduler", "tcp://127.0.0.1:9"])
    assert "cannot reach the Dask scheduler at 'tcp://127.0.0.1:9'" in capsys.readouterr().err
    assert time.monotonic() - started < 60
    assert not list((tmp_path / "o").glob("jobs/*"))


def test_list_shows_registered_and_plugin_optimizers(tmp_path, monkeypatch, capsys):
    install_fake_plugin(tmp_path, monkeypatch, "bench_plugin",
                        "from optimizers.pso import GaussianPSO\n"
                        "class TinyPSO(GaussianPSO):\n    '''A tiny swarm from a plugin.'''\n"
                        "def make(**params):\n    return TinyPSO(particles=7, **params)\n",
                        "tiny-pso = bench_plugin:make")
    assert main(["bench", "--list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    by_name = {line.split()[0]: line for line in lines}
    assert {"pf", "pso", "psopf", "tiny-pso"} <= set(by_name)
    assert "A tiny swarm from a plugin." in by_name["tiny-pso"] and "plugin bench-plugin" in by_name["tiny-pso"]
    assert "particle filter" in by_name["pf"] and "[registered]" in by_name["pf"]
    assert "ablation" in by_name["psopf-sa"] and by_name["psopf-sa"] != by_name["psopf-pr"].replace("-pr", "-sa")


def test_bench_runs_on_a_recorded_sequence(tmp_path, hand, renderer):
    from hand_fit_env import DepthSequence, SyntheticSequence
    from hand_fit_env.sequences import save_npz

    frames = SyntheticSequence.paper(hand).render(renderer)  # 160 x 120, with ground truth
    path = save_npz(DepthSequence(frames.frames[:2], frames.camera, frames.ground_truth[:2]), tmp_path / "rec.npz")
    out = tmp_path / "out"
    assert main(["bench", "--methods", "pso", "--seeds", "1", "--evaluations-per-frame", "60", "--sequence",
                 str(path), "--out", str(out), "--quiet", "--no-plots"]) == 0
    rows = json.loads((out / "summary.json").read_text())["rows"]
    assert rows[0]["sequence"] == str(path) and rows[0]["frames"] == 2 and rows[0]["joint_angle_error_deg_mean"] >= 0
    from hand_fit_env.benchmarks.jobs import sequence_stem

    assert job_file(out, f"{sequence_stem(str(path))}__pso__e60__seed0").exists()
    assert sequence_stem(str(path)).startswith("rec.npz-")


def test_raycast_jobs_record_their_backend_and_other_backends_run_apart(tmp_path):
    pytest.importorskip("numba", reason="the [raycast] extra is part of [dev]")
    out = tmp_path / "raycast"
    small = ["bench", "--methods", "pso", "--seeds", "1", "--frames", "2", "--scale", "0.25",
             "--evaluations-per-frame", "60", "--no-plots", "--quiet", "--out", str(out)]
    assert main([*small, "--backend", "raycast", "--threads", "1"]) == 0
    meta = hand_fit_env.TrackResult.load_meta(job_file(out, "paper-synthetic__pso__e60__seed0"))
    assert meta["bench_job"]["backend"] == "raycast" and meta["bench_job"]["tessellation"] is None
    assert "threads" not in meta["bench_job"]  # speed only: results do not depend on it
    summary = json.loads((out / "summary.json").read_text())
    assert summary["bench"]["backend"] == "raycast" and [r["backend"] for r in summary["rows"]] == ["raycast"]
    assert "| raycast |" in (out / "summary.md").read_text()
    assert main([*small, "--backend", "raycast", "--threads", "2"]) == 0  # threads: the same job, reused
    assert len(list((out / "jobs").glob("*.npz"))) == 1
    assert main([*small, "--backend", "egl"]) == 0  # an EGL bench into the same folder: its own job beside it
    assert len(list((out / "jobs").glob("*.npz"))) == 2
    assert [r["backend"] for r in json.loads((out / "summary.json").read_text())["rows"]] == ["egl"]
    with pytest.raises(SystemExit):
        main([*small, "--backend", "egl", "--threads", "2"])  # threads are raycast's


# ------------------------------------------------------- the log without a terminal; job file names and modes
def test_bench_log_without_a_terminal_plan_estimate_and_file_modes(tmp_path, capsys):
    pytest.importorskip("numba", reason="the [raycast] extra is part of [dev]")
    out = tmp_path / "bench"
    mask = os.umask(0o002)  # a group-writable umask: files must follow it (0o664), not be 0o600
    try:
        assert main(["bench", "--backend", "raycast", "--threads", "1", "--methods", "pso", "--seeds", "2",
                     "--frames", "2", "--evaluations-per-frame", "60", "--no-plots", "--out", str(out)]) == 0
    finally:
        os.umask(mask)
    captured = capsys.readouterr()
    assert "\x1b[" not in captured.err and "\x1b[" not in captured.out and "\r" not in captured.err
    err = captured.err.splitlines()
    keys = ["paper-synthetic__pso__e60__seed0", "paper-synthetic__pso__e60__seed1"]
    done = [line for line in err if line.startswith("done ")]
    assert sorted(readable(line.split(":")[0]) for line in done) == [f"done {key}" for key in keys], err
    plan = [i for i, line in enumerate(err) if line.startswith("2 jobs: 0 already finished in ")]
    assert len(plan) == 1 and "2 to run (4 frames, 240 evaluations)" in err[plan[0]], err
    assert plan[0] < min(err.index(line) for line in done)
    estimate = [line for line in err if line.startswith("about ") and " left for " in line]
    assert len(estimate) == 1 and "left for 1 jobs" in estimate[0], err
    assert err.index(estimate[0]) > err.index(done[0])

    summary_mode = os.stat(out / "summary.csv").st_mode & 0o777
    assert summary_mode == 0o664
    files = sorted((out / "jobs").iterdir())
    assert [readable(f.name) for f in files] == sorted(f"{key}{suffix}" for key in keys
                                                       for suffix in (".npz", ".timing.json"))
    assert {f.name: os.stat(f).st_mode & 0o777 for f in files} == {f.name: summary_mode for f in files}

    # rerun: everything is finished, no estimate
    assert main(["bench", "--backend", "raycast", "--threads", "1", "--methods", "pso", "--seeds", "2",
                 "--frames", "2", "--evaluations-per-frame", "60", "--no-plots", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "2 jobs: 2 already finished" in err and "0 to run (0 frames, 0 evaluations)" in err
    assert " left for " not in err and "done " not in err


def test_bench_job_files_of_a_family_method_have_no_colon(tmp_path, capsys):
    pytest.importorskip("numba", reason="the [raycast] extra is part of [dev]")
    pytest.importorskip("nevergrad")
    out = tmp_path / "bench"
    assert main(["bench", "--backend", "raycast", "--threads", "1", "--methods", "ng:OnePlusOne", "--seeds", "1",
                 "--frames", "1", "--evaluations-per-frame", "60", "--no-plots", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    names = sorted(readable(f.name) for f in (out / "jobs").iterdir())
    assert names == ["paper-synthetic__ng_OnePlusOne__e60__seed0.npz",
                     "paper-synthetic__ng_OnePlusOne__e60__seed0.timing.json"]
    assert not any(":" in name for name in names)
    assert "1 jobs: 0 already finished" in err and " left for " not in err  # nothing left to estimate
    assert f"{job_stem('paper-synthetic', 'ng:OnePlusOne', 60, 0)}.npz" == names[0]  # what scripts read back
    assert job_stem("fast-motion@shape1-noisy", "prior:psopf-es", 1800, 3, "calibrated") == (
        "fast-motion_shape1-noisy__calibrated__prior_psopf-es__e1800__seed3")


# ------------------------------------------------------------------- signals and dying workers (Linux /proc)
LONG = ["bench", "--methods", "pso", "--seeds", "4", "--frames", "60", "--scale", "0.5", "--evaluations-per-frame",
        "1800", "--backend", "raycast", "--threads", "1", "--jobs", "2", "--no-plots"]


def children_of(pid: int) -> list[int]:
    """The live descendants of ``pid`` (from /proc)."""
    kids = []
    for entry in Path("/proc").iterdir():
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            continue
        if fields[1] == str(pid) and fields[0] != "Z":
            kids.append(int(entry.name))
    return kids + [grandchild for kid in kids for grandchild in children_of(kid)]


def alive(pid: int) -> bool:
    try:
        return (Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]) != "Z"
    except OSError:
        return False


def alive_after(pids: list[int], seconds: float) -> list[int]:
    """Those of ``pids`` still alive after waiting up to ``seconds`` for all of them to exit."""
    deadline = time.monotonic() + seconds
    while any(alive(pid) for pid in pids) and time.monotonic() < deadline:
        time.sleep(0.1)
    return [pid for pid in pids if alive(pid)]


# `hand-fit` with SIGTERM and SIGHUP at their defaults, whatever this test run inherited (under `nohup` SIGHUP is
# ignored, and a bench keeps an ignored signal ignored); set in the child itself, not by a preexec_fn, which is
# unsafe in a process with threads
DEFAULT_STOP_SIGNALS = ("import runpy, signal, sys; signal.signal(signal.SIGTERM, signal.SIG_DFL); "
                        "signal.signal(signal.SIGHUP, signal.SIG_DFL); sys.argv = ['hand-fit', *sys.argv[1:]]; "
                        "runpy.run_module('hand_fit_env', run_name='__main__')")


def start_long_bench(out: Path) -> tuple[subprocess.Popen, list[int]]:
    """A 2-process bench in its own process, once its pool workers run; returns it and its descendants."""
    env = {**os.environ, "MUJOCO_GL": "egl", "PYTHONPATH": str(ROOT)}
    process = subprocess.Popen([sys.executable, "-c", DEFAULT_STOP_SIGNALS, *LONG, "--out", str(out)], env=env,
                               cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while len(children_of(process.pid)) < 3 and time.monotonic() < deadline:  # 2 workers, the resource tracker
        time.sleep(0.1)
    time.sleep(2.0)  # the workers are tracking
    return process, children_of(process.pid)


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads processes from /proc")
@pytest.mark.parametrize("stop", ["SIGTERM", "SIGHUP", "SIGKILL"])
def test_a_stopped_bench_leaves_no_process_behind(tmp_path, stop):
    process, children = start_long_bench(tmp_path / "out")
    assert len(children) >= 3
    process.send_signal(getattr(signal, stop))
    _, err = process.communicate(timeout=60)
    if stop != "SIGKILL":  # like Ctrl-C: the finished jobs are kept, the message says how to go on
        assert process.returncode == 130 and "rerun the same command" in err, err
    assert not alive_after(children, 10.0)


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads processes from /proc")
def test_the_progress_manager_exits_with_a_killed_parent(tmp_path):
    script = ("import time\n"
              "from hand_fit_env.benchmarks.executors import open_runner\n"
              "with open_runner(2, frame_progress=lambda *a: None) as runner:\n"
              "    futures = [runner.executor.submit(time.sleep, 60) for _ in range(2)]\n"
              "    time.sleep(60)\n")
    process = subprocess.Popen([sys.executable, "-c", script], cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)})
    deadline = time.monotonic() + 30
    while len(children_of(process.pid)) < 4 and time.monotonic() < deadline:  # Manager, tracker, 2 workers
        time.sleep(0.1)
    children = children_of(process.pid)
    assert len(children) >= 4
    process.kill()
    process.wait(timeout=10)
    assert not alive_after(children, 10.0)


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads processes from /proc")
def test_jobs_of_a_worker_that_died_run_again_on_a_fresh_pool(tmp_path):
    out = tmp_path / "out"
    process, children = start_long_bench(out)
    workers = [pid for pid in children if "spawn_main" in Path(f"/proc/{pid}/cmdline").read_text()]
    os.kill(workers[0], signal.SIGKILL)
    _, err = process.communicate(timeout=300)
    assert process.returncode == 0, err
    assert "a worker process died; running its" in err and "lost jobs again on a fresh pool" in err
    assert len(job_files(out)) == 4 and "BrokenProcessPool" not in err


def test_a_dask_cluster_without_workers_says_so_and_when_they_are_back(caplog):
    from hand_fit_env.benchmarks import executors

    class Client:
        workers: dict = {}

        def nthreads(self):
            return self.workers

    clock = iter(float(t) for t in range(0, 1000, 5))
    client = Client()
    watch = executors._WorkerWatch(client, "Dask scheduler tcp://h:8786", "tcp://h:8786", every_s=1, repeat_s=60,
                                   clock=lambda: next(clock))
    with caplog.at_level("INFO", logger="hand_fit_env.benchmarks.executors"):
        watch()  # t = 0: no worker
        watch()  # t = 5: said already, not again within repeat_s
        client.workers = {"w1": 1}
        watch()
    messages = [r.getMessage() for r in caplog.records]
    assert len(messages) == 2
    assert "no Dask worker is connected to the Dask scheduler tcp://h:8786" in messages[0]
    assert "dask worker tcp://h:8786" in messages[0] and "worker(s) connected again" in messages[1]


def test_the_time_left_counts_each_method_at_its_own_speed_and_an_untimed_one_at_the_slowest(caplog):
    from hand_fit_env.benchmarks.bench import _log_time_left
    from hand_fit_env.benchmarks.executors import InlineExecutor, Runner

    env = CLI_DEFAULTS.replace(sequence="paper-synthetic")
    plan = SimpleNamespace(frames={"paper-synthetic": 100})
    left = [BenchJob("pso", 1, 60, env), BenchJob("ng:NGOpt", 0, 60, env), BenchJob("ng:NGOpt", 1, 60, env)]
    runner = Runner(InlineExecutor(), 2, None, "2 local processes")
    with caplog.at_level("INFO", logger="hand_fit_env.benchmarks.bench"):
        _log_time_left(plan, runner, left, {("pso", 60): 0.1})  # NGOpt not timed: counted at pso's 0.1 s
        _log_time_left(plan, runner, left[1:], {("pso", 60): 0.1, ("ng:NGOpt", 60): 1.2})
    first, second = (r.getMessage() for r in caplog.records)
    assert first.startswith("about 15 s left for 3 jobs, 2 at a time")
    assert "counted at the slowest: ng:NGOpt@60" in first
    assert second.startswith("about 2 min left for 2 jobs") and "not yet timed" not in second  # 2 x 100 x 1.2 / 2


def test_each_method_keeps_its_colour_and_plot_titles_name_the_backend(tmp_path, monkeypatch):
    pytest.importorskip("matplotlib")
    from matplotlib.axes import Axes

    from hand_fit_env.benchmarks import plots

    assert plots.method_colour("psopf") == plots.METHOD_COLOURS["psopf"]
    assert len(set(plots.METHOD_COLOURS.values())) == len(plots.METHOD_COLOURS)
    assert plots.method_colour("my-es") == plots.method_colour("my-es")  # by name, not by plotting order
    titles, colours = [], {}
    original_plot = Axes.plot
    monkeypatch.setattr(Axes, "set_title", lambda self, text, **kw: titles.append(text))

    def plot(self, *args, label=None, color=None, **kwargs):
        colours[str(label).split(" (")[0]] = color
        return original_plot(self, *args, label=label, color=color, **kwargs)

    monkeypatch.setattr(Axes, "plot", plot)
    out = tmp_path / "out"
    assert main(["bench", "--methods", "psopf,pso", "--seeds", "1", "--frames", "2", "--scale", "0.25",
                 "--evaluations-per-frame", "60", "--backend", "raycast", "--threads", "1", "--quiet",
                 "--out", str(out)]) == 0
    assert titles and all(title.startswith("paper-synthetic (raycast)") for title in titles), titles
    assert colours["psopf"] == plots.METHOD_COLOURS["psopf"] and colours["pso"] == plots.METHOD_COLOURS["pso"]


@pytest.mark.slow
def test_a_job_that_kills_its_worker_fails_alone_and_the_others_finish(tmp_path, monkeypatch, capsys):
    install_fake_plugin(tmp_path, monkeypatch, "deadly_plugin",
                        "import os, signal\n"
                        "from optimizers.pso import GaussianPSO\n"
                        "class Deadly(GaussianPSO):\n"
                        "    def tell(self, errors):\n"
                        "        os.kill(os.getpid(), signal.SIGKILL)  # the worker process dies at once\n"
                        "def make(**params):\n    return Deadly(**params)\n",
                        "deadly = deadly_plugin:make")
    out = tmp_path / "out"
    assert main(["bench", "--methods", "pso,deadly", "--seeds", "2", "--frames", "2", "--scale", "0.25",
                 "--evaluations-per-frame", "60", "--backend", "raycast", "--threads", "1", "--jobs", "2",
                 "--no-plots", "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert "a worker process died; running its" in err and "one at a time (lost before)" in err
    for seed in (0, 1):
        assert f"job paper-synthetic__deadly__e60__seed{seed} failed: its worker process died while it ran alone" in \
            readable(err)
    assert sorted(job_files(out)) == ["paper-synthetic__pso__e60__seed0.npz", "paper-synthetic__pso__e60__seed1.npz"]
