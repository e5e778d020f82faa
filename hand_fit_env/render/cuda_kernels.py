"""CUDA kernels of the ray caster's device path (:class:`~hand_fit_env.render.cuda.CudaRaycastRenderer`).

The host computes what is cheap and serial per hypothesis, on the CPU, with the CPU kernels' own code
(:func:`~hand_fit_env.render.raycast_kernels.cast_inputs`): forward kinematics, each drawn geom's pose in the
camera frame, its pixel box and the boxes' union. The device does what grows with the image: one thread block
per hypothesis, its threads over the pixels of the hypothesis's union box, each pixel's ray against every geom
whose box holds it (the same float32 entry tests as the CPU kernels, nearest entry between the near and far
planes), then, for scoring, the objective's sums reduced in the block (shared memory, a tree) so that only
four numbers per hypothesis come back: the depth residual's change from "nothing drawn", and the drawn,
overlapping and one-sided-drawn pixel counts. The residual of a frame with nothing drawn is the observed
frame's own (:class:`~hand_fit_env.render.raycast_kernels.ObservedFrame`'s prefix sums); a drawn pixel changes
it by ``min(|z - t|, T) - min(z, T)``, so pixels nothing draws are never read.

The ray-primitive entry tests are not written twice: the CPU kernels' functions (``_entry`` and what it
calls, ``_residual``) are compiled again as CUDA device functions from their Python source, with ``np`` bound
to a small module whose ``sqrt`` is ``math.sqrt`` (CUDA has no NumPy ufuncs) and every helper they call bound
to its device version (:func:`device_functions`).

Under numba's CUDA simulator (``NUMBA_ENABLE_CUDASIM=1``, set before numba is imported) the kernels run on the
CPU as Python, thread by thread: how the tests check them without a GPU (``tests/test_cuda.py``), and
``numba.cuda.compile_ptx`` compiles them for a GPU without one (numba-cuda and CUDA's libnvvm).
"""

from __future__ import annotations

import math
import types

import numpy as np
from numba import cuda, float64, int32

import hand_fit_env.render.raycast_kernels as rk

#: threads per block (one block per hypothesis); the reduction's shared arrays have this size
BLOCK = 128
#: the CPU kernels' functions compiled again for the device, each calling the others' device versions
SHARED = ("_sphere_entry", "_infinite_cylinder", "_capsule_entry", "_slab", "_cylinder_entry", "_box_entry",
          "_entry", "_residual")
_INF = np.float32(np.inf)


def device_functions() -> dict[str, object]:
    """The functions of :data:`SHARED` as CUDA device functions, by name (module docstring)."""
    numpy_on_device = types.ModuleType("numpy_on_device")
    numpy_on_device.sqrt = math.sqrt
    numpy_on_device.float32 = np.float32
    numpy_on_device.float64 = np.float64
    numpy_on_device.inf = np.inf
    namespace = dict(vars(rk))
    namespace["np"] = numpy_on_device
    for name in SHARED:
        source = getattr(rk, name).py_func
        clone = types.FunctionType(source.__code__, namespace, name, source.__defaults__, source.__closure__)
        namespace[name] = cuda.jit(device=True)(clone)  # its callees are looked up in `namespace`: device ones
    return {name: namespace[name] for name in SHARED}


_DEVICE = device_functions()
_entry = _DEVICE["_entry"]
_residual = _DEVICE["_residual"]


@cuda.jit(device=True)
def _nearest(n, y, x, geoms, boxes, kinds, sizes, columns, view):
    """The depth (float32 mm, inf: nothing) hypothesis ``n`` shows at pixel ``(y, x)``: the nearest entry of the
    ray through the pixel centre into a geom whose box holds the pixel, between the near and far planes.
    ``view``: ``(fy, cy, znear, zfar)`` float64."""
    fy, cy, znear, zfar = view[0], view[1], view[2], view[3]
    yn = (y - cy) / fy
    xn = columns[x]
    nearest = _INF
    for g in range(kinds.shape[0]):
        if not (boxes[n, g, 0] <= y < boxes[n, g, 1] and boxes[n, g, 2] <= x < boxes[n, g, 3]):
            continue
        exx, exy, exz = geoms[n, g, 3], geoms[n, g, 4], geoms[n, g, 5]
        eyx, eyy, eyz = geoms[n, g, 6], geoms[n, g, 7], geoms[n, g, 8]
        ezx, ezy, ezz = geoms[n, g, 9], geoms[n, g, 10], geoms[n, g, 11]
        t0, t1, t2 = geoms[n, g, 0], geoms[n, g, 1], geoms[n, g, 2]
        ox = np.float32(-(exx * t0 + eyx * t1 + ezx * t2))
        oy = np.float32(-(exy * t0 + eyy * t1 + ezy * t2))
        oz = np.float32(-(exz * t0 + eyz * t1 + ezz * t2))
        bx, by, bz = np.float32(eyx * yn + ezx), np.float32(eyy * yn + ezy), np.float32(eyz * yn + ezz)
        t = _entry(kinds[g], ox, oy, oz, bx + np.float32(exx) * xn, by + np.float32(exy) * xn,
                   bz + np.float32(exz) * xn, sizes[g, 0], sizes[g, 1], sizes[g, 2])
        if t >= znear and t <= zfar and t < nearest:
            nearest = t
    return nearest


