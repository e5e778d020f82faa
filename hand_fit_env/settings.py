"""One description of the environment a command works on, and the one factory that builds it.

``hand-fit track``/``demo`` (from the command line), ``hand-fit show`` (from ``run.json``),
a ``hand-fit bench`` job (:meth:`~hand_fit_env.benchmarks.jobs.BenchJob.env_settings`) and
``hand-fit speed`` all describe their environment as an :class:`EnvSettings` and build it with
:meth:`EnvSettings.make_env`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from typing import Any


@dataclass(frozen=True)
class EnvSettings:
    """How to build a ``HandFit-v0`` environment from names and numbers (JSON-friendly).

    Attributes:
        sequence: a suite name or a recording (a path; ``nyu:``/``mm16:`` prefixes as for
            :func:`~hand_fit_env.sequences.make_sequence`).
        scale: image scale of the 640x480 Kinect camera for synthetic sequences; ``None`` where the
            sequence brings its own camera (a recording).
        backend: ``"egl"``, ``"warp"`` or ``"raycast"``.
        tessellation: EGL's primitive meshes ``(slices, stacks)``, ``None`` for the model's own; the
            ray-tracing backends draw exact primitives and need ``None``.
        threads: raycast threads per process (``None``: all cores).
        eval_workers: processes that score each batch (the environment's ``workers``).
        segment_band_mm: the segmentation band (``"auto"``: 150 mm for recordings, none for synthetic).
        max_depth_mm: farther observed pixels are no data.
        depth_scale: recordings: millimetres per stored depth unit (``None``: the recording's own).
        mask: recordings: a mask file applied to every frame (:func:`~hand_fit_env.runs.apply_mask`).
    """

    sequence: str = "paper-synthetic"
    scale: float | None = 0.5
    backend: str = "egl"
    tessellation: tuple[int, int] | None = (12, 6)
    threads: int | None = None
    eval_workers: int = 1
    segment_band_mm: float | str | None = "auto"
    max_depth_mm: float = 2000.0
    depth_scale: float | None = None
    mask: str | None = None

    def __post_init__(self) -> None:
        if self.tessellation is not None:
            object.__setattr__(self, "tessellation", tuple(int(v) for v in self.tessellation))

    def to_json(self) -> dict[str, Any]:
        """The settings as a JSON-friendly dict (``run.json``)."""
        data = asdict(self)
        data["tessellation"] = list(self.tessellation) if self.tessellation else None
        return data

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> EnvSettings:
        """Settings from a dict such as ``run.json`` (keys that are not settings are ignored; missing
        ones take their defaults, as in runs written before they existed)."""
        names = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in data.items() if k in names})

    def load_sequence(self, model: Any):
        """The sequence these settings name, for ``model``, with the mask applied."""
        from hand_fit_env.runs import apply_mask
        from hand_fit_env.sequences import make_sequence

        sequence = make_sequence(self.sequence, model, depth_scale=self.depth_scale)
        return apply_mask(sequence, self.mask) if self.mask else sequence

    def make_env(self, sequence: Any = None, **gym_kwargs: Any):
        """``gym.make("HandFit-v0", ...)`` for these settings; ``sequence``, if given, is the already
        loaded :meth:`load_sequence` (a recording is then not read again). ``gym_kwargs`` go to
        ``gym.make`` too (``max_episode_steps``, ``render_mode``, ...)."""
        import gymnasium as gym

        import hand_fit_env  # noqa: F401  (registers HandFit-v0)
        from hand_fit_env.camera import Camera
        from hand_fit_env.model import HandModel

        if sequence is None:
            sequence = self.load_sequence(HandModel())
        camera = None if sequence.camera is not None else Camera().scaled(0.5 if self.scale is None else self.scale)
        return gym.make("HandFit-v0", sequence=sequence, camera=camera, tessellation=self.tessellation,
                        segment_band_mm=self.segment_band_mm, backend=self.backend, workers=self.eval_workers,
                        threads=self.threads, max_depth_mm=self.max_depth_mm, **gym_kwargs)
