"""Depth rendering with MuJoCo Warp: ray-traced depth for many poses ("worlds") per launch.

One world per hypothesis: the poses go into the worlds' ``qpos``, then
``kinematics`` + ``camlight`` + ``refit_bvh`` + ``render`` trace every world's depth
image at once, on an NVIDIA GPU (``"cuda"``) or on the CPU (``"cpu"``, compiled by
Warp's bundled Clang). Primitives are exact (no tessellation), so depth differs from
the OpenGL renderer's tessellated capsules by a fraction of a millimetre; the test
suite checks the agreement (``tests/test_warp.py``).

A render context holds the camera's rays for one image size and region; contexts
are made on first use of a (region, launch size) pair (about 0.2 s on the CPU once
Warp's kernels are compiled and cached in ``~/.cache/warp``; the first process on a
machine compiles for several seconds) and the eight most recent are kept. Launch sizes
are powers of two up to ``max_worlds``; a short batch is padded by repeating its last
pose, and larger batches take several launches.

Install with ``pip install "hand-fit-env[warp]"`` (``mujoco-warp``, ``warp-lang``).
"""

from __future__ import annotations

import copy
import os
import sys
import tempfile
from collections import OrderedDict

import mujoco
import numpy as np

from hand_fit_env.camera import Camera, RegionOfInterest
from hand_fit_env.model import HandModel
from hand_fit_env.render.base import RendererError
from optimizers.checks import integer

WARP_HELP = 'the "warp" backend needs MuJoCo Warp: pip install "hand-fit-env[warp]" (mujoco-warp, warp-lang)'


def _import_warp():
    try:
        import warp as wp

        # Warp's own settings: no banner, no per-module compile lines on stdout (before Warp initialises)
        wp.config.quiet = True
        if hasattr(wp, "LOG_WARNING"):
            wp.config.log_level = wp.LOG_WARNING
        import mujoco_warp as mjw
    except ImportError as exc:
        raise RendererError(f"{WARP_HELP} ({exc})") from None
    return wp, mjw


#: what Warp's native library prints on a machine without an NVIDIA driver, where the CPU device is expected
_NO_DRIVER_LINE = "Could not find or load the NVIDIA CUDA driver"


def _init_warp(wp) -> None:
    """``wp.init()`` without the native "no CUDA driver" line on a machine without an NVIDIA driver
    (the CPU device is then the expected one); anything else Warp writes to stderr is kept."""
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile(mode="w+b") as captured:
        os.dup2(captured.fileno(), 2)
        try:
            wp.init()
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        captured.seek(0)
        text = captured.read().decode(errors="replace")
    kept = "".join(line for line in text.splitlines(keepends=True) if _NO_DRIVER_LINE not in line)
    if kept:
        sys.stderr.write(kept)


def default_device() -> str:
    """``"cuda"`` where Warp sees an NVIDIA GPU, else ``"cpu"``."""
    wp, _ = _import_warp()
    _init_warp(wp)
    return "cuda" if wp.is_cuda_available() else "cpu"


class _RegionContext:
    """Device data and a render context for ``nworld`` worlds seeing one region of the image."""

    def __init__(self, mjw, mj_model: mujoco.MjModel, cam_id: int, sub: Camera, nworld: int) -> None:
        self.nworld = nworld
        self.width, self.height = sub.width, sub.height
        mjm = copy.copy(mj_model)
        sub.apply_to_model(mjm, cam_id)
        self.model = mjw.put_model(mjm)
        self.data = mjw.make_data(mjm, nworld=nworld)
        self.context = mjw.create_render_context(
            mjm, nworld=nworld, cam_res=(sub.width, sub.height), render_rgb=False, render_depth=True,
            cam_active=[cam_id], use_textures=False, use_shadows=False, deterministic=True,
        )


