"""Depth by analytic ray casting of MuJoCo's primitives, with the matching error's pixel sums fused in.

:class:`RaycastDepthRenderer` reads the compiled ``MjModel`` (geom types, sizes and
frames, the body tree, the camera's pose) and casts one ray per pixel centre against
the exact spheres, capsules, ellipsoids, cylinders and boxes, on the CPU, in numba
kernels (:mod:`hand_fit_env.render.raycast_kernels`), run by a few Python threads over
the parts of a batch (the kernels release the GIL). Rays are cast only inside each geom's projected bounding box.

Two paths:

- :meth:`RaycastDepthRenderer.render`: depth images, as every backend (pictures,
  ``render_pose``, synthetic frames);
- :meth:`RaycastDepthRenderer.pixel_sums`: the six pixel sums of the objective
  (:class:`~hand_fit_env.objective.PixelSums`) against an observed frame, reduced
  in the same pass as the rays, exact full-frame sums; no depth image is stored.

What is drawn follows MuJoCo's default visualisation: geoms of groups 0-2 whose
alpha (the geom's ``rgba``, or its material's where the geom keeps the default
colour) is not 0. A drawn mesh, plane, height field or SDF geom is refused; use
``backend="egl"`` for such models.

Install with ``pip install "hand-fit-env[raycast]"`` (numba). The kernels compile on
first use (the times: ``docs/raycast.md``) and are cached on disk by numba
(``__pycache__`` beside the module, or ``NUMBA_CACHE_DIR``), so later processes load
them.
"""

from __future__ import annotations

import copy
import os
from dataclasses import dataclass
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from hand_fit_env.camera import Camera, RegionOfInterest
from hand_fit_env.model import HandModel
from hand_fit_env.objective import PixelSums, checked_one_sided, checked_unknown
from hand_fit_env.render.base import RendererError
from hand_fit_env.render.workers import PartWorkers
from optimizers.checks import integer

if TYPE_CHECKING:
    from hand_fit_env.render.raycast_kernels import ModelArrays, ObservedFrame

RAYCAST_HELP = 'the "raycast" backend needs numba: pip install "hand-fit-env[raycast]"'

_SUPPORTED = {
    int(mujoco.mjtGeom.mjGEOM_SPHERE): "sphere",
    int(mujoco.mjtGeom.mjGEOM_CAPSULE): "capsule",
    int(mujoco.mjtGeom.mjGEOM_ELLIPSOID): "ellipsoid",
    int(mujoco.mjtGeom.mjGEOM_CYLINDER): "cylinder",
    int(mujoco.mjtGeom.mjGEOM_BOX): "box",
}
_DEFAULT_GEOM_RGBA = (0.5, 0.5, 0.5, 1.0)
_DRAWN_GROUPS = range(3)  # mjvOption's default geomgroup: groups 0, 1, 2 on


def _kernels():
    """The kernel module (:mod:`hand_fit_env.render.raycast_kernels`), imported on first use; ``RendererError``
    without numba. Imported as a submodule, not through this package's ``__init__``, which imports this module."""
    try:
        import hand_fit_env.render.raycast_kernels as raycast_kernels
    except ImportError as exc:
        raise RendererError(f"{RAYCAST_HELP} ({exc})") from None
    return raycast_kernels


def max_threads() -> int:
    """Threads available to the kernels (numba's ``NUMBA_NUM_THREADS``: all cores unless set)."""
    import numba

    return int(numba.config.NUMBA_NUM_THREADS)


def check_threads(threads: object) -> int | None:
    """``threads`` as an int, or ``None`` (all cores); ``ValueError`` unless an integer >= 1."""
    return integer("threads", threads, allow_none=True, none_means="all cores")


def _geom_alpha(m: mujoco.MjModel, g: int) -> float:
    rgba = m.geom_rgba[g]
    if m.geom_matid[g] >= 0 and tuple(np.float32(rgba)) == tuple(np.float32(_DEFAULT_GEOM_RGBA)):
        return float(m.mat_rgba[m.geom_matid[g]][3])
    return float(rgba[3])


