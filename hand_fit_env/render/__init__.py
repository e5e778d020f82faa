"""Depth renderers behind one small protocol (:class:`DepthRenderer`)."""

from __future__ import annotations

from hand_fit_env.camera import Camera
from hand_fit_env.model import HandModel
from hand_fit_env.render.base import DepthRenderer, FusedDepthRenderer, RendererError
from hand_fit_env.render.egl import EGL_HELP, EGLDepthRenderer, check_tessellation
from hand_fit_env.render.raycast import RAYCAST_HELP, check_threads

BACKENDS = ("egl", "warp", "raycast")
#: where the ray caster casts: ``"cpu"`` (numba, this process's threads) or ``"cuda"`` (an NVIDIA GPU)
DEVICES = ("cpu", "cuda")


def check_renderer_options(backend: object, tessellation: object, threads: object = None,
                           device: object = "cpu") -> None:
    """Raise ``ValueError`` for an unknown backend or device, a bad tessellation or thread count, or an option
    the backend does not have, without creating anything."""
    if backend not in BACKENDS:
        raise ValueError(f"unknown renderer backend {backend!r}; available: {', '.join(BACKENDS)}")
    if device not in DEVICES:
        raise ValueError(f"unknown device {device!r}; available: {', '.join(DEVICES)}")
    if device != "cpu" and backend != "raycast":
        raise ValueError(f"device={device!r} applies to the 'raycast' backend, not {backend!r} (the 'egl' and "
                         "'warp' backends choose their own device)")
    check_tessellation(tessellation)
    if backend != "egl" and tessellation is not None:
        raise ValueError(f"tessellation applies to the 'egl' backend; {backend!r} traces exact primitives "
                         "(pass None)")
    if threads is not None:
        if backend != "raycast":
            raise ValueError(f"threads applies to the 'raycast' backend, not {backend!r} (pass None)")
        check_threads(threads)


def make_renderer(
    model: HandModel,
    camera: Camera | None = None,
    backend: str = "egl",
    tessellation: tuple[int, int] | None = None,
    threads: int | None = None,
    device: str = "cpu",
) -> DepthRenderer:
    """Create a depth renderer for ``model`` seen by ``camera`` with ``backend``: ``"egl"`` (MuJoCo's
    OpenGL renderer), ``"warp"`` (MuJoCo Warp) or ``"raycast"`` (analytic ray casting, numba: on the CPU, or
    with ``device="cuda"`` on an NVIDIA GPU, :class:`~hand_fit_env.render.cuda.CudaRaycastRenderer`)."""
    check_renderer_options(backend, tessellation, threads, device)
    if backend == "warp":
        from hand_fit_env.render.warp import WarpDepthRenderer

        return WarpDepthRenderer(model, camera)
    if backend == "raycast" and device == "cuda":
        from hand_fit_env.render.cuda import CudaRaycastRenderer

        return CudaRaycastRenderer(model, camera, threads=threads)
    if backend == "raycast":
        from hand_fit_env.render.raycast import RaycastDepthRenderer

        return RaycastDepthRenderer(model, camera, threads=threads)
    return EGLDepthRenderer(model, camera, tessellation=tessellation)


__all__ = ["BACKENDS", "DEVICES", "DepthRenderer", "EGLDepthRenderer", "EGL_HELP", "FusedDepthRenderer", "RAYCAST_HELP",
           "RendererError", "check_renderer_options", "check_tessellation", "make_renderer"]
