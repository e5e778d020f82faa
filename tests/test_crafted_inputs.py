"""Every crafted input of ``scripts/crafted_inputs.py`` is refused naming its file, or read whole: none crashes,
hangs or is read wrong."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "crafted_inputs.py"
_spec = importlib.util.spec_from_file_location("scripts_crafted_inputs", SCRIPT)
crafted = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(crafted)

#: inputs that are valid however odd: frames without data, the largest 16-bit depth, a pose of another model's
#: DOF count (refused, naming the file, when an environment is made for the 26-DOF hand), depth beyond any
#: camera's range but within float32
ACCEPTED = {"good PNG folder", "good .npz", "all frames zero (no data)", "frames at 65535 mm", "poses with 20 DOF",
            ".npy int64 huge"}


@pytest.mark.parametrize("name", list(crafted.CASES))
def test_a_crafted_input_is_refused_naming_its_file_or_read_whole(name, tmp_path):
    kind, message = crafted.outcome(name, tmp_path)
    assert kind == ("accepted" if name in ACCEPTED else "refused"), message


def test_the_script_counts_what_the_cases_give(capsys):
    assert crafted.main([]) == 0
    last = capsys.readouterr().out.strip().splitlines()[-1]
    assert last == (f"{len(crafted.CASES)} crafted inputs: {len(crafted.CASES) - len(ACCEPTED)} refused cleanly, "
                    f"{len(ACCEPTED)} accepted, 0 crashing")
