"""The hand-fit command: demo, speed, and the arguments track and demo check before any work.

Recordings through the command line are in test_cli_recordings.py, --help in test_cli_help.py, bench in
test_bench.py.
"""

import importlib.util
import json
import re

import cv2
import numpy as np
import pytest
from helpers import FAST, exit_code, run_settings

from hand_fit_env import drawing
from hand_fit_env.cli import main

needs_raycast = pytest.mark.skipif(importlib.util.find_spec("numba") is None,
                                   reason="the [raycast] extra (numba) is part of [dev]")


# ---------------------------------------------------------------------------------------- demo and speed
def test_demo_is_a_preset_of_track(tmp_path, capsys):
    out = tmp_path / "demo"
    args = ["demo", "--out", str(out), "--frames", "2", "--scale", "0.25", "--evaluations-per-frame", "120"]
    assert main(args) == 0
    captured = capsys.readouterr()
    assert "joint_angle_error_deg_mean = " in captured.out
    assert "paper-synthetic: tracking 2 of 150 frames" in captured.err
    settings = json.loads((out / "run.json").read_text())
    assert settings["sequence"] == "paper-synthetic" and settings["frames"] == 2 and settings["backend"] == "egl"
    assert settings["tessellation"] == [12, 6] and settings["method"] == "psopf"
    assert not any(p.name.startswith("tracking.") for p in out.iterdir())  # no video
    strip = cv2.imread(str(out / "strip.png"))
    assert strip.shape[0] > drawing.HEADER_HEIGHT + 2 * 120  # a header above two zoomed rows
    assert main(["show", str(out), "--no-video", "--out", str(tmp_path / "again")]) == 0
    np.testing.assert_array_equal(cv2.imread(str(tmp_path / "again" / "strip.png")), strip)


def test_speed_command_reports_throughput(capsys):
    assert main(["speed", "--backends", "egl", "--batch", "16", "--repeats", "2", "--naive-poses", "4",
                 "--track-frames", "1",
                 "--evaluations-per-frame", "60", "--memory-evaluations", "32", "--scale", "0.25"]) == 0
    text = capsys.readouterr().out
    for line in ("naive mujoco.Renderer loop", "evaluate() [egl, 1 process(es), batch 16", "x the naive loop",
                 "tracking", "peak resident"):
        assert line in text
    assert re.search(r"1 frames; runs: [0-9.]+, [0-9.]+\)", text)  # the median of --repeats tracking runs


def test_speed_measures_raycast_at_each_thread_count(capsys):
    pytest.importorskip("numba", reason="the [raycast] extra is part of [dev]")
    assert main(["speed", "--backends", "raycast", "--threads", "1,2", "--batch", "16", "--repeats", "2",
                 "--naive-poses", "4", "--min-seconds", "0", "--track-frames", "1", "--evaluations-per-frame", "60",
                 "--memory-evaluations", "32", "--scale", "0.25"]) == 0
    text = capsys.readouterr().out
    for line in ("naive mujoco.Renderer loop", "evaluate() [raycast, 1 process(es), batch 16, exact primitives, "
                 "1 thread(s)]", "2 thread(s)]", "region of interest"):
        assert line in text
    assert "region of interest 160x120" not in text  # the naive loop renders EGL's region, not the full image


# --------------------------------------------------------------------------------- arguments refused
@pytest.mark.parametrize(("args", "message"), [
    (["demo", "--frames", "0"], "argument --frames: expected an integer >= 1, got 0"),
    (["fly"], "invalid choice: 'fly'"),
    (["demo", "--method", "gradient-descent"], "unknown method 'gradient-descent'"),
    (["speed", "--scale", "0.33"], "argument --scale: scale factor 0.33 gives a non-integer image size"),
])
def test_bad_arguments_exit_with_usage(args, message, capsys):
    with pytest.raises(SystemExit) as exc:
        main(args)
    assert exc.value.code == 2
    assert message in capsys.readouterr().err


def test_demo_refuses_more_frames_than_the_sequence_has_before_tracking(tmp_path, capsys):
    out = tmp_path / "demo.png"
    assert exit_code(["demo", "--frames", "1000", "--scale", "0.25", "--out", str(out)]) == 2
    captured = capsys.readouterr()
    assert "--frames 1000" in captured.err and "only 150 frames" in captured.err
    assert "tracking" not in captured.out and not out.exists()


