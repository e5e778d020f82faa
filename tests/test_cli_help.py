"""hand-fit --help and each command's --help: the commands listed, every default stated, plain text, and
bench's estimate of its default run. Only the printed help text is read.

Which options each command shares with track is in test_layout.py.
"""

from __future__ import annotations

import re

import pytest
from helpers import help_options, help_text

from hand_fit_env.cli import build_parser

COMMANDS = ("demo", "track", "show", "bench", "calibrate", "speed", "export")
#: arguments a command needs besides its options (to read its defaults with parse_args)
REQUIRED = {"show": ["run"], "export": ["bench-folder"]}
#: options that take a value but do nothing unless given, so have no default to state
NO_DEFAULT = {"bench": ("--list", "--dask-local", "--scheduler")}


def dest(option: str) -> str:
    """argparse's attribute name for a long option: ``--max-depth-mm`` -> ``max_depth_mm``."""
    return option.lstrip("-").replace("-", "_")


# ----------------------------------------------------------------------------------------- the commands
def test_help_lists_every_command(capsys):
    text = help_text(capsys, [])
    listed = re.search(r"^  \{([\w,-]+)\}$", text, re.MULTILINE)
    assert listed is not None, text
    assert sorted(listed.group(1).split(",")) == sorted(COMMANDS)
    for command in COMMANDS:
        assert re.search(rf"^    {command}\s{{2,}}\S", text, re.MULTILINE), (command, text)  # with a summary


# ------------------------------------------------------------------------------------------ the defaults
@pytest.mark.parametrize("command", COMMANDS)
def test_help_states_every_default(command, capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "200")
    options = help_options(help_text(capsys, [command]))
    defaults = vars(build_parser().parse_args([command, *REQUIRED.get(command, [])]))
    names = {option.long_name for option in options}
    for name in NO_DEFAULT.get(command, ()):  # the exceptions are options, and really have no default
        assert name in names and defaults[dest(name)] is None, (command, name)
    checked = 0
    for option in options:
        if "--help" in option.names:
            continue
        if option.takes_value:
            # every option that takes a value states its default (also where the default is None: what then)
            if option.long_name in NO_DEFAULT.get(command, ()):
                continue
        else:
            # a flag states its default where it has one that is not False
            assert dest(option.long_name) in defaults, (command, option.names)
            if defaults[dest(option.long_name)] in (None, False):
                continue
        assert "(default:" in option.text, (command, option.names, option.text)
        checked += 1
    # show's options all default to None or False; export has two that take a value
    assert checked >= {"show": 0, "export": 2}.get(command, 3), command


# ------------------------------------------------------------------------------------------- plain text
@pytest.mark.parametrize("argv", [[], *([c] for c in COMMANDS)], ids=["hand-fit", *COMMANDS])
def test_help_has_no_restructuredtext_literals(argv, capsys):
    text = help_text(capsys, argv)
    assert text.strip() and "``" not in text


# ----------------------------------------------------------------------------------- bench's estimate
def test_bench_help_estimates_the_default_run(capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "200")
    defaults = build_parser().parse_args(["bench"])
    jobs = len(defaults.methods.split(",")) * defaults.seeds
    evaluations = jobs * 150 * defaults.evaluations_per_frame[0]
    text = " ".join(help_text(capsys, ["bench"]).split())
    assert f"The defaults run {jobs} jobs" in text
    assert f"{evaluations / 1e6:.1f} million evaluations" in text
    assert "with egl on 2 cores (58 minutes measured)" in text and "--backend raycast" in text
    assert "estimate of the time left after the first job" in text
