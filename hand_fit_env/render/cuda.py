"""The ray caster on an NVIDIA GPU: the CPU ray caster's scene and kinematics, its pixels cast on the device.

:class:`CudaRaycastRenderer` is the ``"raycast"`` backend with ``device="cuda"``. It reads the model as
:class:`~hand_fit_env.render.raycast.RaycastDepthRenderer` does (the same drawn geoms, camera, clip planes and
checks), computes each batch's kinematics and pixel boxes on the CPU with the CPU kernels' code, and casts the
pixels on the GPU with :mod:`~hand_fit_env.render.cuda_kernels`, where the objective's sums are reduced per
hypothesis: a batch sends the geoms' poses (``N x G x 12`` float64) and boxes, and gets ``N x 4`` numbers back.
The observed frame is sent once per frame (:meth:`observe`).

Install numba's CUDA target (``pip install "hand-fit-env[cuda]"``: numba-cuda; a CUDA driver and toolkit on
the machine). Without a GPU, ``NUMBA_ENABLE_CUDASIM=1`` (set before numba is imported) runs the same kernels
on the CPU, slowly, as the tests do.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from hand_fit_env.camera import Camera, RegionOfInterest
from hand_fit_env.model import HandModel
from hand_fit_env.objective import PixelSums
from hand_fit_env.render.base import RendererError
from hand_fit_env.render.raycast import RaycastDepthRenderer

CUDA_HELP = 'device="cuda" needs numba\'s CUDA target and a GPU: pip install "hand-fit-env[cuda]"'


def _cuda_kernels():
    try:
        from numba import cuda

        import hand_fit_env.render.cuda_kernels as cuda_kernels
    except ImportError as exc:  # pragma: no cover - numba is there wherever the raycast backend is
        raise RendererError(CUDA_HELP) from exc
    if not cuda.is_available():
        raise RendererError(f"no CUDA device is available ({CUDA_HELP}; NUMBA_ENABLE_CUDASIM=1 simulates one)")
    return cuda, cuda_kernels


class DeviceFrame(NamedTuple):
    """An observed frame prepared for the device: the CPU's :class:`ObservedFrame` and its arrays on the GPU."""

    host: object  # raycast_kernels.ObservedFrame
    depth: object  # (H, W) float32 device array
    one_sided: object  # (H, W) float32 device array, or (1, 1) where no pixel is one-sided


