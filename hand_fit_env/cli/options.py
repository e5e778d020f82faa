"""The options every ``hand-fit`` command shares: argument types, the help formatter, and the environment.

:func:`add_env_options` adds one option per :class:`~hand_fit_env.settings.EnvSettings` field that a
command line can set (all but the sequence, which each command reads in its own way, and
``render_mode``), and :func:`env_settings` reads them back, so ``track``, ``demo`` and ``bench`` describe
an environment in exactly the same words.
"""

from __future__ import annotations

import argparse
import json
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hand_fit_env.camera import Camera
from hand_fit_env.render import BACKENDS, DEVICES, check_tessellation
from hand_fit_env.settings import CLI_DEFAULTS, EnvSettings
from hand_fit_env.shape import HandShape


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Every option's default in ``--help``: appended as ``(default: X)`` unless the help text
    already states it; flags (``store_true``) and options without a default show none."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        default = action.default
        if "(default" in text or default is None or default is False or default == argparse.SUPPRESS or \
                not action.option_strings:
            return text
        return super()._get_help_string(action)


# ----------------------------------------------------------------------------- argument types
def positive_int(text: str) -> int:
    """An integer >= 1 (argparse type)."""
    return _bounded_int(text, 1)


def non_negative_int(text: str) -> int:
    """An integer >= 0 (argparse type)."""
    return _bounded_int(text, 0)


def _bounded_int(text: str, minimum: int) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= {minimum}, got {text!r}") from None
    if value < minimum:
        raise argparse.ArgumentTypeError(f"expected an integer >= {minimum}, got {value}")
    return value


def positive_float(text: str) -> float:
    """A finite number > 0 (argparse type)."""
    return _bounded_float(text, inclusive=False)


def non_negative_float(text: str) -> float:
    """A finite number >= 0 (argparse type)."""
    return _bounded_float(text, inclusive=True)


def _bounded_float(text: str, inclusive: bool) -> float:
    bound = ">= 0" if inclusive else "> 0"
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number {bound}, got {text!r}") from None
    if not (0 <= value if inclusive else 0 < value) or value == float("inf") or value != value:
        raise argparse.ArgumentTypeError(f"expected a finite number {bound}, got {text!r}")
    return value


def number_text(text: str) -> float:
    """A number as text (argparse type for the environment's options: its range is
    :class:`~hand_fit_env.settings.EnvSettings`' to check, with the same message as ``gym.make``'s)."""
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None


def integer_text(text: str) -> int:
    """An integer as text (argparse type for the environment's options; the range is
    :class:`~hand_fit_env.settings.EnvSettings`' to check)."""
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None


def parse_scale(text: str) -> float:
    """An image scale of the 640x480 Kinect camera that gives whole pixels (``0.5`` -> 320x240)."""
    value = positive_float(text)
    try:
        Camera().scaled(value)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return value


def parse_tessellation(text: str) -> tuple[int, int] | None:
    """``"12x6"`` -> ``(12, 6)``; ``"default"`` -> ``None`` (the model's own meshes); the rules are
    :func:`~hand_fit_env.render.check_tessellation`'s, as for every other way of giving it."""
    if text in ("", "default", "none"):
        return None
    try:
        return check_tessellation(tuple(int(v) for v in text.lower().split("x")))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected SLICESxSTACKS such as 12x6 (slices >= 3, stacks >= 2), or "
                                         f"'default'; got {text!r} ({exc})") from None


def parse_band(text: str) -> float | str | None:
    """``"auto"``, ``"none"`` (never segment) or a band in mm > 0."""
    if text.lower() in ("auto", "none"):
        return text.lower() if text.lower() == "auto" else None
    return positive_float(text)


def parse_cut(text: str) -> float | str | None:
    """``"auto"``, ``"none"`` (never cut) or a distance in mm (any sign)."""
    if text.lower() in ("auto", "none"):
        return text.lower() if text.lower() == "auto" else None
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected 'auto', 'none' or a number of mm, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number of mm, got {text!r}")
    return value


