"""A mask file applied to every frame of a recording: where the hand may be."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from hand_fit_env.files import read_npy
from hand_fit_env.sequences.base import DepthSequence


class MaskError(ValueError):
    """A mask file that cannot be applied to a recording."""


def apply_mask(sequence: object, path: str | Path) -> DepthSequence:
    """``sequence`` (a recording) restricted to a mask file for every frame: a ``.npy`` of ``(H, W)``
    or ``(T, H, W)`` bool or 0/1 values, or an 8-bit image (non-zero = where the hand may be).
    A mask the recording already has is combined with it (both must allow a pixel).

    Raises:
        MaskError: ``sequence`` is synthetic, or the file is missing, unreadable or of another shape.
    """
    if not isinstance(sequence, DepthSequence):
        raise MaskError("a mask applies to recordings (a PNG folder or a .npy/.npz file), not synthetic sequences")
    file = Path(path)
    if not file.is_file():
        raise MaskError(f"no such mask file: {file}")
    try:
        mask = read_npy(file) if file.suffix == ".npy" else cv2.imread(str(file), cv2.IMREAD_UNCHANGED)
    except (OSError, ValueError) as exc:  # a zero-byte or damaged .npy
        raise MaskError(f"{file} is not a readable .npy file ({exc})") from None
    if mask is None:
        raise MaskError(f"{file} is not a readable .npy or image file")
    mask = np.asarray(mask)
    shape = sequence.stack_shape
    if mask.ndim == 3 and mask.shape != shape and mask.shape[2] in (3, 4):
        mask = mask[..., 0]  # a colour image: its first channel
    if mask.shape != shape[1:] and mask.shape != shape:
        raise MaskError(f"mask of shape {mask.shape}; expected the frames' (H, W) = {shape[1:]} or "
                         f"(T, H, W) = {shape}")
    if not (mask.dtype == bool or np.issubdtype(mask.dtype, np.integer)):
        raise MaskError(f"mask of dtype {mask.dtype}; expected bool or integers (non-zero = hand may be here)")
    allowed = np.broadcast_to(mask.astype(bool), shape)  # one (H, W) mask stays one in memory
    if sequence.masks is not None:
        allowed = allowed & sequence.masks
    return sequence.with_masks(allowed)
