"""Depth rendering with MuJoCo's classic OpenGL renderer on an EGL context.

Many hypotheses are drawn into tiles of one offscreen buffer and read back with
one ``mjr_readPixels`` per buffer-full. The projection is set directly on the
scene's GL camera from :class:`~hand_fit_env.camera.Camera`, so a region of
interest is just another frustum: its pixels are the full image's pixels there.

Precision: the rasteriser's float arithmetic depends on where in the buffer a
tile lies, so the same pose drawn in two tiles (or in a region and in the full
frame) gives depth equal to within about 0.005 mm and, for about 1 % of poses, a
silhouette one edge pixel apart, not bit for bit (measured by
``scripts/egl_tile_rounding.py``, bounds in docs/backends.md).
"""

from __future__ import annotations

import copy
import os
import threading

import mujoco
import numpy as np

from hand_fit_env.camera import Camera, RegionOfInterest
from hand_fit_env.model import HandModel
from hand_fit_env.render.base import RendererError

EGL_HELP = (
    "MuJoCo's EGL renderer needs MUJOCO_GL=egl (or unset) and the EGL/Mesa system "
    "libraries; on Debian/Ubuntu: apt-get install libegl1 libgl1-mesa-dri "
    "(libegl-mesa0 for CPU rendering with llvmpipe)"
)


# The process that created the first EGL context. Mesa's EGL cannot start again in a
# child forked after that (eglInitialize hangs), so such a child gets an error instead.
_FIRST_CONTEXT_PID: int | None = None


def check_tessellation(tessellation: object) -> tuple[int, int] | None:
    """``(numslices, numstacks)`` as ints, or ``None``; ``ValueError`` unless slices >= 3 and stacks >= 2."""
    if tessellation is None:
        return None
    try:
        slices, stacks = (int(v) for v in tessellation)
        ok = (slices, stacks) == tuple(tessellation) and slices >= 3 and stacks >= 2
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise ValueError(f"tessellation must be two integers (numslices >= 3, numstacks >= 2), got {tessellation!r}")
    return slices, stacks


def _create_egl_context(width: int, height: int):
    global _FIRST_CONTEXT_PID
    gl = os.environ.get("MUJOCO_GL", "egl").lower()
    if gl != "egl":
        raise RendererError(f"MUJOCO_GL={gl!r} but the EGL backend was requested. {EGL_HELP}")
    if _FIRST_CONTEXT_PID is not None and _FIRST_CONTEXT_PID != os.getpid():
        raise RendererError(
            "this process was forked from one that had already created an EGL context, and EGL cannot start "
            "in such a child (it hangs). Start worker processes with the 'spawn' method, e.g. "
            "gym.make_vec('HandFit-v0', vectorization_mode='async', vector_kwargs={'context': 'spawn'}) "
            "in a script whose top-level code is under `if __name__ == \"__main__\":` (spawned workers import "
            "the main module again), or create the parent's environments after forking"
        )
    try:
        from mujoco.egl import GLContext
    except Exception as exc:  # ImportError, or an EGL library failing to load
        raise RendererError(f"could not load EGL ({exc}). {EGL_HELP}") from exc
    try:
        context = GLContext(width, height)
        context.make_current()
    except Exception as exc:
        raise RendererError(f"could not create an EGL context ({exc}). {EGL_HELP}") from exc
    _FIRST_CONTEXT_PID = _FIRST_CONTEXT_PID or os.getpid()
    return context