@cuda.jit
def score_kernel(geoms, boxes, unions, kinds, sizes, columns, view, observed, one_sided, clamp, out):
    """``out[n] = (residual change, drawn, overlap, one-sided drawn)`` ``(N, 4)`` float64 of hypothesis
    ``n = blockIdx.x`` against ``observed`` ``(H, W)`` float32 mm (0: no hand, -1: unknown or one-sided) and the
    one-sided layer ``one_sided`` ``(H, W)`` float32 mm (``(1, 1)`` where there is none); ``geoms``
    ``(N, G, GEOM_FLOATS)``, ``boxes`` ``(N, G, BOX_INTS)``, ``unions`` ``(N, 4)``: :func:`cast_inputs`'s;
    ``kinds`` ``(G,)``, ``sizes`` ``(G, 3)`` float32 mm, ``columns`` ``(W,)`` float32."""
    n = cuda.blockIdx.x
    tid = cuda.threadIdx.x
    residuals = cuda.shared.array(BLOCK, float64)
    counts = cuda.shared.array((3, BLOCK), int32)
    y0, y1, x0, x1 = unions[n, 0], unions[n, 1], unions[n, 2], unions[n, 3]
    width = x1 - x0
    area = (y1 - y0) * width if (y1 > y0 and width > 0) else 0
    layered = one_sided.shape[0] == observed.shape[0]
    change = 0.0
    drawn = 0
    overlap = 0
    drawn_one_sided = 0
    for p in range(tid, area, cuda.blockDim.x):
        y = y0 + p // width
        x = x0 + p - (p // width) * width
        t = _nearest(n, y, x, geoms, boxes, kinds, sizes, columns, view)
        if t < _INF:
            z = observed[y, x]
            if z >= 0:
                drawn += 1
                overlap += 1 if z > 0 else 0
                change += _residual(t, z, clamp) - min(z, clamp)
            elif layered and one_sided[y, x] > 0:
                change += _residual(t, one_sided[y, x], clamp)
                drawn += 1
                overlap += 1
                drawn_one_sided += 1
    residuals[tid] = change
    counts[0, tid] = drawn
    counts[1, tid] = overlap
    counts[2, tid] = drawn_one_sided
    cuda.syncthreads()
    step = BLOCK // 2
    while step > 0:
        if tid < step:
            residuals[tid] += residuals[tid + step]
            for k in range(3):
                counts[k, tid] += counts[k, tid + step]
        cuda.syncthreads()
        step //= 2
    if tid == 0:
        out[n, 0] = residuals[0]
        out[n, 1] = counts[0, 0]
        out[n, 2] = counts[1, 0]
        out[n, 3] = counts[2, 0]


@cuda.jit
def render_kernel(geoms, boxes, unions, kinds, sizes, columns, view, region, out):
    """Depth images ``out`` ``(N, h, w)`` float32 mm (zeros on entry, 0 = nothing) of the ``region``
    ``(y0, y1, x0, x1)`` of hypothesis ``n = blockIdx.x``; the arguments as :func:`score_kernel`'s."""
    n = cuda.blockIdx.x
    y0, y1 = max(unions[n, 0], region[0]), min(unions[n, 1], region[1])
    x0, x1 = max(unions[n, 2], region[2]), min(unions[n, 3], region[3])
    width = x1 - x0
    area = (y1 - y0) * width if (y1 > y0 and width > 0) else 0
    for p in range(cuda.threadIdx.x, area, cuda.blockDim.x):
        y = y0 + p // width
        x = x0 + p - (p // width) * width
        t = _nearest(n, y, x, geoms, boxes, kinds, sizes, columns, view)
        if t < _INF:
            out[n, y - region[0], x - region[2]] = t