class CudaRaycastRenderer(RaycastDepthRenderer):
    """Depth images and fused pixel sums of the ray caster, cast on a CUDA device (module docstring).

    Results equal the CPU ray caster's up to float32 rounding in the entry tests and the order of the
    residual's sums (``tests/test_cuda.py`` states the bounds). ``threads`` is the CPU ray caster's (unused
    by the device path).
    """

    def __init__(self, model: HandModel, camera: Camera | None = None, *, camera_name: str = "depth",
                 threads: int | None = None) -> None:
        self._cuda, self._ck = _cuda_kernels()
        super().__init__(model, camera, camera_name=camera_name, threads=threads)
        arrays, view, cuda = self.scene.arrays, self._view, self._cuda
        self._kinds = cuda.to_device(np.ascontiguousarray(arrays.geom_type, dtype=np.int64))
        self._sizes = cuda.to_device(np.ascontiguousarray(arrays.geom_size, dtype=np.float32))
        self._columns = cuda.to_device(view.columns)
        self._view_scalars = cuda.to_device(np.array([view.fy, view.cy, view.znear, view.zfar], dtype=np.float64))
        self.device_hypotheses = 0  # hypotheses cast on the device so far
        self.device_pixels = 0  # pixels of their union boxes (each a ray against the geoms whose box holds it)

    def work_counts(self) -> dict[str, int]:
        """What the device path did since this renderer was made: ``hypotheses`` cast and ``pixels_cast`` (the
        pixels of their union boxes, each ray tested against the geoms whose box holds the pixel)."""
        return {"hypotheses": self.device_hypotheses, "pixels_cast": self.device_pixels}

    def _device_inputs(self, poses: np.ndarray, region: np.ndarray):
        """The batch's geoms, boxes and unions on the device, and the unions on the host."""
        k, qpos = self._k, self._qpos(poses)
        n, g = qpos.shape[0], max(len(self.scene.geom_ids), 1)
        geoms = np.zeros((n, g, k.GEOM_FLOATS))
        boxes = np.zeros((n, g, k.BOX_INTS), dtype=np.int64)
        unions = np.zeros((n, 4), dtype=np.int64)
        # the kinematics in this renderer's CPU threads, as the CPU ray caster shares a batch (_run)
        arrays, view = self.scene.arrays, self._view
        self._run(lambda rows, taken: k.cast_inputs(qpos, arrays, view, region, rows, geoms, boxes, unions, taken), n)
        self.device_hypotheses += n
        self.device_pixels += int(np.sum(np.clip(unions[:, 1] - unions[:, 0], 0, None)
                                         * np.clip(unions[:, 3] - unions[:, 2], 0, None)))
        cuda = self._cuda
        return cuda.to_device(geoms), cuda.to_device(boxes), cuda.to_device(unions), n

    def render(self, poses: np.ndarray, region: RegionOfInterest | None = None) -> np.ndarray:
        """Depth images ``(N, h, w)`` float32 mm (0 = nothing) of ``poses`` ``(N, D)`` over ``region`` (default:
        the full image), cast on the device."""
        self._check_open()
        region = region or self.camera.full_region
        self.camera.crop(region)  # refuses a region outside the image
        box = np.array([region.y0, region.y1, region.x0, region.x1], dtype=np.int64)
        geoms, boxes, unions, n = self._device_inputs(poses, box)
        out = self._cuda.to_device(np.zeros((n, region.height, region.width), dtype=np.float32))
        if n:
            self._ck.render_kernel[n, self._ck.BLOCK](geoms, boxes, unions, self._kinds, self._sizes, self._columns,
                                                      self._view_scalars, self._cuda.to_device(box), out)
        return out.copy_to_host()

    def observe(self, observed_mm: np.ndarray, depth_clamp_mm: float, unknown: np.ndarray | None = None,
                one_sided: np.ndarray | None = None) -> DeviceFrame:
        """The CPU ray caster's prepared frame (:meth:`RaycastDepthRenderer.observe`), sent to the device."""
        host = super().observe(observed_mm, depth_clamp_mm, unknown, one_sided)
        layer = host.one_sided if host.one_sided.size else np.zeros((1, 1), dtype=np.float32)
        return DeviceFrame(host, self._cuda.to_device(host.depth), self._cuda.to_device(layer))

    def pixel_sums(self, poses: np.ndarray, frame: DeviceFrame) -> PixelSums:
        """The objective's pixel sums of ``poses`` ``(N, D)`` against ``frame`` over the full image, reduced on the
        device."""
        self._check_open()
        if not isinstance(frame, DeviceFrame):
            raise ValueError("prepare the observed frame with this renderer's observe()")
        host = frame.host
        geoms, boxes, unions, n = self._device_inputs(poses, self._full)
        raw = np.zeros((n, 4), dtype=np.float64)
        if n:
            out = self._cuda.to_device(raw)
            self._ck.score_kernel[n, self._ck.BLOCK](geoms, boxes, unions, self._kinds, self._sizes, self._columns,
                                                     self._view_scalars, frame.depth, frame.one_sided, host.clamp,
                                                     out)
            raw = out.copy_to_host()
        residual = float(host.rows_prefix[-1]) + raw[:, 0]  # nothing drawn, then each drawn pixel's change
        return PixelSums.from_counts(residual, float(host.pixels) + raw[:, 3], raw[:, 1], raw[:, 2])
