import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_wheel_ships_the_hand_model(tmp_path):
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(tmp_path), str(ROOT)],
        check=True,
        capture_output=True,
    )
    (wheel,) = tmp_path.glob("hand_fit_env-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    assert "hand_fit_env/assets/hand.xml" in names
    assert "hand_fit_env/render/egl.py" in names
    shipped = zipfile.ZipFile(wheel).read("hand_fit_env/assets/hand.xml")
    assert shipped == (ROOT / "assets" / "hand.xml").read_bytes()
