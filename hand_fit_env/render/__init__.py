"""Depth renderers behind one small protocol (:class:`DepthRenderer`)."""

from __future__ import annotations

from hand_fit_env.camera import Camera
from hand_fit_env.model import HandModel
from hand_fit_env.render.base import DepthRenderer, RendererError
from hand_fit_env.render.egl import EGL_HELP, EGLDepthRenderer, check_tessellation

BACKENDS = ("egl", "warp")


def check_renderer_options(backend: object, tessellation: object) -> None:
    """Raise ``ValueError`` for an unknown backend or a bad tessellation, without creating anything."""
    if backend not in BACKENDS:
        raise ValueError(f"unknown renderer backend {backend!r}; available: {', '.join(BACKENDS)}")
    check_tessellation(tessellation)
    if backend == "warp" and tessellation is not None:
        raise ValueError("tessellation applies to the 'egl' backend; 'warp' traces exact primitives (pass None)")


def make_renderer(
    model: HandModel,
    camera: Camera | None = None,
    backend: str = "egl",
    tessellation: tuple[int, int] | None = None,
) -> DepthRenderer:
    """Create a depth renderer for ``model`` seen by ``camera`` with ``backend`` (``"egl"`` or ``"warp"``)."""
    check_renderer_options(backend, tessellation)
    if backend == "warp":
        from hand_fit_env.render.warp import WarpDepthRenderer

        return WarpDepthRenderer(model, camera)
    return EGLDepthRenderer(model, camera, tessellation=tessellation)


__all__ = ["BACKENDS", "DepthRenderer", "EGLDepthRenderer", "EGL_HELP", "RendererError", "check_renderer_options",
           "make_renderer"]