def _drawn_geoms(m: mujoco.MjModel, source: str) -> np.ndarray:
    """Ids ``(G,)`` int64 of the geoms MuJoCo's default visualisation draws; ``ValueError`` for a drawn geom of
    an unsupported type."""
    drawn = []
    for g in range(m.ngeom):
        if int(m.geom_group[g]) not in _DRAWN_GROUPS or _geom_alpha(m, g) == 0.0:
            continue  # MuJoCo's default visualisation does not draw it either
        kind = int(m.geom_type[g])
        if kind not in _SUPPORTED:
            name = m.geom(g).name or f"#{g}"
            type_name = mujoco.mjtGeom(kind).name.removeprefix("mjGEOM_").lower()
            raise ValueError(
                f"{source}: geom {name!r} is a {type_name}; the raycast backend traces spheres, capsules, "
                "ellipsoids, cylinders and boxes only. Use backend='egl' (MuJoCo's renderer) for this model, "
                "or move the geom to group 3 or higher to leave it undrawn")
        drawn.append(g)
    return np.asarray(drawn, dtype=np.int64)


def _extents(types: np.ndarray, size_mm: np.ndarray) -> np.ndarray:
    """Half-extents ``(G, 3)`` mm of each geom's oriented bounding box, from its type ``(G,)`` (mjtGeom) and
    MuJoCo size ``(G, 3)`` mm."""
    extent = np.empty_like(size_mm)
    for k, (kind, s) in enumerate(zip(types, size_mm, strict=True)):
        if kind == int(mujoco.mjtGeom.mjGEOM_SPHERE):
            extent[k] = (s[0], s[0], s[0])
        elif kind == int(mujoco.mjtGeom.mjGEOM_CAPSULE):
            extent[k] = (s[0], s[0], s[1] + s[0])
        elif kind == int(mujoco.mjtGeom.mjGEOM_CYLINDER):
            extent[k] = (s[0], s[0], s[1])
        else:  # ellipsoid, box: the three half-sizes
            extent[k] = s
    return extent


@dataclass(frozen=True)
class RaycastScene:
    """What the kernels read from a compiled model: the body tree and the drawn geoms (``arrays``), and the
    depth camera's pose and clip planes.

    Lengths in metres, except ``arrays.geom_size``, ``arrays.geom_extent`` and the clip planes
    ``znear_mm``/``zfar_mm``, in millimetres. The camera's intrinsics are not here: they come from
    :class:`~hand_fit_env.camera.Camera` (:class:`RaycastDepthRenderer` joins both into the kernels'
    :class:`~hand_fit_env.render.raycast_kernels.View`).
    """

    geom_ids: np.ndarray  # (G,) MuJoCo ids of the drawn geoms, in the order of arrays' geom rows
    arrays: ModelArrays
    cam_pos: np.ndarray  # (3,) m
    cam_axes: np.ndarray  # (3, 3) rows: the camera's x right, y down, z forward in the world
    znear_mm: float
    zfar_mm: float

    @classmethod
    def from_model(cls, m: mujoco.MjModel, camera_name: str = "depth", source: str = "model") -> RaycastScene:
        """Read ``m``; ``ValueError`` for a drawn geom of an unsupported type or a moving camera;
        ``RendererError`` without numba."""
        cam_id = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, camera_name)
        if cam_id < 0:
            raise ValueError(f"{source}: no camera named {camera_name!r}; the MJCF needs a depth camera "
                             f"(cameras: {[m.camera(i).name for i in range(m.ncam)]})")
        if int(m.body_weldid[m.cam_bodyid[cam_id]]) != 0 or int(m.cam_mode[cam_id]) != int(
                mujoco.mjtCamLight.mjCAMLIGHT_FIXED):
            raise ValueError(f"{source}: camera {camera_name!r} moves with the model (it is on a jointed body or "
                             "tracks one); the raycast backend needs a camera fixed in the world, use "
                             "backend='egl'")
        for j in range(m.njnt):
            if int(m.jnt_type[j]) not in (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)):
                raise ValueError(f"{source}: joint {m.joint(j).name!r} is not a hinge or slide; the raycast "
                                 "backend's kinematics handle those only, use backend='egl'")
        ids = _drawn_geoms(m, source)
        size_mm = 1000.0 * np.asarray(m.geom_size[ids], dtype=np.float64).reshape(-1, 3)
        data = mujoco.MjData(m)
        mujoco.mj_kinematics(m, data)
        mujoco.mj_camlight(m, data)
        xmat = data.cam_xmat[cam_id].reshape(3, 3)
        cam_axes = np.stack([xmat[:, 0], -xmat[:, 1], -xmat[:, 2]])  # MuJoCo looks along -z with y up
        extent_scale = float(m.stat.extent)

        def ints(a):
            return np.ascontiguousarray(a, dtype=np.int64)

        def floats(a):
            return np.ascontiguousarray(a, dtype=np.float64)

        arrays = _kernels().ModelArrays(
            body_parent=ints(m.body_parentid), body_jntadr=ints(m.body_jntadr), body_jntnum=ints(m.body_jntnum),
            body_pos=floats(m.body_pos), body_quat=floats(m.body_quat), jnt_type=ints(m.jnt_type),
            jnt_qposadr=ints(m.jnt_qposadr), jnt_pos=floats(m.jnt_pos), jnt_axis=floats(m.jnt_axis),
            qpos0=floats(m.qpos0), geom_body=ints(m.geom_bodyid[ids]), geom_pos=floats(m.geom_pos[ids]),
            geom_quat=floats(m.geom_quat[ids]), geom_type=ints(m.geom_type[ids]), geom_size=floats(size_mm),
            geom_extent=floats(_extents(m.geom_type[ids], size_mm)))
        return cls(
            geom_ids=ids, arrays=arrays, cam_pos=floats(data.cam_xpos[cam_id]), cam_axes=floats(cam_axes),
            # the same near and far planes as the EGL renderer (float32, as OpenGL holds them)
            znear_mm=1000.0 * float(np.float32(m.vis.map.znear * extent_scale)),
            zfar_mm=1000.0 * float(np.float32(m.vis.map.zfar * extent_scale)),
        )


