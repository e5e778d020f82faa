import cv2
import pytest

from hand_fit_env.cli import main


def test_demo_writes_a_picture(tmp_path, capsys):
    out = tmp_path / "pics" / "demo.png"
    args = ["demo", "--out", str(out), "--frames", "2", "--scale", "0.25", "--evaluations-per-frame", "120"]
    assert main(args) == 0
    image = cv2.imread(str(out))
    assert image.shape == (2 * 120, 3 * 160, 3)
    text = capsys.readouterr().out
    assert "frame   1: E = " in text and "joint-angle error" in text and "wrote" in text


def test_speed_command_reports_throughput(capsys):
    assert main(["speed", "--backends", "egl", "--batch", "16", "--repeats", "2", "--naive-poses", "4",
                 "--track-frames", "1",
                 "--evaluations-per-frame", "60", "--memory-evaluations", "32", "--scale", "0.25"]) == 0
    text = capsys.readouterr().out
    for line in ("naive mujoco.Renderer loop", "evaluate() [egl, 1 process(es), batch 16", "x the naive loop",
                 "tracking", "peak resident"):
        assert line in text


def test_bad_arguments_exit_with_usage():
    with pytest.raises(SystemExit):
        main(["demo", "--frames", "0"])
    with pytest.raises(SystemExit):
        main(["fly"])
    with pytest.raises(SystemExit):
        main(["demo", "--method", "gradient-descent"])
    with pytest.raises(SystemExit):
        main(["speed", "--scale", "0.33"])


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
