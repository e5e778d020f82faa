"""Nothing silently wrong: two benches on one folder, threads on one env, tampered job files, a rogue worker."""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time
from concurrent.futures import Executor, Future
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from helpers import SMALL

import hand_fit_env
from hand_fit_env.benchmarks import bench as library
from hand_fit_env.benchmarks.executors import Runner
from hand_fit_env.benchmarks.jobs import BenchJob, finished, result_path, run_job, write_output
from hand_fit_env.camera import Camera
from hand_fit_env.cli import main
from hand_fit_env.settings import CLI_DEFAULTS

ROOT = Path(__file__).resolve().parents[1]
TINY_ENV = CLI_DEFAULTS.replace(camera=Camera().scaled(0.25), backend="raycast", tessellation=None, threads=1)


def test_a_second_bench_on_a_locked_folder_is_refused_naming_the_holder(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    holder = subprocess.Popen([sys.executable, "-c", (
        "import sys, time; from pathlib import Path; from hand_fit_env.benchmarks.bench import folder_lock\n"
        "with folder_lock(Path(sys.argv[1])):\n    print('locked', flush=True); time.sleep(60)\n"), str(out)],
        stdout=subprocess.PIPE, text=True, cwd=ROOT)
    try:
        assert holder.stdout.readline().strip() == "locked"
        with pytest.raises(SystemExit):
            main(["bench", "--methods", "pso", "--seeds", "1", "--frames", "1", "--evaluations-per-frame", "60",
                  "--scale", "0.25", "--backend", "raycast", "--no-plots", "--out", str(out)])
        err = capsys.readouterr().err
        assert "is in use by another hand-fit bench" in err and f"pid {holder.pid}" in err
        assert not (out / "jobs").exists()
    finally:
        holder.kill()
        holder.wait()
    with library.folder_lock(out):  # the holder's end released it, however it ended
        pass


def test_evaluate_from_a_second_thread_while_one_scores_is_refused_and_the_first_answer_is_right():
    env = gym.make("HandFit-v0", camera=SMALL, backend="raycast", threads=1)
    try:
        env.reset(seed=0)
        base = env.unwrapped
        poses = np.repeat(base.sequence.ground_truth[:1], 4, axis=0) + np.linspace(0, 3, 4)[:, None]
        serial = base.evaluate(poses).copy()
        evaluator = base._ready_evaluator()
        inside, proceed, answers = threading.Event(), threading.Event(), []
        original = evaluator.terms

        def slow_terms(batch):
            inside.set()
            proceed.wait(10)
            return original(batch)

        evaluator.terms = slow_terms
        worker = threading.Thread(target=lambda: answers.append(base.evaluate(poses)))
        worker.start()
        assert inside.wait(10)
        with pytest.raises(RuntimeError, match="while another thread was scoring a batch"):
            base.evaluate(poses)
        proceed.set()
        worker.join(10)
        evaluator.terms = original
        np.testing.assert_array_equal(answers[0], serial)
        np.testing.assert_array_equal(base.evaluate(poses), serial)  # free again afterwards
    finally:
        env.close()


@pytest.fixture()
def one_job(tmp_path):
    job = BenchJob("pso", 0, 60, TINY_ENV, frames=2)
    write_output(tmp_path, run_job(job))
    assert finished(tmp_path, job, 2)
    return tmp_path, job


@pytest.mark.parametrize("tamper", ["nan", "three rows", "one row", "negative evaluations", "short timing"])
def test_a_tampered_job_file_is_set_aside_and_the_job_run_again(one_job, caplog, tamper):
    out, job = one_job
    path = result_path(out, job)
    result = hand_fit_env.TrackResult.load(path)
    meta = hand_fit_env.TrackResult.load_meta(path)
    if tamper == "nan":
        result.estimates[1, 3] = np.nan
    elif tamper == "negative evaluations":
        result.evaluations[0] = -1
    elif tamper == "short timing":
        timing = path.with_name(path.name.replace(".npz", ".timing.json"))
        timing.write_text(json.dumps({"wall_time_s": [0.1]}))
    else:
        keep = 3 if tamper == "three rows" else 1
        for name in ("estimates", "matching_error", "evaluations"):
            values = getattr(result, name)
            setattr(result, name, np.concatenate([values, values])[:keep] if keep > len(values) else values[:keep])
    if tamper != "short timing":
        result.save(path, timing=False, extra_meta={"bench_job": meta["bench_job"]})
    assert not finished(out, job, 2)
    assert "cannot be read" in caplog.text and ".corrupt" in caplog.text
    assert not path.exists() and path.with_name(path.name + ".corrupt").exists()


def test_a_worker_that_returns_something_else_fails_that_job_with_a_message(tmp_path, caplog):
    the_plan = library.plan(["pso"], ["paper-synthetic"], seeds=2, evaluations_per_frame=[60],
                            env=TINY_ENV, frames=1, out=tmp_path, plots=False)
    first, second = the_plan.jobs
    good = run_job(second)

    class Rogue(Executor):  # a worker that sends back something else for the first job
        def submit(self, fn, job, *args, **kwargs):
            future: Future = Future()
            future.set_result(None if job == first else good)
            return future

    outcome = library.run(the_plan, Runner(Rogue(), 2, None, "a rogue worker"))
    assert [job for job, _ in outcome.failures] == [first]
    assert "returned a NoneType, not the job's result" in str(outcome.failures[0][1])
    assert finished(tmp_path, second, 1) and not result_path(tmp_path, first).exists()
    assert f"job {first.key} failed" in caplog.text


def test_the_lock_is_free_after_a_bench_and_a_quick_second_bench_reuses_its_jobs(tmp_path, capsys):
    argv = ["bench", "--methods", "pso", "--seeds", "1", "--frames", "1", "--evaluations-per-frame", "60",
            "--scale", "0.25", "--backend", "raycast", "--threads", "1", "--no-plots", "--out", str(tmp_path)]
    assert main(argv) == 0
    start = time.perf_counter()
    assert main(argv) == 0
    assert "1 jobs: 1 already finished" in capsys.readouterr().err
    assert time.perf_counter() - start < 60


def test_list_shows_a_plugin_that_cannot_be_imported_with_its_error_and_every_other_method(tmp_path, monkeypatch,
                                                                                          capsys):
    from helpers import install_fake_plugin

    install_fake_plugin(tmp_path, monkeypatch, "broken_plug", "import not_a_module_anywhere\n",
                        "broken = broken_plug:make")
    assert main(["bench", "--list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    broken = [line for line in lines if line.startswith("broken ")]
    assert len(broken) == 1 and "cannot be loaded" in broken[0] and "not_a_module_anywhere" in broken[0]
    assert any(line.startswith("psopf-map ") for line in lines) and any(line.startswith("pso ") for line in lines)


def test_a_usage_error_is_one_line_and_no_command_shows_the_usage(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["track", "--frames", "x"])
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and err.count("\n") == 1 and "usage:" not in err
    assert "argument --frames" in err and "hand-fit track --help" in err
    with pytest.raises(SystemExit):
        main([])
    assert "usage: hand-fit" in capsys.readouterr().err


def test_a_perfect_step_is_rewarded_0_not_minus_0():
    env = gym.make("HandFit-v0", camera=SMALL, backend="raycast", threads=1)
    try:
        _, info = env.reset(seed=0)
        _, reward, *_ = env.step(info["initial_pose"])
        assert reward == 0.0 and str(reward) == "0.0"
    finally:
        env.close()


def test_a_recording_folder_sorts_tied_names_by_name_refuses_a_fifo_and_unknown_intrinsics(tmp_path, caplog):
    import os

    import cv2

    from hand_fit_env.sequences import load_recording
    from hand_fit_env.sequences.recorded import SequenceFileError

    folder = tmp_path / "rec"
    folder.mkdir()
    frame = np.full((120, 160), 700, np.uint16)
    for name, value in (("f01.png", 701), ("f1.png", 702), ("f2.png", 703)):  # f01 and f1 tie as numbers
        cv2.imwrite(str(folder / name), frame * 0 + value)
    loaded = load_recording(folder)
    assert [Path(p).name for p in loaded.files] == ["f01.png", "f1.png", "f2.png"]
    assert "no intrinsics.json; assuming the Kinect v1 camera scaled to 160 x 120" in caplog.text
    (folder / "intrinsics.json").write_text(json.dumps({"fx": 143.9, "fy": 143.9, "cx": 80, "cy": 60, "width": 160,
                                                         "height": 120, "distortion": [0.1, 0, 0, 0]}))
    with pytest.raises(SequenceFileError, match="unknown keys \\['distortion'\\].*without distortion"):
        load_recording(folder)
    (folder / "intrinsics.json").unlink()
    os.mkfifo(folder / "f3.png")
    with pytest.raises(SequenceFileError, match="not regular files"):
        load_recording(folder)


def _interrupted(argv: list[str], after: str, tmp_path: Path) -> subprocess.CompletedProcess:
    """``hand-fit argv`` in a process of its own, sent SIGINT once a stderr line holds ``after``."""
    import os
    import signal

    process = subprocess.Popen([sys.executable, "-m", "hand_fit_env", *argv], stderr=subprocess.PIPE, text=True,
                               cwd=tmp_path, env=os.environ | {"MUJOCO_GL": "egl"})
    lines = []
    for line in process.stderr:
        lines.append(line)
        if after in line:
            process.send_signal(signal.SIGINT)
            break
    rest = process.communicate(timeout=120)[1]
    return subprocess.CompletedProcess(argv, process.returncode, "", "".join(lines) + rest)


@pytest.mark.slow
def test_an_interrupted_track_says_so_in_one_line_and_keeps_the_frames_so_far_as_a_whole_run(tmp_path):
    """The frames committed before the Ctrl-C are written as a run of that many frames, whose estimates are
    those of a run asked for that many frames (and whose record is that run's)."""
    pytest.importorskip("numba", reason="the [raycast] extra is part of [dev]")
    argv = ["track", "--backend", "raycast", "--threads", "1", "--scale", "0.25", "--method", "pso",
            "--evaluations-per-frame", "3000", "--no-video"]  # 0.1 s a frame: the signal lands well before the end
    done = _interrupted([*argv, "--out", "run"], "frame 11/", tmp_path)
    assert done.returncode == 130, done.stderr
    assert "Traceback" not in done.stderr and "interrupted after" in done.stderr
    assert "frames were written whole" in done.stderr
    kept = hand_fit_env.TrackResult.load(tmp_path / "run" / "estimates.npz")
    assert 11 <= kept.num_frames < 150
    run = json.loads((tmp_path / "run" / "run.json").read_text())
    assert run["frames"] == kept.num_frames and run["interrupted"] == {"frames_asked": 150}
    assert main([*argv, "--frames", str(kept.num_frames), "--quiet", "--out", str(tmp_path / "again")]) == 0
    again = hand_fit_env.TrackResult.load(tmp_path / "again" / "estimates.npz")
    np.testing.assert_array_equal(kept.estimates, again.estimates)
    assert (hand_fit_env.TrackResult.load_meta(tmp_path / "run" / "estimates.npz")["bench_job"]["frames"]
            == kept.num_frames)


@pytest.mark.slow
def test_an_interrupted_calibration_says_so_in_one_line(tmp_path):
    pytest.importorskip("numba", reason="the [raycast] extra is part of [dev]")
    done = _interrupted(["calibrate", "--sequence", "fast-motion@shape1", "--scale", "0.25", "--threads", "1",
                         "--out", "shape.json"], "frame 1/", tmp_path)
    assert done.returncode == 130, done.stderr
    assert "interrupted while calibrating" in done.stderr and "Traceback" not in done.stderr
    assert not (tmp_path / "shape.json").exists()


def test_calibrate_refuses_more_frames_than_its_span_and_an_unwritable_out_before_it_runs(tmp_path, capsys):
    not_a_folder = tmp_path / "a-file"
    not_a_folder.write_text("")  # a folder no one can write in, even as root
    for argv, message in ((["--frames", "50", "--span", "40", "--out", str(tmp_path / "s.json")],
                           "frames 50 > span 40"),
                          (["--out", str(not_a_folder / "s.json")], "cannot write in")):
        start = time.perf_counter()
        with pytest.raises(SystemExit):
            main(["calibrate", "--scale", "0.25", "--threads", "1", *argv])
        assert message in capsys.readouterr().err and time.perf_counter() - start < 30


def _crafted_result(path: Path, kind: str, good: Path) -> None:
    """A copy of the result ``good`` at ``path``, damaged as ``kind`` says."""
    import io
    import zipfile

    members = {}
    with zipfile.ZipFile(good) as archive:
        for info in archive.infolist():
            members[info.filename] = archive.read(info)

    def array(value) -> bytes:
        buffer = io.BytesIO()
        np.lib.format.write_array(buffer, np.asarray(value), allow_pickle=False)
        return buffer.getvalue()

    if kind == "zero bytes":
        path.write_bytes(b"")
        return
    if kind == "bad header":
        data = members["estimates.npy"]
        members["estimates.npy"] = data.replace(b"'descr'", b"'descr\x00(", 1)
    elif kind == "5e9 values":
        data = members["estimates.npy"]
        start, end = data.index(b"'shape': (") + 10, data.index(b")", data.index(b"'shape': ("))
        members["estimates.npy"] = data[:start] + b"5000000000, 26" + data[end:]
    elif kind == "metadata 5":
        members["meta.npy"] = array("5")
    elif kind == "nested metadata":
        members["meta.npy"] = array("[" * 100_000 + "]" * 100_000)
    with zipfile.ZipFile(path, "w") as archive:
        for name, data in members.items():
            archive.writestr(name, data)


@pytest.mark.parametrize("kind", ["zero bytes", "bad header", "5e9 values", "metadata 5", "nested metadata"])
def test_a_crafted_result_file_is_named_as_damage_never_an_allocation_or_a_crash(one_job, tmp_path, kind):
    out, job = one_job
    crafted = tmp_path / "crafted.npz"
    _crafted_result(crafted, kind, result_path(out, job))
    with pytest.raises(hand_fit_env.results.ResultFileError, match=f"{crafted}: not a readable result file"):
        hand_fit_env.TrackResult.load(crafted)
    with pytest.raises(hand_fit_env.results.ResultFileError):
        hand_fit_env.TrackResult.load_meta(crafted)
    crafted.replace(result_path(out, job))  # in a bench folder: set aside, the job runs again
    assert not finished(out, job, 2)
    assert result_path(out, job).with_name(result_path(out, job).name + ".corrupt").exists()


def test_a_failed_job_s_traceback_is_kept_in_the_folder(tmp_path, monkeypatch, capsys):
    from helpers import install_fake_plugin

    source = ("from optimizers.pso import GaussianPSO\n\nclass Broken(GaussianPSO):\n"
              "    def tell(self, errors):\n        raise RuntimeError('broken on purpose')\n\n"
              "def make(**params):\n    return Broken(**params)\n")
    install_fake_plugin(tmp_path, monkeypatch, "broken_ask", source, "broken-ask = broken_ask:make")
    out = tmp_path / "out"
    assert main(["bench", "--methods", "broken-ask", "--seeds", "1", "--frames", "1", "--evaluations-per-frame",
                 "60", "--scale", "0.25", "--backend", "raycast", "--threads", "1", "--no-plots", "--out",
                 str(out)]) == 1
    assert "tracebacks in" in capsys.readouterr().err
    log = (out / "failures.log").read_text()
    assert "Traceback" in log and "broken on purpose" in log and "broken_ask.py" in log


def test_a_stopped_bench_s_temporary_files_go_and_a_bar_in_a_name_stays_in_its_cell(tmp_path):
    from hand_fit_env.benchmarks.report import cell

    (tmp_path / "jobs").mkdir()
    left = tmp_path / "jobs" / ".paper-synthetic__pso__e60__seed0__0123456789.abc.part.npz"
    left.write_bytes(b"half")
    from hand_fit_env.benchmarks.jobs import check_folder_format

    check_folder_format(tmp_path)  # a temporary file is not a job file of another format
    with library.folder_lock(tmp_path):
        pass
    assert not left.exists()
    assert cell("rec|1") == "rec\\|1"


def test_a_sequence_typo_is_shown_as_typed_and_a_thread_list_error_shows_threads(capsys):
    with pytest.raises(SystemExit):
        main(["track", "--sequence", "paper-synthetc", "--out", "unused-run"])
    err = capsys.readouterr().err
    assert "unknown sequence 'paper-synthetc'" in err and "did you mean 'paper-synthetic'" in err
    assert str(ROOT) not in err
    with pytest.raises(SystemExit):
        main(["speed", "--threads", "two"])
    assert "such as 1,2; got 'two'" in capsys.readouterr().err


@pytest.mark.slow
def test_a_scheduler_address_of_an_unknown_protocol_is_one_line_and_no_late_traceback(tmp_path):
    pytest.importorskip("distributed")
    import os

    done = subprocess.run([sys.executable, "-m", "hand_fit_env", "bench", "--scheduler", "foo://bar", "--methods",
                           "pso", "--seeds", "1", "--frames", "1", "--scale", "0.25", "--backend", "raycast",
                           "--out", str(tmp_path / "out")], capture_output=True, text=True, timeout=120,
                          env=os.environ | {"MUJOCO_GL": "egl"})
    assert done.returncode == 2 and "has the protocol 'foo'" in done.stderr
    assert "Traceback" not in done.stderr and done.stderr.count("\n") == 1


@pytest.mark.parametrize("gone", [EOFError, ConnectionResetError, BrokenPipeError])
def test_an_evaluation_worker_whose_parent_is_gone_ends_quietly(gone):
    from hand_fit_env.parallel import _serve

    class Pipe:
        sent: list = []

        def send(self, message):
            self.sent.append(message)

        def recv(self):
            raise gone("the parent went away")

    pipe = Pipe()
    _serve(pipe, SMALL, TINY_ENV)  # returns: no traceback, no exception
    assert pipe.sent == [("ready", None)]


HANGING = ("import time\nfrom optimizers.pso import GaussianPSO\n\nclass Hanging(GaussianPSO):\n"
           "    def tell(self, errors):\n        time.sleep(3600)  # never returns in a test's time\n\n"
           "def make(**params):\n    return Hanging(**params)\n")


@pytest.mark.slow
@pytest.mark.parametrize("jobs", ["1", "2"])
def test_a_job_that_never_returns_fails_at_the_job_timeout_and_the_others_finish(tmp_path, monkeypatch, capsys,
                                                                                 jobs):
    from helpers import install_fake_plugin, readable

    install_fake_plugin(tmp_path, monkeypatch, "hanging_plugin", HANGING, "hanging = hanging_plugin:make")
    out = tmp_path / "out"
    start = time.perf_counter()
    assert main(["bench", "--methods", "hanging,pso", "--seeds", "1", "--frames", "1", "--scale", "0.25",
                 "--evaluations-per-frame", "60", "--backend", "raycast", "--threads", "1", "--jobs", jobs,
                 "--job-timeout", "8", "--no-plots", "--out", str(out)]) == 1
    assert time.perf_counter() - start < 120
    err = readable(capsys.readouterr().err)
    assert "job paper-synthetic__hanging__e60__seed0 failed" in err and "longer than --job-timeout (8 s)" in err
    assert [readable(p.name) for p in (out / "jobs").glob("*.npz")] == ["paper-synthetic__pso__e60__seed0.npz"]


def test_a_job_still_running_past_the_stall_line_is_named_once(monkeypatch, caplog):
    watch = library._JobWatch(type("Plan", (), {"frames": {"paper-synthetic": 10}})(), None)
    job = BenchJob("pso", 0, 60, TINY_ENV, frames=1)
    future: Future = Future()
    watch.started(future)
    monkeypatch.setattr(library.time, "monotonic", lambda: time.monotonic_ns() / 1e9 + library.STALL_WARNING_S + 1)
    assert watch.overdue({future: job}, [], {}) == []
    assert watch.overdue({future: job}, [], {}) == []
    assert caplog.text.count(f"job {job.key} has run for") == 1


@pytest.mark.slow
def test_a_job_that_ends_the_bench_s_own_process_is_named_by_the_next_bench(tmp_path):
    import os

    plugin = tmp_path / "plugins"
    plugin.mkdir()
    from helpers import install_fake_plugin

    class Patch:  # install_fake_plugin's monkeypatch: the subprocesses get the folder through PYTHONPATH
        def syspath_prepend(self, path):
            pass

    install_fake_plugin(plugin, Patch(), "exiting_plugin",
                        "import os\nfrom optimizers.pso import GaussianPSO\n\nclass Exiting(GaussianPSO):\n"
                        "    def tell(self, errors):\n        os._exit(3)\n\ndef make(**params):\n"
                        "    return Exiting(**params)\n", "exiting = exiting_plugin:make")
    argv = [sys.executable, "-m", "hand_fit_env", "bench", "--seeds", "1", "--frames", "1", "--scale", "0.25",
            "--evaluations-per-frame", "60", "--backend", "raycast", "--threads", "1", "--no-plots", "--out",
            str(tmp_path / "out")]
    env = os.environ | {"MUJOCO_GL": "egl", "PYTHONPATH": f"{plugin}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    died = subprocess.run([*argv, "--methods", "exiting"], capture_output=True, text=True, timeout=300, env=env)
    assert died.returncode == 3 and "start paper-synthetic__exiting__e60__seed0" in died.stderr
    again = subprocess.run([*argv, "--methods", "pso"], capture_output=True, text=True, timeout=300, env=env)
    assert again.returncode == 0, again.stderr
    assert "ended while it ran job paper-synthetic__exiting__e60__seed0" in again.stderr


def _huge_npy(path: Path) -> None:
    """An .npy whose header claims 5e9 values and holds 16 bytes."""
    import io

    buffer = io.BytesIO()
    np.lib.format.write_array(buffer, np.zeros((2, 1), np.float64))
    data = buffer.getvalue().replace(b"(2, 1)", b"(5000000000, 1)".ljust(6), 1)
    path.write_bytes(data)


@pytest.mark.parametrize("case", ["zero-byte mask", "huge recording", "deep intrinsics", "deep shape",
                                  "long number in intrinsics", "bad utf-8 keypoint names", "zero-byte poses"])
def test_a_crafted_input_file_is_refused_naming_it(tmp_path, case):
    import cv2

    from hand_fit_env.sequences import apply_mask, load_recording
    from hand_fit_env.sequences.mask import MaskError
    from hand_fit_env.sequences.recorded import SequenceFileError
    from hand_fit_env.shape import HandShape

    folder = tmp_path / "rec"
    folder.mkdir()
    for t in range(2):
        cv2.imwrite(str(folder / f"f{t}.png"), np.full((120, 160), 700, np.uint16))
    if case == "zero-byte mask":
        (tmp_path / "mask.npy").write_bytes(b"")
        with pytest.raises(MaskError, match="mask.npy is not a readable .npy file"):
            apply_mask(load_recording(folder), tmp_path / "mask.npy")
    elif case == "huge recording":
        _huge_npy(tmp_path / "depth.npy")
        with pytest.raises(SequenceFileError, match="depth.npy: not a readable NumPy file.*claims"):
            load_recording(tmp_path / "depth.npy")
    elif case in ("deep intrinsics", "long number in intrinsics"):
        text = "[" * 100_000 + "]" * 100_000 if case == "deep intrinsics" else '{"fx": ' + "9" * 5000 + "}"
        (folder / "intrinsics.json").write_text(text)
        with pytest.raises(SequenceFileError, match="intrinsics.json: not readable JSON"):
            load_recording(folder)
    elif case == "deep shape":
        (tmp_path / "shape.json").write_text("{" + '"a":{' * 50_000 + "}" * 50_001)
        with pytest.raises(ValueError, match="shape.json: not a readable hand-shape JSON file"):
            HandShape.load(tmp_path / "shape.json")
    elif case == "bad utf-8 keypoint names":
        np.save(folder / "keypoints.npy", np.zeros((2, 1, 3)))
        (folder / "keypoints.json").write_bytes(b'{"names": ["\xff"]}')
        with pytest.raises(SequenceFileError, match="keypoints.json: keypoints need their names"):
            load_recording(folder)
    else:
        (folder / "poses.npy").write_bytes(b"")
        with pytest.raises(SequenceFileError, match="poses.npy: not a readable .npy file"):
            load_recording(folder)


def test_string_intrinsics_and_ground_truth_of_other_dof_name_the_file(tmp_path):
    from hand_fit_env.sequences import load_recording
    from hand_fit_env.sequences.recorded import SequenceFileError

    path = tmp_path / "rec.npz"
    np.savez(path, depth=np.full((2, 120, 160), 700, np.float32), intrinsics=np.array(["a", "b", "c", "d"]))
    with pytest.raises(SequenceFileError, match="rec.npz: intrinsics must be four numbers"):
        load_recording(path)
    np.savez(path, depth=np.full((2, 120, 160), 700, np.float32), poses=np.zeros((2, 20)))
    with pytest.raises(ValueError, match="rec.npz: its ground truth has 20 DOF per frame, the model has 26"):
        gym.make("HandFit-v0", sequence=str(path), backend="raycast", threads=1)
