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
