import cv2
import pytest

from hand_fit_env.cli import main


def test_demo_writes_a_picture(tmp_path, capsys):
    out = tmp_path / "pics" / "demo.png"
    assert main(["demo", "--out", str(out), "--frames", "2", "--scale", "0.25"]) == 0
    image = cv2.imread(str(out))
    assert image.shape == (2 * 120, 3 * 160, 3)
    text = capsys.readouterr().out
    assert "E(ground truth) = 0.0000" in text and "wrote" in text


def test_speed_command_reports_throughput(capsys):
    assert main(["speed", "--batch", "16", "--repeats", "2", "--scale", "0.25"]) == 0
    assert "evaluations/s" in capsys.readouterr().out


def test_bad_arguments_exit_with_usage():
    with pytest.raises(SystemExit):
        main(["demo", "--frames", "0"])
    with pytest.raises(SystemExit):
        main(["fly"])