class EGLDepthRenderer:
    """Batched depth renderer: MuJoCo classic renderer on an EGL context.

    Args:
        model: the hand.
        camera: pinhole intrinsics; the MJCF camera ``camera_name`` gives the pose.
        camera_name: which MJCF camera is the depth camera.
        buffer_size: ``(width, height)`` of the offscreen buffer that holds the
            tiles; at least the camera image. Larger buffers mean fewer readbacks.
        tessellation: ``(numslices, numstacks)`` for the triangle meshes MuJoCo
            builds for spheres, capsules and ellipsoids; ``None`` keeps the MJCF's
            ``<visual><quality>`` (MuJoCo's default 28 x 16). Fewer triangles render
            faster on a software rasteriser and move depth by under a millimetre at
            (12, 6); the numbers are in ``docs/results/egl-throughput.md`` and ``docs/results/benchmark.md``.

    The renderer works on its own copy of ``model.mj_model`` and owns an EGL
    context; call :meth:`close` (or use ``with``) to free it.

    Threads: an EGL context is current in one thread at a time, so a renderer may
    only render in the thread that created it; other threads get a
    :class:`RendererError` (one renderer per thread is fine).
    """

    def __init__(
        self,
        model: HandModel,
        camera: Camera | None = None,
        *,
        camera_name: str = "depth",
        buffer_size: tuple[int, int] = (2048, 2048),
        tessellation: tuple[int, int] | None = None,
    ) -> None:
        self.model = model
        self.camera = camera if camera is not None else Camera()
        m = copy.copy(model.mj_model)
        cam_id = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, camera_name)
        if cam_id < 0:
            raise ValueError(
                f"{model.path}: no camera named {camera_name!r}; the MJCF needs a depth camera "
                f"(cameras: {[m.camera(i).name for i in range(m.ncam)]})"
            )
        self.camera.apply_to_model(m, cam_id)
        tessellation = check_tessellation(tessellation)
        if tessellation is not None:
            slices, stacks = tessellation
            m.vis.quality.numslices = slices
            m.vis.quality.numstacks = stacks
        self.tessellation = (int(m.vis.quality.numslices), int(m.vis.quality.numstacks))
        bw = max(int(buffer_size[0]), int(self.camera.width))
        bh = max(int(buffer_size[1]), int(self.camera.height))
        m.vis.global_.offwidth = bw
        m.vis.global_.offheight = bh
        self._model = m
        self._data = mujoco.MjData(m)
        self._context = None
        self._mjr = None
        self._owner_thread = threading.get_ident()
        self._context = _create_egl_context(bw, bh)
        try:
            self._mjr = mujoco.MjrContext(m, mujoco.mjtFontScale.mjFONTSCALE_100)
            mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._mjr)
            self._mjr.readDepthMap = mujoco.mjtDepthMap.mjDEPTH_ZEROFAR
        except Exception as exc:
            self.close()
            raise RendererError(f"could not create MuJoCo's GL render context ({exc}). {EGL_HELP}") from exc
        self._buffer_w, self._buffer_h = bw, bh
        self._scene = mujoco.MjvScene(m, maxgeom=max(64, 2 * m.ngeom))
        for flag, on in (
            (mujoco.mjtRndFlag.mjRND_SEGMENT, True),
            (mujoco.mjtRndFlag.mjRND_IDCOLOR, True),
            (mujoco.mjtRndFlag.mjRND_SHADOW, False),
            (mujoco.mjtRndFlag.mjRND_REFLECTION, False),
            (mujoco.mjtRndFlag.mjRND_SKYBOX, False),
            (mujoco.mjtRndFlag.mjRND_FOG, False),
            (mujoco.mjtRndFlag.mjRND_HAZE, False),
        ):
            self._scene.flags[flag] = on
        self._option = mujoco.MjvOption()
        self._mjv_camera = mujoco.MjvCamera()
        self._mjv_camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._mjv_camera.fixedcamid = cam_id
        extent = m.stat.extent
        self._znear = float(np.float32(m.vis.map.znear * extent))
        self._zfar = float(np.float32(m.vis.map.zfar * extent))
        # reverse-Z depth buffer -> metric depth, as mujoco.Renderer does it
        c = -(self._zfar + self._znear) / (self._zfar - self._znear)
        d = -(2.0 * self._zfar * self._znear) / (self._zfar - self._znear)
        self._c_coef = -0.5 * c - 0.5
        self._d_coef = -0.5 * d
        self._readback = np.empty((bh, bw), dtype=np.float32)

    @property
    def closed(self) -> bool:
        return self._mjr is None

    @property
    def buffer_size(self) -> tuple[int, int]:
        return self._buffer_w, self._buffer_h

    def tiles_per_readback(self, region: RegionOfInterest | None = None) -> int:
        region = region or self.camera.full_region
        return (self._buffer_w // region.width) * (self._buffer_h // region.height)

    def render(self, poses: np.ndarray, region: RegionOfInterest | None = None) -> np.ndarray:
        """Render ``poses`` ``(N, D)`` (mm, degrees) to ``(N, h, w)`` float32 depth in mm.

        ``region`` (default: the full image) selects the pixels to draw; depth is 0
        where no model is seen. Poses are not checked against the joint limits.
        """
        if self._mjr is None:
            raise RendererError("this renderer is closed; create a new one")
        if threading.get_ident() != self._owner_thread:
            raise RendererError(
                f"this renderer (and the environment that owns it) was created in thread {self._owner_thread} and "
                f"cannot be used from thread {threading.get_ident()}: its EGL context belongs to one thread. "
                "Environments are not thread-safe; create one per thread, or use a vector env"
            )
        poses = self.model.validate_poses(poses)
        region = region or self.camera.full_region
        sub = self.camera.crop(region)
        w, h = sub.width, sub.height
        cols = self._buffer_w // w
        rows = self._buffer_h // h
        per_readback = cols * rows
        n = poses.shape[0]
        out = np.empty((n, h, w), dtype=np.float32)
        if n == 0:
            return out
        self._context.make_current()
        left, right, bottom, top = sub.frustum(self._znear)
        qpos = self.model.pose_to_qpos(poses)
        m, d, scn = self._model, self._data, self._scene
        rect = mujoco.MjrRect(0, 0, w, h)
        for start in range(0, n, per_readback):
            count = min(per_readback, n - start)
            used_rows = -(-count // cols)
            for k in range(count):
                d.qpos[:] = qpos[start + k]
                mujoco.mj_kinematics(m, d)
                mujoco.mj_camlight(m, d)
                mujoco.mjv_updateScene(
                    m, d, self._option, None, self._mjv_camera, mujoco.mjtCatBit.mjCAT_ALL, scn
                )
                for glcam in (scn.camera[0], scn.camera[1]):
                    glcam.frustum_near = self._znear
                    glcam.frustum_far = self._zfar
                    glcam.frustum_center = 0.5 * (left + right)
                    glcam.frustum_width = 0.5 * (right - left)
                    glcam.frustum_bottom = bottom
                    glcam.frustum_top = top
                    glcam.orthographic = 0
                rect.left = (k % cols) * w
                rect.bottom = (k // cols) * h
                mujoco.mjr_render(rect, scn, self._mjr)
            read_h = used_rows * h
            read_w = min(count, cols) * w
            raw = self._readback[:read_h, :read_w]
            raw = np.ascontiguousarray(raw)
            mujoco.mjr_readPixels(None, raw, mujoco.MjrRect(0, 0, read_w, read_h), self._mjr)
            for k in range(count):
                r, c = divmod(k, cols)
                tile = raw[r * h:(r + 1) * h, c * w:(c + 1) * w][::-1]
                out[start + k] = self._to_millimetres(tile)
        return out

    def _to_millimetres(self, raw: np.ndarray) -> np.ndarray:
        background = raw <= 0.0
        metric = self._d_coef / (raw.astype(np.float64) + self._c_coef)
        mm = (1000.0 * metric).astype(np.float32)
        mm[background] = 0.0
        return mm

    def close(self) -> None:
        """Free the GL render context and the EGL context. Safe to call twice, and from any thread
        (from another thread, the GL objects go with the EGL context rather than one by one)."""
        if self._mjr is not None:
            if self._context is not None and threading.get_ident() == self._owner_thread:
                self._context.make_current()
                self._mjr.free()
            self._mjr = None
        if self._context is not None:
            self._context.free()
            self._context = None

    def __enter__(self) -> EGLDepthRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:
            pass
