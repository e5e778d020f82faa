"""Settings are checked in one place: EnvSettings refuses what gym.make and the command line refuse, alike."""

from __future__ import annotations

import gymnasium as gym
import pytest

import hand_fit_env  # noqa: F401  (registers HandFit-v0)
from hand_fit_env.cli import main
from hand_fit_env.settings import CLI_DEFAULTS, EnvSettings

#: (field, bad value, its command-line spelling or None, what the message says)
BAD = [
    ("tessellation", (2, 6), "2x6", "numslices >= 3, numstacks >= 2"),
    ("tessellation", (12, 1), "12x1", "numslices >= 3, numstacks >= 2"),
    ("max_depth_mm", -5.0, "-5", "max_depth_mm"),
    ("eval_workers", 0, None, "eval_workers"),
    ("out_of_bounds", "wrap", None, "out_of_bounds must be one of"),
    ("render_mode", "ansi", None, "render_mode must be None or 'rgb_array'"),  # gym.make wraps "human"
    ("threads", 2, None, "threads applies to the 'raycast' backend"),
    ("lambda_d", -1.0, "-1", "lambda_d"),
    ("depth_scale", 1e-300, "1e-300", "depth_scale must be within"),
    ("depth_scale", 0.0, "0", "depth_scale"),
    ("dropout_rim_px", -1, "-1", "dropout_rim_px"),
]


@pytest.mark.parametrize(("field", "value", "text", "message"), BAD)
def test_a_bad_setting_is_refused_alike_by_the_settings_gym_make_and_the_command_line(
        field, value, text, message, capsys):
    with pytest.raises((ValueError, TypeError), match=message) as made:
        EnvSettings(**{field: value})
    with pytest.raises(type(made.value), match=message):
        gym.make("HandFit-v0", **{field: value})
    with pytest.raises((ValueError, TypeError), match=message):
        CLI_DEFAULTS.replace(**{field: value})  # no copy escapes the checks
    if text is not None:
        with pytest.raises(SystemExit) as exit_:
            main(["track", f"--{field.replace('_', '-')}={text}", "--frames", "1", "--out", "unused-run"])
        assert exit_.value.code == 2 and str(made.value) in capsys.readouterr().err  # the very message


def test_the_defaults_of_every_command_are_valid_settings():
    from hand_fit_env.cli.calibrate import CALIBRATE_DEFAULTS

    assert CALIBRATE_DEFAULTS.backend == "raycast" and CALIBRATE_DEFAULTS.tessellation is None
    assert CLI_DEFAULTS.tessellation == (12, 6) and EnvSettings().tessellation is None