@needs_raycast
def test_track_refuses_more_frames_than_the_sequence_has(tmp_path, capsys):
    out = tmp_path / "run"
    assert exit_code(["track", *FAST, "--scale", "0.25", "--frames", "1000", "--quiet", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "--frames 1000" in err and "paper-synthetic has only 150 frames" in err
    assert not out.exists()


@needs_raycast
def test_track_refuses_a_negative_seed_on_the_command_line(tmp_path, capsys):
    out = tmp_path / "run"
    assert exit_code(["track", *FAST, "--scale", "0.25", "--frames", "1", "--seed", "-1", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "--seed" in err and "expected an integer >= 0, got -1" in err
    assert not out.exists()


@needs_raycast
def test_track_refuses_a_method_param_the_method_does_not_take(tmp_path, capsys):
    out = tmp_path / "run"
    assert exit_code(["track", *FAST, "--scale", "0.25", "--frames", "1", "--method-param", "swarm=3",
                      "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "--method pso" in err and "--method-param" in err and "swarm" in err
    assert not out.exists()


@needs_raycast
def test_track_refuses_a_method_param_without_a_value(tmp_path, capsys):
    assert exit_code(["track", *FAST, "--frames", "1", "--method-param", "particles",
                      "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err
    assert "--method-param" in err and "expected NAME=VALUE" in err and "'particles'" in err


# ------------------------------------------------------------------------------------- what a run records
@needs_raycast
def test_track_passes_method_params_and_records_them(tmp_path):
    from hand_fit_env.results import TrackResult

    out = tmp_path / "run"
    assert main(["track", *FAST, "--scale", "0.25", "--frames", "2", "--method-param", "particles=10", "--no-video",
                 "--quiet", "--out", str(out)]) == 0
    settings = run_settings(out)
    assert settings["method"] == "pso" and settings["method_params"] == {"particles": 10}
    result = TrackResult.load(out / "estimates.npz")
    assert result.params["particles"] == 10 and result.params["iterations"] == 6  # 60 evaluations / 10
    assert result.evaluations.tolist() == [60, 60]


def test_track_with_the_raycast_backend_records_it(tmp_path):
    pytest.importorskip("numba", reason="the [raycast] extra is part of [dev]")
    import json

    out = tmp_path / "run"
    assert main(["track", "--backend", "raycast", "--threads", "1", "--frames", "2", "--scale", "0.25",
                 "--method", "pso", "--evaluations-per-frame", "60", "--no-video", "--quiet", "--out", str(out)]) == 0
    settings = json.loads((out / "run.json").read_text())
    assert (settings["backend"], settings["threads"], settings["tessellation"]) == ("raycast", 1, None)
    with pytest.raises(SystemExit):
        main(["track", "--backend", "egl", "--threads", "2", "--frames", "1", "--out", str(tmp_path / "x")])


def test_track_records_the_dropout_rim_variant_of_the_objective(tmp_path, capsys):
    pytest.importorskip("numba", reason="the [raycast] extra is part of [dev]")
    from hand_fit_env.settings import EnvSettings

    out = tmp_path / "run"
    assert main(["track", "--backend", "raycast", "--threads", "1", "--frames", "1", "--scale", "0.25",
                 "--sequence", "paper-synthetic-noisy", "--dropout-rim-px", "2", "--method", "pso",
                 "--evaluations-per-frame", "60", "--no-video", "--quiet", "--out", str(out)]) == 0
    settings = json.loads((out / "run.json").read_text())
    assert settings["dropout_rim_px"] == 2
    assert EnvSettings.from_json(settings).weights.dropout_rim_px == 2
    with pytest.raises(SystemExit):
        main(["track", "--dropout-rim-px", "-1", "--frames", "1", "--out", str(tmp_path / "x")])
    assert "--dropout-rim-px" in capsys.readouterr().err


# ------------------------------------------------------------------------------ errors without a traceback
@pytest.mark.parametrize(("args", "message"), [
    (["track", "--method", "psopf", "--evaluations-per-frame", "30"],
     "--evaluations-per-frame 30: psopf cannot run at 30 evaluations per frame: a budget of 30"),
    (["demo", "--method", "psopf", "--evaluations-per-frame", "30"], "psopf cannot run at 30 evaluations per frame"),
    (["track", "--method", "cma", "--evaluations-per-frame", "1"], "cma needs at least 2 evaluations per frame"),
    (["bench", "--methods", "psopf", "--evaluations-per-frame", "30"], "method psopf cannot run at 30 evaluations"),
])
def test_a_budget_below_one_iteration_is_a_usage_error(args, message, tmp_path, capsys):
    if "cma" in args:
        pytest.importorskip("cma", reason="the [baselines] extra is part of [dev]")
    with pytest.raises(SystemExit) as exc:
        main([*args, "--out", str(tmp_path / "out"), "--backend", "raycast"])
    assert exc.value.code == 2
    assert message in capsys.readouterr().err


@pytest.mark.parametrize("command", ["track", "bench"])
def test_a_plugin_that_cannot_be_loaded_is_named_without_a_traceback(command, tmp_path, monkeypatch, capsys):
    from helpers import install_fake_plugin

    install_fake_plugin(tmp_path, monkeypatch, "broken_plugin", "import no_such_module_anywhere\n",
                        "broken-es = broken_plugin:make")
    option = "--method" if command == "track" else "--methods"
    with pytest.raises(SystemExit) as exc:
        main([command, option, "broken-es", "--out", str(tmp_path / "out"), "--backend", "raycast"])
    err = capsys.readouterr().err
    assert exc.value.code == 2 and "Traceback" not in err
    assert "optimizer 'broken-es' from plugin " in err and "could not be loaded" in err
    assert "ModuleNotFoundError: No module named 'no_such_module_anywhere'" in err


@needs_raycast
@pytest.mark.parametrize("command", ["track", "bench"])
def test_a_full_disk_while_writing_results_is_one_line_naming_the_folder(command, tmp_path, monkeypatch, capsys):
    import errno
    from types import SimpleNamespace

    def full(*args, dir=None, **kwargs):  # every result file is written through hand_fit_env.files
        raise OSError(errno.ENOSPC, "No space left on device", str(dir))

    monkeypatch.setattr("hand_fit_env.files.tempfile", SimpleNamespace(mkstemp=full))
    out = tmp_path / "out"
    args = ["--frames", "1", "--scale", "0.25", "--backend", "raycast", "--threads", "1", "--out", str(out)]
    if command == "track":
        args = ["track", "--method", "pso", "--evaluations-per-frame", "60", "--no-video", *args]
    else:
        args = ["bench", "--methods", "pso", "--seeds", "1", "--evaluations-per-frame", "60", "--no-plots", *args]
    with pytest.raises(SystemExit) as exc:
        main(args)
    err = capsys.readouterr().err
    assert exc.value.code == 1 and "Traceback" not in err
    assert "could not write" in err and str(out) in err and "No space left on device" in err