class RaycastDepthRenderer:
    """Batched depth renderer and fused objective by analytic ray casting on the CPU (numba).

    Args:
        model: the hand; its compiled ``MjModel`` gives every geom, the tree and the camera.
        camera: pinhole intrinsics (default Kinect v1); the MJCF camera ``camera_name`` gives
            the pose, which must be fixed in the world.
        camera_name: the MJCF depth camera.
        threads: threads over the hypotheses of a batch; ``None`` (default) uses all cores
            (numba's ``NUMBA_NUM_THREADS``, which also caps it). Results do not depend on it.

    Raises:
        RendererError: numba is not installed (the ``[raycast]`` extra).
        ValueError: a drawn geom of an unsupported type, a moving camera, other joints than
            hinges and slides, or a bad ``threads``.

    Depth is the exact primitive's, along the optical axis, for rays through pixel
    centres; a pixel sees the nearest entry point between the model's near and far planes
    (``vis.map.znear``/``zfar`` times ``stat.extent``, as the EGL renderer). The threads are
    this renderer's own (started at the first batch, again in a forked child, stopped by
    :meth:`close`); one renderer is not to be used from two threads at once.
    """

    def __init__(self, model: HandModel, camera: Camera | None = None, *, camera_name: str = "depth",
                 threads: int | None = None) -> None:
        self._k = _kernels()
        self.model = model
        self.camera = camera if camera is not None else Camera()
        limit = max_threads()
        threads = check_threads(threads)
        if threads is not None and threads > limit:
            raise ValueError(f"threads={threads} is more than the {limit} numba may use (NUMBA_NUM_THREADS)")
        self._threads = threads or limit
        self.scene = s = RaycastScene.from_model(copy.copy(model.mj_model), camera_name, str(model.path))
        c, k = self.camera, self._k
        self._view = k.View(cam_pos=s.cam_pos, cam_axes=s.cam_axes, fx=float(c.fx), fy=float(c.fy), cx=float(c.cx),
                            cy=float(c.cy), znear=s.znear_mm, zfar=s.zfar_mm,
                            columns=((np.arange(c.width) - c.cx) / c.fx).astype(np.float32))
        self._full = np.array([0, c.height, 0, c.width], dtype=np.int64)
        rows, nbody, ngeom = self._threads, len(s.arrays.body_parent), max(len(s.geom_ids), 1)
        # a scratch row of its own for each thread, each buffer allocated apart (no cache line written by two threads)
        self._rows = [k.Scratch(zbufs=np.full((1, c.height, c.width), np.inf, dtype=np.float32),
                                extents=np.empty((1, c.height, 2), dtype=np.int64),
                                bounds=np.empty((1, 3, c.height), dtype=np.float64),
                                bodies=np.empty((1, nbody, k.BODY_FLOATS), dtype=np.float64),
                                geoms=np.empty((1, ngeom, k.GEOM_FLOATS), dtype=np.float64),
                                boxes=np.empty((1, ngeom, k.BOX_INTS), dtype=np.int64),
                                counts=np.zeros((1, k.COUNTS), dtype=np.int64)) for _ in range(rows)]
        self._pool: PartWorkers | None = None
        self._pool_pid: int | None = None
        self._closed = False

    @property
    def threads(self) -> int:
        """Threads over the hypotheses of a batch (fixed at construction)."""
        return self._threads

    @property
    def closed(self) -> bool:
        return self._closed

    def work_counts(self) -> dict[str, int]:
        """What the kernels did since this renderer was made, over all its threads: ``hypotheses`` traced,
        ``ray_tests`` (one pixel's ray against one geom: the pixels of each geom's pixel box, narrowed row by row
        to the columns the geom can cover and padded to whole SIMD vectors; a pixel two geoms may cover is
        tested twice, one no geom's box holds not at all) and ``pixels_summed`` (the pixels the objective's
        sums read one by one: each traced row's columns in use; the rest of the frame comes from prefix sums).
        """
        total = np.sum([row.counts[0] for row in self._rows], axis=0)
        return {"hypotheses": int(total[self._k.COUNT_HYPOTHESES]), "ray_tests": int(total[self._k.COUNT_RAY_TESTS]),
                "pixels_summed": int(total[self._k.COUNT_PIXELS_SUMMED])}

    def _check_open(self) -> None:
        if self._closed:
            raise RendererError("this renderer is closed; create a new one")

    def _run(self, kernel, batch: int) -> None:
        """``kernel(scratch_row, taken)`` in as many threads as there are hypotheses, at most :attr:`threads`
        (the calling thread is one), each with its own scratch row and all with one counter ``taken``
        ``(1,)`` int64 from which the kernel takes the batch's hypotheses one at a time (a thread that is
        slower to start or to run takes fewer); exceptions are raised here."""
        threads = min(self._threads, batch)
        taken = np.zeros(1, dtype=np.int64)
        rows = self._rows
        if threads <= 1:
            kernel(rows[0], taken)
            return
        self._workers().run(lambda: kernel(rows[0], taken), [(kernel, (rows[t], taken)) for t in range(1, threads)])

    def _workers(self) -> PartWorkers:
        """This renderer's ``threads - 1`` worker threads (each renderer has its own; idle ones cost no CPU),
        made again in a forked child (a fork copies no thread)."""
        if self._pool is None or self._pool_pid != os.getpid():
            self._pool = PartWorkers(self._threads - 1, "raycast")
            self._pool_pid = os.getpid()
        return self._pool

    def _qpos(self, poses: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(self.model.pose_to_qpos(self.model.validate_poses(poses)), dtype=np.float64)

    def render(self, poses: np.ndarray, region: RegionOfInterest | None = None) -> np.ndarray:
        """Render ``poses`` ``(N, D)`` (mm, degrees) to ``(N, h, w)`` float32 depth in mm (0 = nothing).

        ``region`` (default: the full image) selects the pixels; they equal the full image's
        pixels there bit for bit.
        """
        self._check_open()
        qpos = self._qpos(poses)
        region = region or self.camera.full_region
        self.camera.crop(region)  # refuses a region outside the image
        out = np.empty((qpos.shape[0], region.height, region.width), dtype=np.float32)
        if qpos.shape[0]:
            box = np.array([region.y0, region.y1, region.x0, region.x1], dtype=np.int64)
            arrays, view, render = self.scene.arrays, self._view, self._k.render_batch
            self._run(lambda rows, taken: render(qpos, arrays, view, box, rows, out, taken), qpos.shape[0])
        return out

    def observe(self, observed_mm: np.ndarray, depth_clamp_mm: float,
                unknown: np.ndarray | None = None, one_sided: np.ndarray | None = None) -> ObservedFrame:
        """Prepare the segmented observed depth ``(H, W)`` mm for :meth:`pixel_sums`: its prefix sums of
        ``min(z, T)`` with ``T`` = ``depth_clamp_mm`` (:class:`~hand_fit_env.render.raycast_kernels.ObservedFrame`).
        ``unknown`` ``(H, W)`` bool: no-data pixels that add to no sum (stored as depth -1 there); ``one_sided``
        ``(H, W)`` bool: observed pixels that add only where drawn (stored as depth -1, their depth kept in the
        frame's ``one_sided`` layer)."""
        depth = np.ascontiguousarray(observed_mm, dtype=np.float32)
        if depth.shape != self.camera.shape:
            raise ValueError(f"observed depth has shape {depth.shape}, expected {self.camera.shape}")
        hand = depth > 0
        layer = np.zeros((0, 0), dtype=np.float32)  # read only in the rows marked in `rows`
        rows = np.zeros(depth.shape[0], dtype=np.bool_)
        if unknown is not None:
            depth = np.where(checked_unknown(unknown, hand), np.float32(-1), depth)
        if one_sided is not None and np.any(checked_one_sided(one_sided, hand)):
            layer = np.where(one_sided, depth, np.float32(0))
            rows = one_sided.any(axis=1)
            depth = np.where(one_sided, np.float32(-1), depth)
        clamp = np.float32(depth_clamp_mm)
        row_prefix = np.empty((depth.shape[0], depth.shape[1] + 1))  # of min(z, T): what a pixel drawn by none adds
        rows_prefix = np.empty(depth.shape[0] + 1)
        pixels = self._k.prefix_sums(depth, clamp, row_prefix, rows_prefix)
        return self._k.ObservedFrame(depth, int(pixels), row_prefix, rows_prefix, clamp, layer, rows)

    def pixel_sums(self, poses: np.ndarray, frame: ObservedFrame) -> PixelSums:
        """The objective's pixel sums of ``poses`` ``(N, D)`` against ``frame``, over the full image.

        Equal to :func:`~hand_fit_env.objective.pixel_sums` of :meth:`render`'s images (the
        same float32 depth per pixel; the residual's float64 sum may differ in the last bits
        from numpy's summation order).
        """
        self._check_open()
        if frame.depth.shape != self.camera.shape:
            raise ValueError(f"the observed frame is {frame.depth.shape}, this renderer's image {self.camera.shape}; "
                             "prepare it with this renderer's observe()")
        qpos = self._qpos(poses)
        raw = np.zeros((qpos.shape[0], 4), dtype=np.float64)
        if qpos.shape[0]:
            arrays, view, full, score = self.scene.arrays, self._view, self._full, self._k.score_batch
            self._run(lambda rows, taken: score(qpos, arrays, view, full, frame, rows, raw, taken), qpos.shape[0])
        # observed: the frame's hand pixels and the one-sided pixels drawn
        return PixelSums.from_counts(raw[:, 0], float(frame.pixels) + raw[:, 3], raw[:, 1], raw[:, 2])

    def kinematics(self, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The kernels' forward kinematics of ``poses`` ``(N, D)``: body poses ``(N, nbody, BODY_FLOATS)``
        (xpos in m, xquat, row-major xmat, MuJoCo's body order) and the drawn geoms in the camera
        frame ``(N, G, GEOM_FLOATS)`` (centre in mm, row-major rotation geom -> camera); the offsets
        within a row are those of :mod:`~hand_fit_env.render.raycast_kernels` (``BODY_XPOS``, ...)."""
        self._check_open()
        qpos = self._qpos(poses)
        k, s = self._k, self.scene
        bodies = np.zeros((qpos.shape[0], len(s.arrays.body_parent), k.BODY_FLOATS))
        geoms = np.zeros((qpos.shape[0], len(s.geom_ids), k.GEOM_FLOATS))
        k.kinematics_serial(qpos, s.arrays, self._view, bodies, geoms)
        return bodies, geoms

    def close(self) -> None:
        """Stop the threads and free the scratch buffers. Safe to call twice."""
        if self._pool is not None and self._pool_pid == os.getpid():
            self._pool.close()
        self._pool = None
        self._rows = None
        self._closed = True

    def __enter__(self) -> RaycastDepthRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