def parse_margin(text: str) -> int | None:
    """An integer >= 1, or ``"none"`` (render the full frame)."""
    return None if text.lower() == "none" else positive_int(text)


def parse_shape(text: str) -> HandShape | None:
    """A hand-shape JSON file (:class:`~hand_fit_env.shape.HandShape`), read now; ``none``: the model as drawn."""
    if text.lower() == "none":
        return None
    try:
        return HandShape.load(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def parse_int_list(text: str, example: str = "300,900,1800") -> list[int]:
    """``"300,900,1800"`` -> ``[300, 900, 1800]``; at least one integer (the error shows ``example``)."""
    try:
        values = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers such as {example}; got {text!r}") \
            from None
    if not values:
        raise argparse.ArgumentTypeError("expected at least one integer")
    return values


def parse_seeds(text: str) -> int | list[int]:
    """``"3"`` -> ``3`` (seeds 0, 1, 2); ``"100,101"`` -> ``[100, 101]``; ``"100-103"`` -> ``[100, 101, 102, 103]``."""
    text = text.strip()
    try:
        if "," not in text and "-" not in text:
            return positive_int(text)
        seeds: list[int] = []
        for part in filter(None, (p.strip() for p in text.split(","))):
            first, dash, last = part.partition("-")
            seeds += list(range(int(first), int(last) + 1)) if dash else [int(first)]
    except (ValueError, argparse.ArgumentTypeError):
        raise argparse.ArgumentTypeError(f"expected a count such as 3, or seeds such as 100,101 or 100-104; got "
                                         f"{text!r}") from None
    if not seeds or min(seeds) < 0 or len(set(seeds)) != len(seeds):
        raise argparse.ArgumentTypeError(f"expected distinct seeds >= 0, got {text!r}")
    return seeds


def positive_int_list(text: str) -> list[int]:
    """``"1,2"`` -> ``[1, 2]``: comma-separated integers >= 1."""
    values = parse_int_list(text, example="1,2")
    if min(values) < 1:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers >= 1, got {text!r}")
    return values


def parse_method_param(text: str) -> tuple[str, object]:
    """``"particles=30"`` -> ``("particles", 30)``: the value is read as JSON (numbers, ``true``,
    ``null``, lists such as ``[1,2]``) and kept as a string where it is not JSON."""
    key, sep, value = text.partition("=")
    if not sep or not key.strip().isidentifier():
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE such as particles=30, got {text!r}")
    try:
        parsed = json.loads(value)
    except json.JSONDecodeError:
        parsed = value
    return key.strip(), parsed


def method_params(pairs: list[tuple[str, object]] | None) -> dict[str, object]:
    """The ``--method-param`` pairs as keyword arguments; a name given twice is an error."""
    params: dict[str, object] = {}
    for key, value in pairs or []:
        if key in params:
            raise ValueError(f"--method-param {key} is given twice")
        params[key] = value
    return params


def add_method_param_option(parser: argparse.ArgumentParser, who: str = "the method") -> None:
    parser.add_argument("--method-param", type=parse_method_param, action="append", default=None,
                        metavar="NAME=VALUE",
                        help=f"keyword argument for {who}, e.g. particles=30 (JSON values); repeatable "
                             "(default: none, the defaults)")


# ----------------------------------------------------------------------------- the environment
def _shown(value: Any) -> str:
    if isinstance(value, tuple):
        return "x".join(map(str, value))
    return "none" if value is None else str(value)


@dataclass(frozen=True)
class Default:
    """An option's default, told apart from the same value given on the command line (:func:`given`), so
    that an option that does not apply (``--tessellation`` with raycast, ``--scale`` with a recording) is
    refused when given rather than dropped unseen. ``--help`` shows the value."""

    value: Any

    def __str__(self) -> str:
        return _shown(self.value)


def given(value: Any) -> bool:
    """Whether an option's value came from the command line (not its :class:`Default`)."""
    return not isinstance(value, Default)


def value_of(value: Any) -> Any:
    """An option's value, its :class:`Default` unwrapped."""
    return value.value if isinstance(value, Default) else value


def default_scale(defaults: EnvSettings = CLI_DEFAULTS) -> float:
    """The ``--scale`` of ``defaults``' camera (1.0: the Kinect camera itself, or none)."""
    return defaults.camera.width / Camera().width if defaults.camera is not None else 1.0


def add_env_options(parser: argparse.ArgumentParser, defaults: EnvSettings = CLI_DEFAULTS,
                    threads_help: str = "threads per evaluation process (default: all cores)") -> None:
    """Add the environment options (every :class:`~hand_fit_env.settings.EnvSettings` field but
    ``sequence`` and ``render_mode``) to ``parser``, in a group of their own, with ``defaults``."""
    d = defaults
    scale = default_scale(d)
    group = parser.add_argument_group("environment (as gym.make('HandFit-v0', ...) takes it)")
    add = group.add_argument
    add("--scale", type=parse_scale, default=Default(scale),
        help="image scale of the 640x480 Kinect camera for synthetic sequences (recordings keep their own camera)")
    add("--backend", default=d.backend, choices=BACKENDS,
        help="renderer: egl (MuJoCo's OpenGL renderer, the reference), warp (the [warp] extra) or raycast "
             "(analytic ray casting, the [raycast] extra; much the fastest on a CPU)")
    meshes = d.tessellation if d.backend == "egl" else CLI_DEFAULTS.tessellation  # what egl gets unless given
    add("--tessellation", type=parse_tessellation, default=Default(meshes),
        help=f"egl only (refused with the ray-tracing backends): primitive meshes SLICESxSTACKS, or 'default' for "
             f"MuJoCo's 28x16 (default: {_shown(meshes)}, with --backend egl)")
    add("--threads", type=positive_int, default=d.threads, help=f"raycast only: {threads_help}")
    add("--device", default=d.device, choices=DEVICES,
        help="raycast only: cast on the CPU or on an NVIDIA GPU (numba's CUDA target; NUMBA_ENABLE_CUDASIM=1 "
             f"simulates one) (default: {d.device})")
    add("--eval-workers", type=integer_text, default=d.eval_workers,
        help="processes that score each batch, each with its own renderer")
    add("--roi-margin-px", type=parse_margin, default=d.roi_margin_px,
        help="egl: pixels around the observed hand that hypotheses are rendered in, or 'none' for the full frame "
             f"(errors are full-frame errors either way) (default: {_shown(d.roi_margin_px)})")
    add("--segment-band-mm", type=parse_band, default=d.segment_band_mm,
        help="the hand's depth band behind its nearest pixel, or 'none' (never segment); 'auto': 150 for "
             "recordings, synthetic frames are not segmented")
    add("--forearm-cut-mm", type=parse_cut, default=d.forearm_cut_mm,
        help="observed pixels beyond the previous estimate's wrist plane moved this far towards the forearm are not "
             "the hand, or 'none' (never cut); 'auto': 15 for recordings and sequences drawn with a scene, a "
             "synthetic hand alone is not cut")
    add("--forearm-one-sided-mm", type=parse_cut, default=d.forearm_one_sided_mm,
        help="where the forearm cut is on: observed pixels beyond the wrist plane moved this far towards the "
             "forearm, up to the cut, count only where a hypothesis draws on them, or 'none'; 'auto': 5 where "
             "the cut is on")
    add("--max-depth-mm", type=number_text, default=d.max_depth_mm,
        help="observed pixels farther than this are no data")
    add("--depth-scale", type=number_text, default=d.depth_scale,
        help="recordings only: millimetres per stored depth unit, e.g. 1000 for depth in metres (default: the "
             "recording's intrinsics.json value, else 1)")
    add("--mask", default=d.mask, metavar="FILE",
        help="recordings only: where the hand may be, an (H, W) or (T, H, W) .npy or an 8-bit PNG (non-zero = "
             "allowed) (default: no mask)")
    add("--model", dest="model_path", default=d.model_path, metavar="MJCF",
        help="an MJCF hand with the bundled hand's joints (default: the bundled assets/hand.xml)")
    add("--shape", type=parse_shape, default=d.shape, metavar="FILE",
        help="the hand's shape, a JSON file as hand-fit calibrate writes (docs/environment.md, 'Hand shape') "
             "(default: the model as drawn)")
    add("--model-forearm", action="store_true", default=d.model_forearm,
        help="the tracked model gets a forearm part fixed to the palm (300 mm, radius 24 mm at the wrist to 36 mm), "
             "scored like any part; --forearm-cut-mm auto is then no cut (default: off, the hand alone)")
    add("--out-of-bounds", default=d.out_of_bounds, choices=("reject", "clip"),
        help="poses outside the joint limits are rejected (an error) or clipped")
    for name, help_text in (("lambda_d", "weight of the depth term Ed (eq. 1)"),
                            ("lambda_s", "weight of the silhouette term Es (eq. 1)"),
                            ("lambda_m", "weight of the smoothness term Em (eq. 1)"),
                            ("depth_clamp_mm", "depth difference clamp T_d of Ed, in mm (eq. 1)"),
                            ("lambda_e", "likelihood exp(-lambda_e E) scale (eq. 2)")):
        add("--" + name.replace("_", "-"), type=number_text, default=getattr(d, name), help=help_text)
    add("--dropout-rim-px", type=integer_text, default=d.dropout_rim_px,
        help="ours, not the paper's: observed no-data pixels within this many pixels (4-neighbour steps) of the "
             "observed hand add to no sum of E, as depth sensors lose silhouette edges; 0: the paper's objective")


def env_settings(args: argparse.Namespace, sequence: Any) -> EnvSettings:
    """The :class:`~hand_fit_env.settings.EnvSettings` of :func:`add_env_options`' options and ``sequence``.
    The tessellation applies to egl only (the ray-tracing backends draw exact primitives: a ``--tessellation``
    given with them is a ``ValueError``); a mask file and a model are made absolute, so a run folder's
    ``run.json`` works from any folder."""
    if args.backend != "egl" and given(args.tessellation):
        raise ValueError(f"--tessellation {_shown(args.tessellation)} applies to --backend egl only; {args.backend} "
                         "traces exact primitives (leave --tessellation out)")
    kwargs = dict(
        sequence=sequence, camera=Camera().scaled(value_of(args.scale)),
        model_path=str(Path(args.model_path).resolve()) if args.model_path else None, shape=args.shape,
        model_forearm=args.model_forearm, backend=args.backend,
        tessellation=value_of(args.tessellation) if args.backend == "egl" else None, threads=args.threads,
        device=args.device,
        eval_workers=args.eval_workers, roi_margin_px=args.roi_margin_px, segment_band_mm=args.segment_band_mm,
        forearm_cut_mm=args.forearm_cut_mm, forearm_one_sided_mm=args.forearm_one_sided_mm,
        max_depth_mm=args.max_depth_mm, depth_scale=args.depth_scale,
        mask=str(Path(args.mask).resolve()) if args.mask else None, out_of_bounds=args.out_of_bounds,
        lambda_d=args.lambda_d, lambda_s=args.lambda_s, lambda_m=args.lambda_m,
        depth_clamp_mm=args.depth_clamp_mm, lambda_e=args.lambda_e, dropout_rim_px=args.dropout_rim_px)
    try:
        return EnvSettings(**kwargs)
    except (ValueError, TypeError) as exc:  # the settings' own message, with the option it came from
        field = re.match(r"\w+", str(exc))
        if field is None or field.group() not in kwargs or field.group() == "sequence":
            raise
        option = "--model" if field.group() == "model_path" else "--" + field.group().replace("_", "-")
        raise type(exc)(f"{option} {_shown(kwargs[field.group()])}: {exc}") from None


def check_scale_applies(args: argparse.Namespace, sequence: Any) -> None:
    """``ValueError`` where ``--scale`` was given for a recording, which keeps its own camera."""
    camera = getattr(sequence, "camera", None)
    if camera is not None and given(args.scale):
        raise ValueError(f"--scale {args.scale}: {getattr(sequence, 'name', 'the recording')} keeps its own camera "
                         f"({camera.width}x{camera.height}); --scale applies to synthetic sequences, leave it out")
