"""The paper's matching error E (eq. 1) and likelihood (eq. 2), vectorised over a batch.

All depth arrays are in millimetres with 0 meaning "no data / no model". The
observed depth is the *segmented* frame: the silhouette ``z_s`` is ``z_d > 0`` and
the rendered silhouette ``r_s`` is ``r_d > 0``.

- ``Ed = sum(min(|z_d - r_d|, T_d)) / sum(z_s | r_s)`` (mm). A pixel seen by only
  one of the two contributes ``min(depth, T_d)``, i.e. ``T_d`` at any realistic
  distance. Holes in the observation (``z_d = 0`` inside the hand) are therefore
  treated as "no hand here", as in the paper.
- ``Es = sum(z_s (1 - r_s)) / sum(z_s) + sum(r_s (1 - z_s)) / sum(r_s)`` (unitless, 0..2).
- ``Em = ||x - x_prev||`` over all pose dimensions (mm and degrees mixed, as in the paper).
- ``E = lambda_d Ed + lambda_s Es + lambda_m Em``; likelihood ``exp(-lambda_e E)``.

An option of ours, not the paper's (off by default): ``dropout_rim_px = k > 0`` makes the observed
no-data pixels within ``k`` 4-neighbour steps of an observed hand pixel *unknown*
(:func:`unknown_pixels`). They add to none of the sums: a model drawn there costs nothing in ``Ed``
and is not counted in ``Es`` or the union. Depth sensors lose the hand's silhouette edges
(:class:`~hand_fit_env.noise.SensorNoise`'s edge dropout); under the paper's objective each lost edge
pixel that the model covers costs the full ``T_d``.

One-sided pixels (ours; none unless the caller marks them, :func:`pixel_sums`' ``one_sided``): observed
hand pixels that count only where a hypothesis draws on them. Drawn there, such a pixel is scored as any
observed and drawn pixel (its depth residual, the union, the overlap); not drawn, it adds to no sum, so it is
never "missed". The forearm cut (:mod:`hand_fit_env.forearm`) marks the observed pixels just beyond the
previous estimate's wrist this way: the model's heel may lie on them, and the forearm's strip there does not
pull the model onto the arm.

Degenerate cases, all finite:

- empty union (nothing observed, nothing rendered): ``Ed = 0``, ``Es = 0``;
- empty observed silhouette: the first ``Es`` term is 0 (nothing to miss);
- nothing rendered while something is observed: the second ``Es`` term is 1, so
  ``Es = 2`` (the worst value): a hypothesis that draws nothing never beats one
  that draws something.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from optimizers.checks import float_array, integer, number

PAPER_LAMBDA_D = 1.0
PAPER_LAMBDA_S = 2.22
PAPER_LAMBDA_M = 0.005
PAPER_DEPTH_CLAMP_MM = 40.0


@dataclass(frozen=True)
class ObjectiveWeights:
    """Constants of eq. (1)-(2). Defaults are the paper's, except ``lambda_e``.

    ``lambda_e`` (the likelihood's inverse observation noise) has no value in the
    paper; 10.0 is our choice, so that ``E`` differences of 0.1 change the
    likelihood by a factor ``e``.

    ``dropout_rim_px`` (ours, an integer >= 0 in pixels; 0, the paper's objective, by default): the
    no-data pixels within that many 4-neighbour steps of the observed silhouette are left out of
    every sum (module docstring, :func:`unknown_pixels`).
    """

    lambda_d: float = PAPER_LAMBDA_D
    lambda_s: float = PAPER_LAMBDA_S
    lambda_m: float = PAPER_LAMBDA_M
    depth_clamp_mm: float = PAPER_DEPTH_CLAMP_MM
    lambda_e: float = 10.0
    dropout_rim_px: int = 0

    def __post_init__(self) -> None:
        for name in ("lambda_d", "lambda_s", "lambda_m", "depth_clamp_mm", "lambda_e"):
            value = getattr(self, name)
            if not np.isfinite(value) or value < 0:
                raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
        object.__setattr__(self, "dropout_rim_px", integer("dropout_rim_px", self.dropout_rim_px, 0,
                                                            whole_floats=True))


@dataclass(frozen=True)
class ErrorTerms:
    """Per-hypothesis terms, each ``(N,)`` float64."""

    E: np.ndarray
    Ed: np.ndarray
    Es: np.ndarray
    Em: np.ndarray


@dataclass(frozen=True)
class PixelSums:
    """Per-hypothesis pixel sums from which ``Ed`` and ``Es`` follow, each ``(N,)``.

    Sums over disjoint pixel sets add, which lets a caller combine the sums of a
    region of interest with those of the rest of the image.
    """

    depth_residual: np.ndarray  # sum of min(|z_d - r_d|, T_d), mm
    union: np.ndarray  # sum of (z_s | r_s)
    observed: np.ndarray  # sum of z_s
    rendered: np.ndarray  # sum of r_s
    missed: np.ndarray  # sum of z_s (1 - r_s)
    extra: np.ndarray  # sum of r_s (1 - z_s)

    @classmethod
    def from_counts(cls, depth_residual: np.ndarray, observed: np.ndarray, rendered: np.ndarray,
                    overlap: np.ndarray) -> PixelSums:
        """The sums from the residual and three counts per hypothesis, each ``(N,)`` (or ``observed`` a scalar):
        observed, drawn, and both (the union, missed and extra follow)."""
        observed = np.broadcast_to(np.asarray(observed, dtype=np.float64), np.shape(rendered)).copy()
        return cls(depth_residual=depth_residual, union=observed + rendered - overlap, observed=observed,
                   rendered=rendered, missed=observed - overlap, extra=rendered - overlap)

    @classmethod
    def concatenate(cls, parts: list[PixelSums]) -> PixelSums:
        """The sums of consecutive sub-batches as one batch."""
        return cls(**{name: np.concatenate([getattr(p, name) for p in parts]) for name in cls.__dataclass_fields__})

    def replaced(self, index: np.ndarray, new: PixelSums) -> PixelSums:
        """A copy whose hypotheses ``index`` take the sums in ``new`` (same order)."""
        fields = {}
        for name in self.__dataclass_fields__:
            values = getattr(self, name).copy()
            values[index] = getattr(new, name)
            fields[name] = values
        return PixelSums(**fields)


def unknown_pixels(observed_mm: np.ndarray, rim_px: int) -> np.ndarray | None:
    """``(H, W)`` bool: the no-data pixels of ``observed_mm`` ``(H, W)`` (mm, 0 = no hand) within ``rim_px``
    4-neighbour steps (city-block distance) of a hand pixel, which ``ObjectiveWeights.dropout_rim_px``
    leaves out of the sums; ``None`` for ``rim_px = 0`` (every pixel counts, the paper's objective)."""
    rim_px = integer("rim_px", rim_px, 0, whole_floats=True)
    if rim_px == 0:
        return None
    hand = (np.asarray(observed_mm) > 0).astype(np.uint8)
    cross = cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3))
    near = cv2.dilate(hand, cross, iterations=rim_px, borderType=cv2.BORDER_CONSTANT, borderValue=0)
    return (near > 0) & (hand == 0)


def pixel_sums(observed_mm: np.ndarray, rendered_mm: np.ndarray, depth_clamp_mm: float,
               unknown: np.ndarray | None = None, one_sided: np.ndarray | None = None) -> PixelSums:
    """Pixel sums of ``observed_mm`` ``(H, W)`` against ``rendered_mm`` ``(N, H, W)``; the pixels where
    ``unknown`` ``(H, W)`` bool is set (:func:`unknown_pixels`; no-data pixels only) add to no sum, those where
    ``one_sided`` ``(H, W)`` bool is set (observed pixels only) add only where a hypothesis draws on them
    (module docstring)."""
    observed_mm = np.asarray(observed_mm, dtype=np.float32)
    rendered_mm = np.asarray(rendered_mm, dtype=np.float32)
    if observed_mm.ndim != 2:
        raise ValueError(f"observed depth must be (H, W), got shape {observed_mm.shape}")
    if rendered_mm.ndim != 3 or rendered_mm.shape[1:] != observed_mm.shape:
        raise ValueError(
            f"rendered depth must be (N, {observed_mm.shape[0]}, {observed_mm.shape[1]}), "
            f"got shape {rendered_mm.shape}"
        )
    n = rendered_mm.shape[0]
    z_s = observed_mm > 0
    r_s = rendered_mm > 0
    residual = np.minimum(np.abs(rendered_mm - observed_mm), np.float32(depth_clamp_mm))
    if unknown is not None:
        unknown = checked_unknown(unknown, z_s)
        r_s = r_s & ~unknown
        residual = np.where(unknown, np.float32(0), residual)
    flat = (n, observed_mm.size)
    if one_sided is None:
        n_observed = float(np.count_nonzero(z_s))
    else:
        one_sided = checked_one_sided(one_sided, z_s)
        residual = np.where(one_sided & ~r_s, np.float32(0), residual)
        drawn_one_sided = np.count_nonzero((r_s & one_sided).reshape(flat), axis=1).astype(np.float64)
        n_observed = float(np.count_nonzero(z_s & ~one_sided)) + drawn_one_sided
    rendered = np.count_nonzero(r_s.reshape(flat), axis=1).astype(np.float64)
    overlap = np.count_nonzero((r_s & z_s).reshape(flat), axis=1).astype(np.float64)
    return PixelSums.from_counts(residual.reshape(flat).sum(axis=1, dtype=np.float64), n_observed, rendered,
                                 overlap)


def checked_unknown(unknown: np.ndarray, hand: np.ndarray) -> np.ndarray:
    """``unknown`` as an ``(H, W)`` bool mask that sets no pixel of ``hand`` ``(H, W)`` bool (the observed
    silhouette); ``ValueError`` otherwise."""
    unknown = np.asarray(unknown)
    if unknown.dtype != bool or unknown.shape != hand.shape:
        raise ValueError(f"unknown must be an {hand.shape} bool mask, got {unknown.dtype} {unknown.shape}")
    if np.any(unknown & hand):
        raise ValueError("unknown marks observed hand pixels; only no-data pixels (depth 0) can be unknown")
    return unknown


def checked_one_sided(one_sided: np.ndarray, hand: np.ndarray) -> np.ndarray:
    """``one_sided`` as an ``(H, W)`` bool mask within ``hand`` ``(H, W)`` bool (the observed silhouette);
    ``ValueError`` otherwise."""
    one_sided = np.asarray(one_sided)
    if one_sided.dtype != bool or one_sided.shape != hand.shape:
        raise ValueError(f"one_sided must be an {hand.shape} bool mask, got {one_sided.dtype} {one_sided.shape}")
    if np.any(one_sided & ~hand):
        raise ValueError("one_sided marks pixels without observed depth; only observed hand pixels can be one-sided")
    return one_sided


def depth_term(sums: PixelSums) -> np.ndarray:
    """``Ed`` (mm), ``(N,)``; 0 where the union is empty."""
    return np.divide(sums.depth_residual, sums.union, out=np.zeros_like(sums.union), where=sums.union > 0)


def silhouette_term(sums: PixelSums) -> np.ndarray:
    """``Es`` (0..2), ``(N,)``, with the degenerate cases of the module docstring."""
    missed = np.divide(sums.missed, sums.observed, out=np.zeros_like(sums.observed), where=sums.observed > 0)
    nothing_drawn_but_seen = (sums.rendered == 0) & (sums.observed > 0)
    extra = np.divide(
        sums.extra, sums.rendered, out=np.where(nothing_drawn_but_seen, 1.0, 0.0), where=sums.rendered > 0
    )
    return missed + extra


def smoothness_term(poses: np.ndarray, previous_estimate: np.ndarray | None) -> np.ndarray:
    """``Em = ||x - x_prev||`` for ``poses`` ``(N, D)``; zeros when there is no previous estimate."""
    poses = np.atleast_2d(poses)
    if previous_estimate is None:
        return np.zeros(poses.shape[0])
    step = poses - np.asarray(previous_estimate, dtype=np.float64)
    return np.sqrt(np.add.reduce(step * step, axis=1))  # np.linalg.norm(step, axis=1)'s sums, without its checks


def combine(
    sums: PixelSums, poses: np.ndarray, previous_estimate: np.ndarray | None, weights: ObjectiveWeights
) -> ErrorTerms:
    """All terms and ``E`` from pixel sums and poses."""
    ed = depth_term(sums)
    es = silhouette_term(sums)
    em = smoothness_term(poses, previous_estimate)
    e = weights.lambda_d * ed + weights.lambda_s * es + weights.lambda_m * em
    return ErrorTerms(E=e, Ed=ed, Es=es, Em=em)


def matching_error(
    observed_mm: np.ndarray,
    rendered_mm: np.ndarray,
    poses: np.ndarray,
    previous_estimate: np.ndarray | None = None,
    weights: ObjectiveWeights | None = None,
) -> ErrorTerms:
    """Eq. (1) for a batch.

    Args:
        observed_mm: ``(H, W)`` segmented observed depth, mm, 0 = no hand.
        rendered_mm: ``(N, H, W)`` rendered depth of the hypotheses, mm, 0 = no model.
        poses: ``(N, D)`` the hypotheses (mm, degrees), for ``Em``.
        previous_estimate: ``(D,)`` the previous frame's estimate, or ``None`` (``Em = 0``).
        weights: the constants; the paper's by default.
    """
    weights = weights or ObjectiveWeights()
    observed_mm = float_array("observed_mm", observed_mm, "(H, W)", nonnegative=True)
    rendered_mm = float_array("rendered_mm", rendered_mm, "(N, H, W)", nonnegative=True)
    poses = float_array("poses", poses, "(N, D)")
    if poses.shape[0] != rendered_mm.shape[0]:
        raise ValueError(f"poses must be (N, D) with N = {rendered_mm.shape[0]} renderings, got shape {poses.shape}")
    if previous_estimate is not None:
        previous_estimate = float_array("previous_estimate", previous_estimate, "(D,)")
        if previous_estimate.shape[0] != poses.shape[1]:
            raise ValueError(f"previous_estimate must be ({poses.shape[1]},), got shape {previous_estimate.shape}")
    unknown = unknown_pixels(observed_mm, weights.dropout_rim_px)
    sums = pixel_sums(observed_mm, rendered_mm, weights.depth_clamp_mm, unknown)
    return combine(sums, poses, previous_estimate, weights)


def likelihood(errors: np.ndarray, lambda_e: float) -> np.ndarray:
    """Eq. (2), unnormalised: ``exp(-lambda_e * E)`` for ``errors`` ``(N,)`` (finite, >= 0)."""
    errors = float_array("errors", errors, None, nonnegative=True)
    number("lambda_e", lambda_e, minimum=0)
    return np.exp(-lambda_e * errors)
