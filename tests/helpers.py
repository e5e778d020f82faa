"""Helpers the tests share: the small camera, a fake installed plugin, a cheap analytic environment, and
running the ``hand-fit`` command.

``AnalyticEnv`` is a stand-in for HandFit-v0 with the same interface, a quadratic objective and
no rendering.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from gymnasium import spaces

from hand_fit_env import Camera
from hand_fit_env.cli import main

SMALL = Camera().scaled(0.25)  # 160 x 120: fast, still resolves the fingers


def install_fake_plugin(folder, monkeypatch, module: str, source: str, entry: str) -> None:
    """Make ``module`` (with ``source``) importable from ``folder`` and declare it as an installed
    distribution with the optimizer entry point ``entry`` (e.g. ``"tiny-pso = mod:make"``)."""
    (folder / f"{module}.py").write_text(source)
    dist = folder / f"{module}-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {module.replace('_', '-')}\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text(f"[hand_fit_env.optimizers]\n{entry}\n")
    monkeypatch.syspath_prepend(str(folder))


DIM = 8
FINGERS = np.arange(2, DIM)


class AnalyticEnv:
    """Tracks a moving target; ``E(x) = sum(((x - target_t) / 10)^2)``, joint error on the finger DOF."""

    def __init__(self, frames: int = 5, speed: float = 2.0, dim: int = DIM) -> None:
        self.dim = dim
        lower, upper = np.full(dim, -50.0), np.full(dim, 50.0)
        self.action_space = spaces.Box(lower, upper, dtype=np.float64)
        self.model = SimpleNamespace(finger_dofs=np.arange(2, dim), dof_names=tuple(f"q{i}" for i in range(dim)))
        steps = np.arange(frames)[:, None] * speed
        self.targets = np.clip(np.linspace(-20.0, 20.0, dim) + steps * np.cos(np.arange(dim)), lower, upper)
        self.sequence = SimpleNamespace(name="analytic")
        self.evaluated = []
        self._t = 0

    @property
    def unwrapped(self) -> AnalyticEnv:
        return self

    @property
    def num_frames(self) -> int:
        return self.targets.shape[0]

    def reset(self, seed=None, options=None):
        self._t = 0
        self.evaluated = []
        return {}, {"initial_pose": self.targets[0].copy()}

    def errors(self, poses: np.ndarray) -> np.ndarray:
        return np.sum(((poses - self.targets[self._t]) / 10.0) ** 2, axis=1)

    def evaluate(self, poses: np.ndarray) -> np.ndarray:
        poses = np.asarray(poses, dtype=np.float64)
        self.evaluated.append(poses.copy())
        return self.errors(poses)

    def step(self, pose):
        e = float(self.errors(np.asarray(pose)[None])[0])
        joint = float(np.mean(np.abs(pose[2:] - self.targets[self._t][2:])))
        info = {"matching_error": e, "joint_angle_error_deg": joint, "frame": self._t}
        self._t += 1
        terminated = self._t >= self.num_frames
        self._t = min(self._t, self.num_frames - 1)
        return {}, -e, terminated, False, info


def space_of(env: AnalyticEnv):
    """The :class:`optimizers.SearchSpace` ``track`` gives an optimizer on ``env``."""
    from optimizers import SearchSpace

    return SearchSpace(env.action_space.low, env.action_space.high, env.model.dof_names, env.model.finger_dofs)


# ----------------------------------------------------------------------------- the hand-fit command
#: track options for a quick run: the ray caster on one thread, pso, 60 evaluations per frame
FAST = ["--backend", "raycast", "--threads", "1", "--method", "pso", "--evaluations-per-frame", "60"]
#: frames of the ``paper_frames`` fixture (conftest.py)
RECORDED_FRAMES = 4


def exit_code(argv: list[str]) -> int:
    """The code of the SystemExit that ``hand-fit argv`` raises (a usage error: 2)."""
    with pytest.raises(SystemExit) as exc:
        main(argv)
    return exc.value.code


def run_settings(run: Path) -> dict:
    """The ``run.json`` of a run folder written by ``hand-fit track``."""
    return json.loads((Path(run) / "run.json").read_text())


def help_text(capsys, argv: list[str]) -> str:
    """What ``hand-fit argv --help`` prints (it exits with 0)."""
    with pytest.raises(SystemExit) as exc:
        main([*argv, "--help"])
    assert exc.value.code == 0
    return capsys.readouterr().out


@dataclass(frozen=True)
class HelpOption:
    """One option as ``--help`` lists it: ``names`` (e.g. ``("-h", "--help")``), whether it takes a value (a
    metavar follows its name), the heading of its group (e.g. ``"options"``) and ``text``, its entry's lines
    (the option's line and the deeper-indented help lines after it) joined by single spaces."""

    names: tuple[str, ...]
    takes_value: bool
    group: str
    text: str

    @property
    def long_name(self) -> str:
        """The first ``--name`` (else the first name)."""
        return next((name for name in self.names if name.startswith("--")), self.names[0])


def help_options(text: str) -> list[HelpOption]:
    """The options of an argparse ``--help`` text, in order: an entry starts with a line of two spaces and
    ``-``; its help follows after two or more spaces or on deeper-indented lines; group headings are
    unindented lines that end with ``:``."""
    options: list[HelpOption] = []
    group, entry = "", None

    def close() -> None:
        if entry is not None:
            invocation = re.split(r"\s{2,}", entry[0].strip(), maxsplit=1)[0]
            parts = [part.split() for part in invocation.split(", ")]
            options.append(HelpOption(tuple(part[0] for part in parts), any(len(part) > 1 for part in parts), group,
                                      " ".join(line.strip() for line in entry)))

    for line in text.splitlines():
        if entry is not None and line.startswith("   "):
            entry.append(line)
            continue
        close()
        entry = None
        if line.startswith("  -"):
            entry = [line]
        elif line and not line[0].isspace() and line.endswith(":"):
            group = line[:-1]
    close()
    return options


def readable(name: str) -> str:
    """A bench job file's name (or key) without its record digest: ``a__pso__e60__seed0__3f2a0c19be.npz`` ->
    ``a__pso__e60__seed0.npz``."""
    import re

    return re.sub(r"__[0-9a-f]{10}(?=\.|$|\s|:)", "", name)


def job_file(out, stem: str, suffix: str = ".npz"):
    """The one file ``out/jobs/<stem>__<digest><suffix>`` (a bench job's, found by its readable stem)."""
    found = sorted((out / "jobs").glob(f"{stem}__??????????{suffix}"))
    assert len(found) == 1, f"{stem}: {[p.name for p in found]}"
    return found[0]