class WarpDepthRenderer:
    """Batched depth renderer on MuJoCo Warp (GPU or CPU); same protocol as the EGL renderer.

    Args:
        model: the hand.
        camera: pinhole intrinsics (default Kinect v1).
        camera_name: the MJCF depth camera.
        device: ``"cuda"``, ``"cuda:1"``, ``"cpu"``; default :func:`default_device`.
        max_worlds: worlds per launch (default 256 on the CPU, 2048 on a GPU).
    """

    def __init__(self, model: HandModel, camera: Camera | None = None, *, camera_name: str = "depth",
                 device: str | None = None, max_worlds: int | None = None) -> None:
        self._wp, self._mjw = _import_warp()
        self.model = model
        self.camera = camera if camera is not None else Camera()
        self.device = device or default_device()
        integer("max_worlds", max_worlds, allow_none=True, whole_floats=True)
        self.max_worlds = int(max_worlds or (2048 if self.device.startswith("cuda") else 256))
        m = copy.copy(model.mj_model)
        self._cam_id = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, camera_name)
        if self._cam_id < 0:
            raise ValueError(f"{model.path}: no camera named {camera_name!r}; the MJCF needs a depth camera")
        self._mj_model = m
        self._far_mm = float(1000.0 * m.vis.map.zfar * m.stat.extent)
        self._contexts: OrderedDict[tuple, _RegionContext] = OrderedDict()
        self.cached_contexts = 8
        self._closed = False
        try:
            self._wp.get_device(self.device)
        except Exception as exc:
            raise RendererError(f"Warp has no device {self.device!r} ({exc})") from None

    @property
    def closed(self) -> bool:
        return self._closed

    def _context_for(self, region: RegionOfInterest, nworld: int) -> _RegionContext:
        key = (region, nworld)
        if key in self._contexts:
            self._contexts.move_to_end(key)
            return self._contexts[key]
        with self._wp.ScopedDevice(self.device):
            context = _RegionContext(self._mjw, self._mj_model, self._cam_id, self.camera.crop(region), nworld)
        self._contexts[key] = context
        while len(self._contexts) > self.cached_contexts:
            self._contexts.popitem(last=False)
        return context

    def render(self, poses: np.ndarray, region: RegionOfInterest | None = None) -> np.ndarray:
        """Render ``poses`` ``(N, D)`` (mm, degrees) to ``(N, h, w)`` float32 depth in mm (0 = nothing)."""
        if self._closed:
            raise RendererError("this renderer is closed; create a new one")
        poses = self.model.validate_poses(poses)
        region = region or self.camera.full_region
        n = poses.shape[0]
        out = np.empty((n, region.height, region.width), dtype=np.float32)
        if n == 0:
            return out
        qpos = self.model.pose_to_qpos(poses).astype(np.float32)
        nworld = min(self.max_worlds, 1 << (n - 1).bit_length())  # powers of two: few contexts
        context = self._context_for(region, nworld)
        wp, mjw = self._wp, self._mjw
        with wp.ScopedDevice(self.device):
            for start in range(0, n, nworld):
                chunk = qpos[start:start + nworld]
                count = chunk.shape[0]
                if count < nworld:  # pad: launch sizes never change
                    chunk = np.concatenate([chunk, np.repeat(chunk[-1:], nworld - count, axis=0)])
                context.data.qpos.assign(chunk)
                mjw.kinematics(context.model, context.data)
                mjw.camlight(context.model, context.data)
                mjw.refit_bvh(context.model, context.data, context.context)
                mjw.render(context.model, context.data, context.context)
                metres = context.context.depth_data.numpy()[:count]  # on the CPU a view: copied below
                mm = metres.reshape(count, region.height, region.width) * np.float32(1000.0)
                mm[(mm <= 0) | (mm >= self._far_mm)] = 0.0
                out[start:start + count] = mm
        return out

    def close(self) -> None:
        """Free the device buffers and render contexts. Safe to call twice."""
        self._contexts.clear()
        self._closed = True

    def __enter__(self) -> WarpDepthRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
