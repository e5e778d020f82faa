"""The one description of an environment: :class:`EnvSettings`.

Every way of making a ``HandFit-v0`` environment goes through it: ``gym.make("HandFit-v0", **kwargs)``
(the keywords are its fields), ``hand-fit track``/``demo``/``bench``/``show`` (the command-line options
of :func:`hand_fit_env.cli.options.add_env_options` are its fields too), a bench job (which holds one),
``hand-fit speed`` and the evaluators. :meth:`EnvSettings.to_json` writes it into ``run.json`` and job
files; :meth:`EnvSettings.identity` is the part that can change results.

The field defaults are ``gym.make``'s; the command line's differ on purpose in two fields
(:data:`CLI_DEFAULTS`; the table is in ``docs/environment.md``).
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass, fields
from typing import Any

from hand_fit_env.camera import Camera
from hand_fit_env.evaluation import DEFAULT_ROI_MARGIN_PX
from hand_fit_env.forearm import resolve_forearm_cut, resolve_one_sided
from hand_fit_env.model import OUT_OF_BOUNDS_POLICIES, HandModel
from hand_fit_env.objective import ObjectiveWeights
from hand_fit_env.observation import resolve_segment_band
from hand_fit_env.render import check_renderer_options, check_tessellation
from hand_fit_env.scene import Scene
from hand_fit_env.sequences import apply_mask, make_sequence
from hand_fit_env.sequences.recorded import check_depth_scale
from hand_fit_env.shape import HandShape, resolve_shape
from optimizers.checks import integer, positive_number

#: the render modes besides ``None``
RENDER_MODES = ("rgb_array",)

#: settings that change the speed or how a run is watched, never its numbers (left out of a job's identity)
RESULT_NEUTRAL = ("threads", "render_mode")

#: the keys a bench job's identity always had, kept so that result files of suite sequences stay
#: byte-identical (a recording's ``scale`` is now ``None``: it keeps its own camera)
_IDENTITY_ALWAYS = ("sequence", "scale", "tessellation", "backend")


@dataclass(frozen=True)
class EnvSettings:
    """How to build a ``HandFit-v0`` environment; the fields are ``gym.make``'s keywords and defaults.

    Attributes:
        sequence: a suite name, a recording's path (``nyu:``/``mm16:`` prefixes as for
            :func:`~hand_fit_env.sequences.make_sequence`) or a
            :class:`~hand_fit_env.sequences.FrameSequence` object (not JSON-able).
        camera: a :class:`~hand_fit_env.camera.Camera` for synthetic sequences (``None``: the Kinect v1
            at 640 x 480); a recording brings its own, and a different one here is an error.
        model_path: an MJCF hand (``None``: the bundled ``assets/hand.xml``).
        shape: the hand's shape, a :class:`~hand_fit_env.shape.HandShape` or the path of its JSON file
            (read here); ``None`` and the identity: the model as drawn.
        model_forearm: the tracked model gets a forearm part, the suite's drawn forearm
            (:class:`~hand_fit_env.scene.Scene`'s defaults: 300 mm long, radius 24 mm at the wrist to 36 mm,
            fixed to the palm; no shape parameter fits it), drawn by every backend and scored like any part;
            ``forearm_cut_mm="auto"`` is then no cut. Off by default: the cut with its one-sided strip tracks
            closer (docs/scenes.md, "The forearm in the tracked model").
        backend: ``"egl"`` (MuJoCo's OpenGL renderer, the reference), ``"warp"`` (MuJoCo Warp) or
            ``"raycast"`` (analytic ray casting with the objective fused in, numba).
        tessellation: EGL's primitive meshes ``(slices, stacks)``; ``None`` keeps the model's (MuJoCo's
            28 x 16). The ray-tracing backends draw exact primitives and need ``None``.
        threads: ``"raycast"`` only: threads per evaluation process (``None``: all cores); results do
            not depend on it.
        device: ``"raycast"`` only: ``"cpu"`` or ``"cuda"`` (the kernels on an NVIDIA GPU,
            :class:`~hand_fit_env.render.cuda.CudaRaycastRenderer`; results equal the CPU's to float32 rounding).
        eval_workers: processes that score each batch, each with its own renderer
            (:class:`~hand_fit_env.parallel.ParallelEvaluator`).
        roi_margin_px: region-of-interest margin (pixels) for rendering hypotheses with EGL (``None``:
            full frame); errors are full-frame errors either way.
        segment_band_mm: depth band of :func:`~hand_fit_env.segmentation.segment_depth_band`;
            ``"auto"``: 150 mm for recordings and sequences drawn with a scene, none for a synthetic hand alone;
            ``None``: never segment.
        forearm_cut_mm: observed pixels beyond the previous estimate's wrist plane moved this far (mm) towards
            the forearm are not the hand (:mod:`~hand_fit_env.forearm`); ``"auto"``: 15 mm where the frames may
            show a forearm (recordings, sequences drawn with a scene), no cut for a synthetic hand alone;
            ``None``: never cut.
        forearm_one_sided_mm: where the forearm cut is on, the observed pixels beyond the previous estimate's
            wrist plane moved this far (mm) towards the forearm, up to the cut, count only where a hypothesis
            draws on them (:mod:`~hand_fit_env.forearm`); ``"auto"``: 5 mm where the cut is on; ``None``: none.
        max_depth_mm: farther observed pixels are no data.
        depth_scale: recordings only: millimetres per stored depth unit (``None``: the recording's own
            ``intrinsics.json`` value, else 1).
        mask: recordings only: a mask file applied to every frame
            (:func:`~hand_fit_env.sequences.apply_mask`).
        out_of_bounds: poses outside the joint limits are ``"reject"``-ed or ``"clip"``-ped.
        lambda_d, lambda_s, lambda_m, depth_clamp_mm, lambda_e: objective constants (eq. 1-2,
            :class:`~hand_fit_env.objective.ObjectiveWeights`; the paper's by default).
        dropout_rim_px: ours, not the paper's (0, off, by default): observed no-data pixels within this many
            pixels of the observed silhouette add to no sum of ``E`` (``ObjectiveWeights.dropout_rim_px``).
        render_mode: ``None`` or ``"rgb_array"``.
    """

    sequence: Any = "paper-synthetic"
    camera: Camera | None = None
    model_path: str | None = None
    shape: HandShape | None = None
    model_forearm: bool = False
    backend: str = "egl"
    tessellation: tuple[int, int] | None = None
    threads: int | None = None
    device: str = "cpu"
    eval_workers: int = 1
    roi_margin_px: int | None = DEFAULT_ROI_MARGIN_PX
    segment_band_mm: float | str | None = "auto"
    forearm_cut_mm: float | str | None = "auto"
    forearm_one_sided_mm: float | str | None = "auto"
    max_depth_mm: float = 2000.0
    depth_scale: float | None = None
    mask: str | None = None
    out_of_bounds: str = "reject"
    lambda_d: float = ObjectiveWeights.lambda_d
    lambda_s: float = ObjectiveWeights.lambda_s
    lambda_m: float = ObjectiveWeights.lambda_m
    depth_clamp_mm: float = ObjectiveWeights.depth_clamp_mm
    lambda_e: float = ObjectiveWeights.lambda_e
    dropout_rim_px: int = ObjectiveWeights.dropout_rim_px
    render_mode: str | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "tessellation", check_tessellation(self.tessellation))
        if self.model_path is not None:
            object.__setattr__(self, "model_path", str(self.model_path))
        if isinstance(self.sequence, os.PathLike):  # a recording as a pathlib.Path
            object.__setattr__(self, "sequence", os.fspath(self.sequence))
        object.__setattr__(self, "shape", resolve_shape(self.shape))
        self._check()

    def _check(self) -> None:
        """Every check of these settings that needs nothing loaded, in one place: settings that exist are
        valid (``gym.make``, the command line, bench jobs, ``replace`` all end here); ``ValueError`` or
        ``TypeError`` say what was expected. What needs the sequence or the model loaded (a recording's
        camera, the shape against the model) is checked by :meth:`~hand_fit_env.env_config.EnvConfig.build`."""
        if self.render_mode is not None and self.render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode must be None or 'rgb_array', got {self.render_mode!r}")
        if self.out_of_bounds not in OUT_OF_BOUNDS_POLICIES:
            raise ValueError(f"out_of_bounds must be one of {OUT_OF_BOUNDS_POLICIES}, got {self.out_of_bounds!r}")
        if self.camera is not None and not isinstance(self.camera, Camera):
            raise TypeError(f"camera must be a hand_fit_env.Camera (e.g. Camera() for the Kinect v1 at 640x480, "
                            f"Camera().scaled(0.5) for 320x240) or None, got {self.camera!r}")
        if self.camera is not None:
            self.camera.check_plausible()
        positive_number("max_depth_mm", self.max_depth_mm)
        if self.depth_scale is not None:
            positive_number("depth_scale", self.depth_scale)
            check_depth_scale(self.depth_scale)
        integer("eval_workers", self.eval_workers)
        if not isinstance(self.model_forearm, bool):
            raise TypeError(f"model_forearm must be True or False, got {self.model_forearm!r}")
        integer("roi_margin_px", self.roi_margin_px, allow_none=True)
        check_renderer_options(self.backend, self.tessellation, self.threads, self.device)
        self.weights  # noqa: B018  (ObjectiveWeights checks the constants)
        resolve_segment_band(self.segment_band_mm, recorded=True)
        resolve_forearm_cut(self.forearm_cut_mm, True)
        resolve_one_sided(self.forearm_one_sided_mm, 0.0)

    @classmethod
    def from_kwargs(cls, sequence: Any = "paper-synthetic", **kwargs: Any) -> EnvSettings:
        """Settings from ``gym.make("HandFit-v0", ...)`` keywords; an unknown keyword is a ``TypeError``
        that lists the known ones."""
        names = [f.name for f in fields(cls)]
        unknown = sorted(set(kwargs) - set(names))
        if unknown:
            raise TypeError(f"unknown HandFit-v0 argument(s) {unknown}; the arguments are: {', '.join(names)}")
        return cls(sequence=sequence, **kwargs)

    @property
    def weights(self) -> ObjectiveWeights:
        """The objective constants as one record (checked there)."""
        return ObjectiveWeights(self.lambda_d, self.lambda_s, self.lambda_m, self.depth_clamp_mm, self.lambda_e,
                                self.dropout_rim_px)

    def replace(self, **changes: Any) -> EnvSettings:
        """A copy with ``changes`` (field names)."""
        return dataclasses.replace(self, **changes)

    def env_kwargs(self) -> dict[str, Any]:
        """The ``gym.make("HandFit-v0", **kwargs)`` keywords of these settings (``sequence`` included)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    # ------------------------------------------------------------------ JSON
    def to_json(self) -> dict[str, Any]:
        """Names and numbers (``run.json``, job files): the camera as ``scale`` where it is the Kinect camera
        scaled (``None``: the default or the recording's own camera), else as ``camera`` intrinsics.

        Raises:
            ValueError: ``sequence`` is an object rather than a name.
        """
        if not isinstance(self.sequence, str):
            raise ValueError(f"settings with a sequence object ({type(self.sequence).__name__}) have no JSON form; "
                             "name the sequence (a suite name or a recording's path)")
        data = {f.name: getattr(self, f.name) for f in fields(self) if f.name != "camera"}
        data.update(_camera_to_json(self.camera))
        data["shape"] = None if self.shape is None else self.shape.to_json()
        data["tessellation"] = list(self.tessellation) if self.tessellation else None
        return data

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> EnvSettings:
        """Settings from :meth:`to_json`'s form (keys that are not settings are ignored; missing ones take
        their defaults, as in files written before they existed)."""
        names = {f.name for f in fields(cls)}
        values = {k: v for k, v in data.items() if k in names and k != "camera"}
        values["camera"] = _camera_from_json(data)
        if data.get("shape") is not None:
            values["shape"] = HandShape.from_json(data["shape"])
        return cls(**values)

    def identity(self, defaults: EnvSettings | None = None) -> dict[str, Any]:
        """What can change results, JSON-friendly: :data:`_IDENTITY_ALWAYS` (as bench jobs always stored
        them) and every other setting that differs from ``defaults`` (default :data:`CLI_DEFAULTS`),
        except :data:`RESULT_NEUTRAL`. Two runs with equal identities give the same numbers (``eval_workers``
        is in it: with EGL the split across processes can move depth by the renderer's tile rounding)."""
        mine, theirs = self.to_json(), (defaults or CLI_DEFAULTS).replace(sequence=self.sequence).to_json()
        return {k: v for k, v in mine.items()
                if k not in RESULT_NEUTRAL and (k in _IDENTITY_ALWAYS or v != theirs.get(k))}

    # ------------------------------------------------------------------ building
    def tracked_model(self) -> HandModel:
        """The tracker's :class:`~hand_fit_env.model.HandModel`: ``model_path`` at ``shape``, with a forearm
        part where ``model_forearm``."""
        return HandModel(self.model_path, self.shape, Scene(forearm=True) if self.model_forearm else None)

    def load_sequence(self, model: Any) -> Any:
        """The sequence these settings name, for ``model``'s DOF (a :class:`~hand_fit_env.model.HandModel`),
        read with ``depth_scale`` and restricted to ``mask``; a sequence object as it is (masked where asked)."""
        if isinstance(self.sequence, str):
            sequence = make_sequence(self.sequence, model, depth_scale=self.depth_scale)
        elif self.depth_scale is not None:
            raise ValueError("depth_scale applies to a recording named by its path, not to a sequence object "
                             "(scale its frames before making it)")
        else:
            sequence = self.sequence
        return apply_mask(sequence, self.mask) if self.mask else sequence

    def for_sequence(self, sequence: Any) -> EnvSettings:
        """These settings for a loaded ``sequence``: no camera where the sequence brings its own (a
        recording keeps its camera; the command line's ``--scale`` is for synthetic sequences)."""
        return self.replace(camera=None) if getattr(sequence, "camera", None) is not None else self

    def make_env(self, sequence: Any = None, **gym_kwargs: Any):
        """``gym.make("HandFit-v0", ...)`` for these settings. ``sequence``: the already loaded
        :meth:`load_sequence` (a recording is then not read again). ``gym_kwargs`` go to ``gym.make``
        (``max_episode_steps``, ...)."""
        import gymnasium as gym

        from hand_fit_env.registration import ENV_ID, register

        register()
        kwargs = self.env_kwargs()
        if sequence is not None:  # loaded already: read with depth_scale, masked
            kwargs.update(sequence=sequence, depth_scale=None, mask=None)
        return gym.make(ENV_ID, **kwargs, **gym_kwargs)


def _camera_to_json(camera: Camera | None) -> dict[str, Any]:
    if camera is None:
        return {"scale": None}
    scale = camera.width / Camera().width
    try:
        if Camera().scaled(scale) == camera:
            return {"scale": scale}
    except ValueError:
        pass
    return {"scale": None, "camera": dataclasses.asdict(camera)}


def _camera_from_json(data: dict[str, Any]) -> Camera | None:
    if data.get("camera") is not None:
        return Camera(**data["camera"])
    scale = data.get("scale")
    return None if scale is None else Camera().scaled(scale)


#: the command line's defaults (``hand-fit track``, ``demo``, ``bench``): 320 x 240 and 12 x 6 meshes, which
#: score about 2x faster with EGL than ``gym.make``'s 640 x 480 and MuJoCo's 28 x 16
CLI_DEFAULTS = EnvSettings(camera=Camera().scaled(0.5), tessellation=(12, 6))
