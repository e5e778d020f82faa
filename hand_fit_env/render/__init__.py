"""Depth renderers behind one small protocol (:class:`DepthRenderer`)."""

from __future__ import annotations

from hand_fit_env.camera import Camera
from hand_fit_env.model import HandModel
from hand_fit_env.render.base import DepthRenderer, RendererError
from hand_fit_env.render.egl import EGL_HELP, EGLDepthRenderer

BACKENDS = ("egl",)


def make_renderer(
    model: HandModel,
    camera: Camera | None = None,
    backend: str = "egl",
    tessellation: tuple[int, int] | None = None,
) -> DepthRenderer:
    """Create a depth renderer for ``model`` seen by ``camera`` with ``backend``."""
    if backend == "egl":
        return EGLDepthRenderer(model, camera, tessellation=tessellation)
    raise ValueError(f"unknown renderer backend {backend!r}; available: {', '.join(BACKENDS)}")


__all__ = ["BACKENDS", "DepthRenderer", "EGLDepthRenderer", "EGL_HELP", "RendererError", "make_renderer"]
