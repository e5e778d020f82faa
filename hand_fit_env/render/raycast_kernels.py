"""Numba kernels of the ray-casting backend (:mod:`hand_fit_env.render.raycast`).

One hypothesis at a time, in one thread, with no allocation:

1. forward kinematics over the body tree (hinge and slide joints), MuJoCo's
   ``mj_kinematics`` formulas, in metres;
2. each drawn geom moved into the depth camera's frame (OpenCV axes, millimetres)
   and its oriented bounding box projected to a pixel box;
3. for every pixel of a geom's box (of its row span there, where the geom is
   wholly in front of the camera: exact for every primitive but the cylinder), the ray through the pixel centre is
   intersected with the exact primitive in the geom's own frame; the nearest
   entry point with ``znear <= depth <= zfar`` wins (a z-buffer over each row's
   extent, the columns some geom's span reached);
4. either the z-buffer is written out as a depth image (``render``), or the
   objective's pixel sums are reduced against the observed frame in the same pass
   (``score``): no ``N x H x W`` array is ever built.

Rays are parametrised by depth: the ray of pixel ``(u, v)`` is
``t * ((u - cx) / fx, (v - cy) / fy, 1)`` in camera coordinates, so the entry
parameter ``t`` is the depth along the optical axis in mm.

Near plane: as MuJoCo's OpenGL renderer draws it (front faces only, clipped at
``znear``), a primitive is seen where its entry point lies at ``znear`` or
beyond; where its front surface lies in front of the near plane (or the camera
is inside it) the ray sees through it. Rays parallel to a capsule's or
cylinder's axis take the caps (no division by zero).

The kernels take their inputs as the records below (:class:`ModelArrays`,
:class:`View`, :class:`ObservedFrame`, :class:`Scratch`), typed by numba from
their fields. They live in this file so that numba's cache, which is keyed on
this file, is invalidated whenever a record or a constant changes.

The batch kernels run in the calling thread and release the GIL (``nogil=True``): the renderer runs them
from several Python threads at once, each with its own :class:`Scratch`, taking the batch's hypotheses one at
a time from a shared atomic counter; each hypothesis is computed whole by one thread and owes nothing to the
ones before it (the z-buffer is inf between hypotheses), so results do not depend on the thread count.
numba's own parallel machinery (``prange``) is not used: its kernels doubled the cold compile (35 s against
15 s on this project's 2-core machine) and its GNU OpenMP layer cannot run in a forked child.
Helpers are plain ``njit`` functions: LLVM inlines them into the pixel loops, which stay 8-wide SIMD,
and ``_cast`` is compiled once per geom kind because :func:`_trace` passes the kind as a literal.
numba's own inlining (``inline="always"``) of the same helpers into the five loops doubled the cold
compile on this project's 2-core machine with no measured gain in speed.

Two ``fastmath`` flags only, both fixed when the code is compiled: the ray tests may fuse multiply-adds
(``contract``, in :func:`_cast` and the ray-primitive entries) and each row's residual sum is vectorised
(``reassoc``, in :func:`_sums`). The same compiled code computes every hypothesis, so results are
bit-identical run to run and for any thread count; another CPU (without FMA, or with other vector
widths) may differ in the last bits.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import mujoco
import numpy as np
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic

# MuJoCo's enum values as plain module-level ints, which numba folds into constants
SPHERE = int(mujoco.mjtGeom.mjGEOM_SPHERE)
CAPSULE = int(mujoco.mjtGeom.mjGEOM_CAPSULE)
ELLIPSOID = int(mujoco.mjtGeom.mjGEOM_ELLIPSOID)
CYLINDER = int(mujoco.mjtGeom.mjGEOM_CYLINDER)
BOX = int(mujoco.mjtGeom.mjGEOM_BOX)
SLIDE = int(mujoco.mjtJoint.mjJNT_SLIDE)
HINGE = int(mujoco.mjtJoint.mjJNT_HINGE)

# Scratch rows (offsets into one row). Per body BODY_FLOATS floats: xpos (m, 3) at BODY_XPOS, xquat (4) at
# BODY_XQUAT, row-major xmat (9) at BODY_XMAT. Per drawn geom GEOM_FLOATS floats: its centre in the camera
# frame (mm, 3) at GEOM_CENTRE, its row-major rotation geom -> camera (9) at GEOM_ROT. Per drawn geom
# BOX_INTS ints: its pixel box (y0, y1, x0, x1) at 0-3, and 1 at BOX_IN_FRONT if it lies wholly in front of
# the near plane (else 0).
BODY_XPOS, BODY_XQUAT, BODY_XMAT, BODY_FLOATS = 0, 3, 7, 16
GEOM_CENTRE, GEOM_ROT, GEOM_FLOATS = 0, 3, 12
BOX_IN_FRONT, BOX_INTS = 4, 5

# A geom's pixel box at most this many pixels wide is cast row by row whole: narrowing each row to the
# pixels that can meet the geom (_row_spans) costs more than it saves there.
SPAN_MIN_WIDTH = 16
# Row spans (float64, px) are widened by this much each side before rounding to whole pixels: far more than
# the float32 ray tests' own error at a silhouette's edge (about 1e-3 px at arm's length), so no pixel a ray
# test would hit is left out.
SPAN_MARGIN = 0.05
# A capsule row is cast with the side-only test (_capsule_side_entry) where its plane passes more than
# (1 + SIDE_ONLY_MARGIN) radii from the axis at both rims and meets the axis within (1 - SIDE_ONLY_MARGIN) h
# of the centre (_capsule_spans): far more than the float64 test's rounding, so a row near a rim always gets
# the whole capsule test.
SIDE_ONLY_MARGIN = 1e-4
# float32 lanes of the 256-bit (AVX2) vectors that the pixel loop of _cast compiles to; its rows are padded
# to whole vectors.
SIMD_WIDTH = 8
# Projected box corners are clamped to [-1, PIXEL_CLAMP] px before int(), which keeps the conversion in
# range for any pose; every value past the image's edge gives the same box.
PIXEL_CLAMP = 1e9


class ModelArrays(NamedTuple):
    """What the kernels read from the compiled ``MjModel``: the body tree (MuJoCo's arrays, in its order)
    and the ``G`` drawn geoms. Lengths in metres except ``geom_size`` and ``geom_extent`` (mm)."""

    body_parent: np.ndarray  # (nbody,) int64
    body_jntadr: np.ndarray  # (nbody,) int64, the body's first joint
    body_jntnum: np.ndarray  # (nbody,) int64
    body_pos: np.ndarray  # (nbody, 3) float64 m, in the parent's frame
    body_quat: np.ndarray  # (nbody, 4) float64, in the parent's frame
    jnt_type: np.ndarray  # (njnt,) int64, SLIDE or HINGE
    jnt_qposadr: np.ndarray  # (njnt,) int64
    jnt_pos: np.ndarray  # (njnt, 3) float64 m, the anchor in the body's frame
    jnt_axis: np.ndarray  # (njnt, 3) float64, unit, in the body's frame
    qpos0: np.ndarray  # (nq,) float64
    geom_body: np.ndarray  # (G,) int64
    geom_pos: np.ndarray  # (G, 3) float64 m, in the body's frame
    geom_quat: np.ndarray  # (G, 4) float64, in the body's frame
    geom_type: np.ndarray  # (G,) int64: SPHERE, CAPSULE, ELLIPSOID, CYLINDER or BOX
    geom_size: np.ndarray  # (G, 3) float64 mm, MuJoCo's size meaning per type
    geom_extent: np.ndarray  # (G, 3) float64 mm, half-extents of the oriented bounding box


class View(NamedTuple):
    """The depth camera: its pose in the world, its pinhole intrinsics and the clip planes."""

    cam_pos: np.ndarray  # (3,) float64 m
    cam_axes: np.ndarray  # (3, 3) float64, rows: the camera's x (right), y (down), z (forward) in the world
    fx: float  # px
    fy: float  # px
    cx: float  # px
    cy: float  # px
    znear: float  # mm
    zfar: float  # mm
    columns: np.ndarray  # (W,) float32: (x - cx) / fx of each pixel column


class ObservedFrame(NamedTuple):
    """An observed frame prepared for scoring (:meth:`~hand_fit_env.render.raycast.RaycastDepthRenderer.observe`).

    ``depth``: ``(H, W)`` float32 mm (0 = no hand, -1 = unknown: a pixel that adds to no sum,
    ``ObjectiveWeights.dropout_rim_px``, or one-sided); ``pixels``: its hand pixel count;
    ``row_prefix`` ``(H, W + 1)`` float64: per row, the running sum over columns of
    ``min(z, T)`` (0 where there is no hand or it is unknown); ``rows_prefix`` ``(H + 1,)`` float64: the
    running sum of whole rows; ``clamp``: ``T_d`` in mm as float32; ``one_sided`` ``(H, W)`` float32 mm: the
    depth of the one-sided pixels (observed pixels that add only where drawn; 0 elsewhere), read only in the
    rows ``one_sided_rows`` ``(H,)`` bool marks (``(0, 0)`` where none is).
    """

    depth: np.ndarray
    pixels: int
    row_prefix: np.ndarray
    rows_prefix: np.ndarray
    clamp: np.float32
    one_sided: np.ndarray
    one_sided_rows: np.ndarray


#: Scratch.counts' columns: hypotheses traced, ray tests (one ray of one pixel against one geom: each pixel of
#: each geom's narrowed rows, padded to whole SIMD vectors), pixels the sums read (the traced rows' extents)
COUNT_HYPOTHESES, COUNT_RAY_TESTS, COUNT_PIXELS_SUMMED = 0, 1, 2
COUNTS = 3


class Scratch(NamedTuple):
    """Work buffers; the batch kernels use row 0 (the renderer gives each of its threads a Scratch of its own,
    ``T = 1``). ``T`` rows, ``G`` drawn geoms (at least 1 row)."""

    zbufs: np.ndarray  # (T, H, W) float32 mm, z-buffers: inf (nothing drawn) between hypotheses
    extents: np.ndarray  # (T, H, 2) int64 px: per row, the columns [x0, x1) of the z-buffer in use (x0 >= x1: none)
    bounds: np.ndarray  # (T, 3, H) float64 px: per row, the span (lo, hi) of the geom being cast (lo > hi: none),
    # and (capsules) 1 where the row's rays can only enter it through its side (else 0)
    bodies: np.ndarray  # (T, nbody, BODY_FLOATS) float64, body poses
    geoms: np.ndarray  # (T, max(G, 1), GEOM_FLOATS) float64, drawn geoms in the camera frame
    boxes: np.ndarray  # (T, max(G, 1), BOX_INTS) int64, their pixel boxes
    counts: np.ndarray  # (T, COUNTS) int64, what the kernels did so far (COUNT_*): counters, never reset here


# --------------------------------------------------------------------------- small vector algebra
@njit(cache=True, error_model="numpy")
def _mul_quat(a0, a1, a2, a3, b0, b1, b2, b3):
    return (a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3,
            a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2,
            a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1,
            a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0)


@njit(cache=True, error_model="numpy")
def _rotate(q0, q1, q2, q3, x, y, z):
    """``x, y, z`` rotated by the unit quaternion ``q`` (MuJoCo's ``mju_rotVecQuat``)."""
    # t = q_w v + q_xyz x v ; result = v + 2 q_xyz x t
    tx = q0 * x + q2 * z - q3 * y
    ty = q0 * y + q3 * x - q1 * z
    tz = q0 * z + q1 * y - q2 * x
    return (x + 2.0 * (q2 * tz - q3 * ty),
            y + 2.0 * (q3 * tx - q1 * tz),
            z + 2.0 * (q1 * ty - q2 * tx))


@njit(cache=True, error_model="numpy")
def _quat_to_mat(row, k, q0, q1, q2, q3):
    """Write the row-major rotation matrix of ``q`` into ``row[k:k + 9]`` (``mju_quat2Mat``)."""
    q00, q01, q02, q03 = q0 * q0, q0 * q1, q0 * q2, q0 * q3
    q11, q12, q13 = q1 * q1, q1 * q2, q1 * q3
    q22, q23, q33 = q2 * q2, q2 * q3, q3 * q3
    row[k + 0] = q00 + q11 - q22 - q33
    row[k + 4] = q00 - q11 + q22 - q33
    row[k + 8] = q00 - q11 - q22 + q33
    row[k + 1] = 2.0 * (q12 - q03)
    row[k + 2] = 2.0 * (q13 + q02)
    row[k + 3] = 2.0 * (q12 + q03)
    row[k + 5] = 2.0 * (q23 - q01)
    row[k + 6] = 2.0 * (q13 - q02)
    row[k + 7] = 2.0 * (q23 + q01)


@njit(cache=True, error_model="numpy")
def _body_point(body, x, y, z):
    """The point ``x, y, z`` (m) of a body's frame in the world (m); ``body``: its scratch row."""
    return (body[BODY_XMAT] * x + body[BODY_XMAT + 1] * y + body[BODY_XMAT + 2] * z + body[BODY_XPOS],
            body[BODY_XMAT + 3] * x + body[BODY_XMAT + 4] * y + body[BODY_XMAT + 5] * z + body[BODY_XPOS + 1],
            body[BODY_XMAT + 6] * x + body[BODY_XMAT + 7] * y + body[BODY_XMAT + 8] * z + body[BODY_XPOS + 2])


# --------------------------------------------------------------------------- forward kinematics
@njit(cache=True, error_model="numpy")
def _kinematics(qpos, model, bodies):
    """Body poses of one ``qpos`` ``(nq,)`` into ``bodies`` ``(nbody, BODY_FLOATS)``: xpos (m), xquat,
    row-major xmat, MuJoCo's body order."""
    # fields read once, outside the loops: numba counts a reference for each read of a record's array field
    body_parent, body_jntadr, body_jntnum, body_pos, body_quat = model.body_parent, model.body_jntadr, \
        model.body_jntnum, model.body_pos, model.body_quat
    jnt_type, jnt_qposadr, jnt_pos, jnt_axis, qpos0 = model.jnt_type, model.jnt_qposadr, model.jnt_pos, \
        model.jnt_axis, model.qpos0
    root = bodies[0]
    root[BODY_XPOS:BODY_XPOS + 3] = 0.0
    root[BODY_XQUAT] = 1.0
    root[BODY_XQUAT + 1:BODY_XQUAT + 4] = 0.0
    _quat_to_mat(root, BODY_XMAT, 1.0, 0.0, 0.0, 0.0)
    for i in range(1, body_parent.shape[0]):
        par = bodies[body_parent[i]]
        px, py, pz = _body_point(par, body_pos[i, 0], body_pos[i, 1], body_pos[i, 2])
        q0, q1, q2, q3 = _mul_quat(par[BODY_XQUAT], par[BODY_XQUAT + 1], par[BODY_XQUAT + 2], par[BODY_XQUAT + 3],
                                   body_quat[i, 0], body_quat[i, 1], body_quat[i, 2], body_quat[i, 3])
        for j in range(body_jntadr[i], body_jntadr[i] + body_jntnum[i]):
            value = qpos[jnt_qposadr[j]] - qpos0[jnt_qposadr[j]]
            ax, ay, az = jnt_axis[j, 0], jnt_axis[j, 1], jnt_axis[j, 2]
            if jnt_type[j] == SLIDE:
                ax, ay, az = _rotate(q0, q1, q2, q3, ax, ay, az)
                px += ax * value
                py += ay * value
                pz += az * value
            else:  # HINGE: rotate about the anchor
                jx, jy, jz = jnt_pos[j, 0], jnt_pos[j, 1], jnt_pos[j, 2]
                vx, vy, vz = _rotate(q0, q1, q2, q3, jx, jy, jz)
                anchor_x, anchor_y, anchor_z = px + vx, py + vy, pz + vz
                if value == 0.0:
                    l0, l1, l2, l3 = 1.0, 0.0, 0.0, 0.0
                else:
                    s = math.sin(0.5 * value)
                    l0, l1, l2, l3 = math.cos(0.5 * value), ax * s, ay * s, az * s
                q0, q1, q2, q3 = _mul_quat(q0, q1, q2, q3, l0, l1, l2, l3)
                vx, vy, vz = _rotate(q0, q1, q2, q3, jx, jy, jz)
                px, py, pz = anchor_x - vx, anchor_y - vy, anchor_z - vz
        norm = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
        if norm < 1e-15:
            q0, q1, q2, q3 = 1.0, 0.0, 0.0, 0.0
        else:
            q0, q1, q2, q3 = q0 / norm, q1 / norm, q2 / norm, q3 / norm
        row = bodies[i]
        row[BODY_XPOS], row[BODY_XPOS + 1], row[BODY_XPOS + 2] = px, py, pz
        row[BODY_XQUAT], row[BODY_XQUAT + 1], row[BODY_XQUAT + 2], row[BODY_XQUAT + 3] = q0, q1, q2, q3
        _quat_to_mat(row, BODY_XMAT, q0, q1, q2, q3)


@njit(cache=True, error_model="numpy")
def _geoms_in_camera(bodies, model, view, geoms):
    """Each drawn geom's centre in the camera frame (mm) and its rotation geom -> camera into ``geoms``
    ``(G, GEOM_FLOATS)``, from the body poses ``bodies`` ``(nbody, BODY_FLOATS)``."""
    cam_pos, cam_axes = view.cam_pos, view.cam_axes  # read once (see _kinematics)
    geom_body, geom_pos, geom_quat = model.geom_body, model.geom_pos, model.geom_quat
    for g in range(geom_body.shape[0]):
        b = bodies[geom_body[g]]
        px, py, pz = _body_point(b, geom_pos[g, 0], geom_pos[g, 1], geom_pos[g, 2])
        wx, wy, wz = px - cam_pos[0], py - cam_pos[1], pz - cam_pos[2]
        row = geoms[g]
        for k in range(3):
            row[GEOM_CENTRE + k] = 1000.0 * (cam_axes[k, 0] * wx + cam_axes[k, 1] * wy + cam_axes[k, 2] * wz)
        q0, q1, q2, q3 = _mul_quat(b[BODY_XQUAT], b[BODY_XQUAT + 1], b[BODY_XQUAT + 2], b[BODY_XQUAT + 3],
                                   geom_quat[g, 0], geom_quat[g, 1], geom_quat[g, 2], geom_quat[g, 3])
        _quat_to_mat(row, GEOM_ROT, q0, q1, q2, q3)  # world rotation, then turned into the camera frame in place
        for c in range(3):  # column c of the 3 x 3 matrix at GEOM_ROT
            m0, m1, m2 = row[GEOM_ROT + c], row[GEOM_ROT + 3 + c], row[GEOM_ROT + 6 + c]
            for r in range(3):
                row[GEOM_ROT + 3 * r + c] = cam_axes[r, 0] * m0 + cam_axes[r, 1] * m1 + cam_axes[r, 2] * m2


# --------------------------------------------------------------------------- ray-primitive entry points
# float32 and branch-free (selects, no early returns), so that the pixel loop of :func:`_cast` compiles to
# 8-wide SIMD code. Every division has a nonzero divisor and every square root a non-negative argument, so
# no NaN arises, rays parallel to an axis included. Discriminants are written as ``|d|^2 r^2 - |o x d|^2``
# (the squared distance of the ray from the centre or axis), which has no cancellation between numbers of
# the size of the depth, so float32 keeps silhouettes and depth to about 1e-3 mm. Each returns the depth
# (mm) where the ray enters the solid, inf on a miss; a negative or small depth means the camera is inside
# it or that it starts before the near plane.
_ZERO = np.float32(0.0)
_INF = np.float32(np.inf)
_ONE = np.float32(1.0)
_TINY = np.float32(1e-30)


@njit(cache=True, error_model="numpy", fastmath={"contract"})
def _sphere_entry(ox, oy, oz, dx, dy, dz, r):
    a = dx * dx + dy * dy + dz * dz
    b = ox * dx + oy * dy + oz * dz
    wx = oy * dz - oz * dy
    wy = oz * dx - ox * dz
    wz = ox * dy - oy * dx
    disc = a * (r * r) - (wx * wx + wy * wy + wz * wz)
    t = (-b - np.sqrt(max(disc, _ZERO))) / a
    return t if disc >= _ZERO else _INF


@njit(cache=True, error_model="numpy", fastmath={"contract"})
def _infinite_cylinder(ox, oy, dx, dy, rr):
    """The first point of the ray in the infinite cylinder of squared radius ``rr`` about z, as
    ``(disc, n1, a1, a, b, wz)``: ``t1 = n1 / a1`` where ``disc >= 0`` (else the ray misses it), ``a1 > 0``."""
    a = dx * dx + dy * dy
    b = ox * dx + oy * dy
    wz = ox * dy - oy * dx
    disc = a * rr - wz * wz
    return disc, -b - np.sqrt(max(disc, _ZERO)), max(a, _TINY), a, b, wz


@njit(cache=True, error_model="numpy", fastmath={"contract"})
def _capsule_side_entry(ox, oy, dx, dy, r):
    """A capsule's entry for the rays of a row that can only enter it through its cylindrical side (the row's
    plane meets neither rim circle and crosses the axis between them, :func:`_capsule_spans`): the infinite
    cylinder's first point, which is :func:`_capsule_entry`'s there, computed the same way."""
    disc, n1, a1, _, _, _ = _infinite_cylinder(ox, oy, dx, dy, r * r)
    return n1 / a1 if disc >= _ZERO else _INF


@njit(cache=True, error_model="numpy", fastmath={"contract"})
def _capsule_entry(ox, oy, oz, dx, dy, dz, r, h):
    """Capsule along the local z axis, half-length ``h``, radius ``r``.

    If the first point of the ray in the infinite cylinder lies within ``|z| <= h`` it is the entry;
    otherwise the ray can only enter through the sphere at that end (``z > h``: the top one). A ray
    parallel to the axis (``a = 0``) gives ``t1 = 0`` and ``z1 = oz``: the end nearer the camera.
    """
    rr = r * r
    # t1 = n1 / a1, the first point in the infinite cylinder; z1 = oz + t1 dz is compared as z1 * a1 (a1 > 0),
    # so that only the chosen entry is divided
    disc, n1, a1, a, b, wz = _infinite_cylinder(ox, oy, dx, dy, rr)
    z1a = oz * a1 + n1 * dz
    side = abs(z1a) <= h * a1
    oc = oz - (h if z1a > _ZERO else -h)  # the camera seen from that end's sphere centre
    aa = a + dz * dz
    bb = b + oc * dz
    wx = oy * dz - oc * dy
    wy = oc * dx - ox * dz
    disc2 = aa * rr - (wx * wx + wy * wy + wz * wz)
    n2 = -bb - np.sqrt(max(disc2, _ZERO))
    t = (n1 if side else n2) / (a1 if side else aa)
    return t if (disc >= _ZERO) & (side | (disc2 >= _ZERO)) else _INF


@njit(cache=True, error_model="numpy", fastmath={"contract"})
def _slab(o, d, half):
    """The ray's ``t`` interval inside ``|o + t d| <= half`` (``d = 0``: +-huge, or far away if outside)."""
    inverse = np.float32(1.0) / (d if d != _ZERO else _TINY)
    t1 = (-half - o) * inverse
    t2 = (half - o) * inverse
    return min(t1, t2), max(t1, t2)


@njit(cache=True, error_model="numpy", fastmath={"contract"})
def _cylinder_entry(ox, oy, oz, dx, dy, dz, r, h):
    a = dx * dx + dy * dy
    b = ox * dx + oy * dy
    wz = ox * dy - oy * dx
    disc = a * (r * r) - wz * wz
    root = np.sqrt(max(disc, _ZERO))
    safe = max(a, _TINY)
    parallel = a == _ZERO
    t_in = -_INF if parallel else (-b - root) / safe
    t_out = _INF if parallel else (-b + root) / safe
    z_in, z_out = _slab(oz, dz, h)
    t_in = max(t_in, z_in)
    t_out = min(t_out, z_out)
    outside = ox * ox + oy * oy > r * r
    hit = (disc >= _ZERO) & ~(parallel & outside) & (t_in <= t_out)
    return t_in if hit else _INF


@njit(cache=True, error_model="numpy", fastmath={"contract"})
def _box_entry(ox, oy, oz, dx, dy, dz, sx, sy, sz):
    x_in, x_out = _slab(ox, dx, sx)
    y_in, y_out = _slab(oy, dy, sy)
    z_in, z_out = _slab(oz, dz, sz)
    t_in = max(max(x_in, y_in), z_in)
    t_out = min(min(x_out, y_out), z_out)
    return t_in if t_in <= t_out else _INF


@njit(cache=True, error_model="numpy", fastmath={"contract"})
def _entry(kind, ox, oy, oz, dx, dy, dz, s0, s1, s2):
    """Depth (mm, float32) where the ray enters geom ``kind`` of size ``s`` (mm, MuJoCo's meaning); inf on a
    miss. ``kind`` is a constant at every call site (:func:`_trace` passes literals to :func:`_cast`), so the
    branches fold away."""
    if kind == CAPSULE:
        return _capsule_entry(ox, oy, oz, dx, dy, dz, s0, s1)
    if kind == SPHERE:
        return _sphere_entry(ox, oy, oz, dx, dy, dz, s0)
    if kind == BOX:
        return _box_entry(ox, oy, oz, dx, dy, dz, s0, s1, s2)
    if kind == CYLINDER:
        return _cylinder_entry(ox, oy, oz, dx, dy, dz, s0, s1)
    # ELLIPSOID: a unit sphere after scaling each axis (t is unchanged by the scaling)
    i0, i1, i2 = np.float32(1.0) / s0, np.float32(1.0) / s1, np.float32(1.0) / s2
    return _sphere_entry(ox * i0, oy * i1, oz * i2, dx * i0, dy * i1, dz * i2, np.float32(1.0))


# --------------------------------------------------------------------------- row spans
# For a geom wholly in front of the camera, the pixels of each image row whose rays can meet it, computed for
# all the rows of its pixel box in one branch-free loop (4-wide SIMD in float64; indices from 0) before its
# pixels are cast. The rays of row ``y`` lie in one plane through the camera; in the geom's frame the ray of
# column ``xn = (x - cx) / fx`` has direction ``b + e xn`` with ``b = ey yn + ez`` (``ex, ey, ez``: the camera's
# axes, ``yn = (y - cy) / fy``). Each row's span is written to ``bounds[:, y]`` as ``(lo, hi)`` in pixels
# (float64, ``lo > hi``: no ray meets it); :func:`_cast` widens it by ``SPAN_MARGIN`` each side, which absorbs
# rounding.
@njit(cache=True, error_model="numpy")
def _quadric_constants(ox, oy, oz, ex, ey, ez, rr):
    """The parts of a sphere's row interval that do not depend on the row: a sphere of squared radius ``rr``
    centred at the origin, the camera at ``o`` (mm), the rows' direction ``e``.

    A ray meets the sphere where ``disc(xn) = (o.d)^2 - |d|^2 (|o|^2 - r^2) >= 0``, a quadratic in ``xn`` with
    leading coefficient ``qa``; ``qa < 0`` (every row's interval bounded) unless the camera is inside or at
    the sphere, or on the tangent plane of the rows' direction. Returns ``(c, b1, qa, 0.5 / qa)``."""
    c = ox * ox + oy * oy + oz * oz - rr
    b1 = ox * ex + oy * ey + oz * ez
    qa = b1 * b1 - c * (ex * ex + ey * ey + ez * ez)
    return c, b1, qa, 0.5 / qa


@njit(cache=True, error_model="numpy")
def _quadric_row(ox, oy, oz, bx, by, bz, ex, ey, ez, c, b1, qa, half):
    """``(hit, lo, hi)``: whether some ray of the row meets the sphere of :func:`_quadric_constants` (``qa < 0``),
    and the interval ``[lo, hi]`` of ``xn`` where they do."""
    b0 = ox * bx + oy * by + oz * bz
    a0 = bx * bx + by * by + bz * bz
    a1 = 2.0 * (bx * ex + by * ey + bz * ez)
    qb = 2.0 * b0 * b1 - c * a1
    qc = b0 * b0 - c * a0
    disc = qb * qb - 4.0 * qa * qc
    root = math.sqrt(max(disc, 0.0))
    return disc >= 0.0, (-qb + root) * half, (-qb - root) * half  # qa < 0: the smaller root first


@njit(cache=True, error_model="numpy")
def _touches_side(ox, oy, oz, dx, dy, dz, h):
    """Whether the ray ``d`` (tangent to the infinite cylinder about z) touches it within ``|z| <= h``, a
    capsule's cylindrical part (a ray parallel to the axis counts as touching)."""
    a = dx * dx + dy * dy  # the tangent point t = -(o.d) / a (xy parts), compared as z * a
    return (a < 1e-300) | (abs(oz * a - (ox * dx + oy * dy) * dz) <= h * a)


@njit(cache=True, error_model="numpy")
def _row_direction(y, cy, inv_fy, ey, ez):
    """``b = ey yn + ez``, the direction of row ``y``'s ray at ``xn = 0`` in the geom's frame (``yn = (y - cy) / fy``
    as ``(y - cy) * inv_fy``: the spans only need it to within their margin)."""
    yn = (y - cy) * inv_fy
    return ey[0] * yn + ez[0], ey[1] * yn + ez[1], ey[2] * yn + ez[2]


@njit(cache=True, error_model="numpy")
def _span_in_pixels(hit, lo, hi, fx, cx):
    """The ``xn`` interval ``[lo, hi]`` of a row in pixels, or ``(inf, -inf)`` where no ray of the row hits."""
    return (cx + fx * lo if hit else np.inf), (cx + fx * hi if hit else -np.inf)


@njit(cache=True, error_model="numpy")
def _capsule_spans(o, e, ey, ez, r, h, view, rows, bounds):
    """Row spans of a capsule along z (radius ``r``, half-length ``h``, mm), exact; ``False`` where some row's
    span is not bounded (the camera inside the infinite cylinder or an end sphere), else ``True``.

    The capsule's section by a row's plane is convex: the union of its cylindrical part's section and the two
    end spheres' sections. The cylindrical part's extreme rays either touch the infinite cylinder within
    ``|z| <= h`` (the ends of the cylinder's interval) or pass through the rim of an end, which lies in that
    end's sphere. So the span runs from the least to the greatest of the cylinder's interval ends that touch
    within ``|z| <= h`` and the spheres' interval ends; a row that misses the infinite cylinder misses it all.
    Also writes ``bounds[2, y]``: 1 where the row's rays can only enter through the cylindrical side (cast with
    :func:`_capsule_side_entry`), else 0.
    """
    ox, oy, oz = o
    ex_, ex_y, ex_z = e
    fx, cx, inv_fy, cy = view.fx, view.cx, 1.0 / view.fy, view.cy
    rr = r * r
    c_c, b1_c, qa_c, half_c = _quadric_constants(ox, oy, 0.0, ex_, ex_y, 0.0, rr)
    top, bottom = oz - h, oz + h  # the camera's z seen from the centres of the ends at +h and -h
    c_t, b1_t, qa_t, half_t = _quadric_constants(ox, oy, top, ex_, ex_y, ex_z, rr)
    c_b, b1_b, qa_b, half_b = _quadric_constants(ox, oy, bottom, ex_, ex_y, ex_z, rr)
    if not (qa_c < 0.0 and qa_t < 0.0 and qa_b < 0.0):
        return False
    y0, y1 = rows
    lows, highs, sides = bounds[0, y0:y1], bounds[1, y0:y1], bounds[2, y0:y1]  # indices from 0: the loop vectorises
    clear, inside = (r * (1.0 + SIDE_ONLY_MARGIN)) ** 2, (h * (1.0 - SIDE_ONLY_MARGIN)) ** 2
    for i in range(lows.shape[0]):
        bx, by, bz = _row_direction(y0 + i, cy, inv_fy, ey, ez)
        # side only: the row's plane (through the camera, normal n = b x e) meets neither rim circle (radius r
        # at z = +-h: the lines n.(p - o) = 0 in the planes z = +-h pass more than r from the axis) and meets
        # the axis within |z| < h. Then its section of the infinite cylinder, an ellipse about that point (or
        # nothing), lies within |z| < h, and so does every ray's first point in the cylinder: the entry.
        nx, ny, nz = by * ex_z - bz * ex_y, bz * ex_ - bx * ex_z, bx * ex_y - by * ex_
        across = -(nx * ox + ny * oy)
        off_axis = clear * (nx * nx + ny * ny)
        sides[i] = 1.0 if (((across - nz * top) ** 2 > off_axis) & ((across - nz * bottom) ** 2 > off_axis)
                           & ((across - nz * oz) ** 2 < inside * (nz * nz))) else 0.0
        hit, lo_c, hi_c = _quadric_row(ox, oy, 0.0, bx, by, 0.0, ex_, ex_y, 0.0, c_c, b1_c, qa_c, half_c)
        hit_t, lo_t, hi_t = _quadric_row(ox, oy, top, bx, by, bz, ex_, ex_y, ex_z, c_t, b1_t, qa_t, half_t)
        hit_b, lo_b, hi_b = _quadric_row(ox, oy, bottom, bx, by, bz, ex_, ex_y, ex_z, c_b, b1_b, qa_b, half_b)
        side_lo = _touches_side(ox, oy, oz, bx + ex_ * lo_c, by + ex_y * lo_c, bz + ex_z * lo_c, h)
        side_hi = _touches_side(ox, oy, oz, bx + ex_ * hi_c, by + ex_y * hi_c, bz + ex_z * hi_c, h)
        lo = min(min(lo_c if side_lo else np.inf, hi_c if side_hi else np.inf),
                 min(lo_t if hit_t else np.inf, lo_b if hit_b else np.inf))
        hi = max(max(lo_c if side_lo else -np.inf, hi_c if side_hi else -np.inf),
                 max(hi_t if hit_t else -np.inf, hi_b if hit_b else -np.inf))
        lows[i], highs[i] = _span_in_pixels(hit, lo, hi, fx, cx)
    return True


@njit(cache=True, error_model="numpy")
def _sphere_spans(o, e, ey, ez, rr, view, rows, bounds):
    """Row spans of a sphere of squared radius ``rr`` at the origin (an ellipsoid scaled to the unit sphere,
    or a cylinder's infinite cylinder with the z parts zeroed: the caller scales); ``False`` where they are
    not bounded."""
    ox, oy, oz = o
    ex_, ex_y, ex_z = e
    fx, cx, inv_fy, cy = view.fx, view.cx, 1.0 / view.fy, view.cy
    c, b1, qa, half = _quadric_constants(ox, oy, oz, ex_, ex_y, ex_z, rr)
    if not qa < 0.0:
        return False
    y0, y1 = rows
    lows, highs = bounds[0, y0:y1], bounds[1, y0:y1]  # indices from 0: the loop vectorises
    for i in range(lows.shape[0]):
        bx, by, bz = _row_direction(y0 + i, cy, inv_fy, ey, ez)
        hit, lo, hi = _quadric_row(ox, oy, oz, bx, by, bz, ex_, ex_y, ex_z, c, b1, qa, half)
        lows[i], highs[i] = _span_in_pixels(hit, lo, hi, fx, cx)
    return True


@njit(cache=True, error_model="numpy")
def _box_spans(row, size, view, rows, bounds):
    """Row spans of a box wholly in front of the camera: its image is the convex hull of its projected
    corners, whose outline is made of projected edges, so each row's span runs from the least to the
    greatest column where one of its 12 edges crosses the row. ``row``: the geom's scratch row (centre in
    the camera frame, mm, and rotation geom -> camera); ``size``: half-sizes (mm). Always bounded."""
    fx, cx, fy, cy = view.fx, view.cx, view.fy, view.cy
    y0, y1 = rows
    for y in range(y0, y1):
        bounds[0, y], bounds[1, y] = np.inf, -np.inf
    for k in range(8):
        for bit in (1, 2, 4):
            if k & bit:
                continue  # each edge once: from the corner without the bit to the one with it
            ua, va = _projected_corner(row, size, k, fx, cx, fy, cy)
            ub, vb = _projected_corner(row, size, k | bit, fx, cx, fy, cy)
            if va > vb:
                ua, va, ub, vb = ub, vb, ua, va
            flat = not vb > va  # a row at va takes both ends
            slope = 0.0 if flat else (ub - ua) / (vb - va)
            for y in range(max(y0, int(math.ceil(max(va, -1.0)))), min(y1, int(math.floor(min(vb, PIXEL_CLAMP))) + 1)):
                u = ua + (y - va) * slope
                far = ub if flat else u
                bounds[0, y] = min(bounds[0, y], min(u, far))
                bounds[1, y] = max(bounds[1, y], max(u, far))
    return True


@njit(cache=True, error_model="numpy")
def _projected_corner(row, size, k, fx, cx, fy, cy):
    """Pixel ``(u, v)`` of corner ``k`` (bits 0, 1, 2: the sign of x, y, z) of a box of half-sizes ``size``
    (mm) whose scratch row is ``row``."""
    sx = size[0] if k & 1 else -size[0]
    sy = size[1] if k & 2 else -size[1]
    sz = size[2] if k & 4 else -size[2]
    px = row[GEOM_CENTRE] + row[GEOM_ROT] * sx + row[GEOM_ROT + 1] * sy + row[GEOM_ROT + 2] * sz
    py = row[GEOM_CENTRE + 1] + row[GEOM_ROT + 3] * sx + row[GEOM_ROT + 4] * sy + row[GEOM_ROT + 5] * sz
    pz = row[GEOM_CENTRE + 2] + row[GEOM_ROT + 6] * sx + row[GEOM_ROT + 7] * sy + row[GEOM_ROT + 8] * sz
    return fx * px / pz + cx, fy * py / pz + cy


@njit(cache=True, error_model="numpy")
def _row_spans(kind, row, o, e, ey, ez, size, view, rows, bounds):
    """Each row's span ``bounds[:, y] = (lo, hi)`` (px) for the rows ``rows = (y0, y1)`` of a geom wholly in front
    of the camera: exact for spheres, ellipsoids, capsules and boxes, the infinite cylinder for cylinders.
    ``o``: the camera centre in the geom's frame (mm), ``e, ey, ez``: the camera's axes there (3-tuples);
    ``size`` mm. ``False`` where the spans are not bounded (then every row is cast whole)."""
    s0, s1, s2 = size[0], size[1], size[2]
    if kind == CAPSULE:
        return _capsule_spans(o, e, ey, ez, s0, s1, view, rows, bounds)
    if kind == BOX:
        return _box_spans(row, size, view, rows, bounds)
    ox, oy, oz = o
    if kind == CYLINDER:
        return _sphere_spans((ox, oy, 0.0), (e[0], e[1], 0.0), (ey[0], ey[1], 0.0), (ez[0], ez[1], 0.0), s0 * s0,
                             view, rows, bounds)
    if kind == ELLIPSOID:
        return _sphere_spans((ox / s0, oy / s1, oz / s2), (e[0] / s0, e[1] / s1, e[2] / s2),
                             (ey[0] / s0, ey[1] / s1, ey[2] / s2), (ez[0] / s0, ez[1] / s1, ez[2] / s2), 1.0,
                             view, rows, bounds)
    return _sphere_spans(o, e, ey, ez, s0 * s0, view, rows, bounds)


@njit(cache=True, error_model="numpy", fastmath={"contract"})
def _cast(kind, row, size, box, spans, view, zbuf, extents, bounds):
    """Cast the rays of pixels ``box`` = ``(y0, y1, x0, x1)`` at one geom and keep the nearest entry between
    the near and far planes in ``zbuf`` ``(H, W)`` (float32 mm). ``extents`` ``(H, 2)``: per row, the columns
    in use, widened to take in the pixels cast (the z-buffer is inf wherever nothing is drawn, gaps included).

    ``row``: the geom's scratch row (centre in the camera frame, mm, and rotation geom -> camera);
    ``size`` ``(3,)`` mm. With ``spans``, each row is narrowed to the pixels that can meet the geom, computed
    for all rows first into ``bounds`` ``(3, H)`` (:func:`_row_spans`, in float64), widened by ``SPAN_MARGIN``
    px each side.
    """
    fy, cy = view.fy, view.cy
    znear, zfar = np.float32(view.znear), np.float32(view.zfar)
    y0, y1, x0, x1 = box
    s0, s1, s2 = size[0], size[1], size[2]
    f0, f1, f2 = np.float32(s0), np.float32(s1), np.float32(s2)
    # rows of the rotation geom -> camera: the camera's axes in the geom frame
    exx, exy, exz = row[GEOM_ROT], row[GEOM_ROT + 1], row[GEOM_ROT + 2]
    eyx, eyy, eyz = row[GEOM_ROT + 3], row[GEOM_ROT + 4], row[GEOM_ROT + 5]
    ezx, ezy, ezz = row[GEOM_ROT + 6], row[GEOM_ROT + 7], row[GEOM_ROT + 8]
    # the camera centre in the geom frame, and the ray direction there: d = ex * xn + ey * yn + ez
    t0, t1, t2 = row[GEOM_CENTRE], row[GEOM_CENTRE + 1], row[GEOM_CENTRE + 2]
    ox = -(exx * t0 + eyx * t1 + ezx * t2)
    oy = -(exy * t0 + eyy * t1 + ezy * t2)
    oz = -(exz * t0 + eyz * t1 + ezz * t2)
    ox32, oy32, oz32 = np.float32(ox), np.float32(oy), np.float32(oz)
    ex32, ey32, ez32 = np.float32(exx), np.float32(exy), np.float32(exz)
    columns = view.columns
    tested = 0
    if spans:
        spans = _row_spans(kind, row, (ox, oy, oz), (exx, exy, exz), (eyx, eyy, eyz), (ezx, ezy, ezz), size, view,
                           (y0, y1), bounds)
    for y in range(y0, y1):
        xa, xb = x0, x1
        if spans:
            lo_u, hi_u = bounds[0, y], bounds[1, y]
            if not (hi_u >= x0 - 1.0 and lo_u <= x1 + 1.0):
                continue  # no ray of the row meets the geom within the box (lo_u > hi_u: none at all)
            xa = max(x0, int(math.ceil(max(lo_u, x0 - 2.0) - SPAN_MARGIN)))
            xb = min(x1, int(math.floor(min(hi_u, x1 + 2.0) + SPAN_MARGIN)) + 1)
        yn = (y - cy) / fy
        bx, by, bz = eyx * yn + ezx, eyy * yn + ezy, eyz * yn + ezz
        # whole vectors: the loop then never falls back to its scalar remainder. The extra pixels are tested
        # exactly like the others (inf beforehand, like every pixel nothing has drawn): a real ray test,
        # so whatever they find is right.
        width = ((xb - xa + SIMD_WIDTH - 1) // SIMD_WIDTH) * SIMD_WIDTH
        xb = min(zbuf.shape[1], xa + width)
        xa = max(0, xb - width)
        # the z-buffer is inf wherever nothing was drawn (the readers reset what they read), so a row's extent
        # grows without clearing; an untouched row's extent is (W, 0) (_trace)
        extents[y, 0], extents[y, 1] = min(extents[y, 0], xa), max(extents[y, 1], xb)
        bx32, by32, bz32 = np.float32(bx), np.float32(by), np.float32(bz)
        segment = zbuf[y, xa:xb]  # indices from 0 and selects: the loop vectorises
        xns = columns[xa:xb]
        tested += segment.shape[0]
        if kind == CAPSULE and spans and bounds[2, y] > 0.5:  # rays that can only enter through the side
            for i in range(segment.shape[0]):
                xn = xns[i]
                t = _capsule_side_entry(ox32, oy32, bx32 + ex32 * xn, by32 + ey32 * xn, f0)
                visible = t if (t >= znear) & (t <= zfar) else _INF
                segment[i] = min(segment[i], visible) + _ZERO  # as below
            continue
        for i in range(segment.shape[0]):
            xn = xns[i]
            t = _entry(kind, ox32, oy32, oz32, bx32 + ex32 * xn, by32 + ey32 * xn, bz32 + ez32 * xn, f0, f1, f2)
            visible = t if (t >= znear) & (t <= zfar) else _INF
            # "+ 0" (exact: no depth is -0) makes the stored value a new one: storing "the old value or t"
            # compiles to a masked store (vmaskmovps), which costs far more than a whole one on AMD's CPUs
            segment[i] = min(segment[i], visible) + _ZERO
    return tested


# One function with the loop inside: a helper inlined per geom, taking View and array arguments, measured
# 0.6 us per hypothesis slower (about 2 %).
@njit(cache=True, error_model="numpy")
def _pixel_boxes(geoms, model, view, region, boxes):
    """Each drawn geom's pixel box within ``region`` ``(y0, y1, x0, x1)`` px into ``boxes`` ``(G, BOX_INTS)``
    (``y0 >= y1``: none); returns their union ``(y0, y1, x0, x1)``, empty (``y0 >= y1``) when no geom can be
    seen. ``geoms`` ``(G, GEOM_FLOATS)``: the drawn geoms in the camera frame."""
    fx, fy, cx, cy, znear, zfar = view.fx, view.fy, view.cx, view.cy, view.znear, view.zfar
    extents = model.geom_extent  # read once (see _kinematics)
    ry0, ry1, rx0, rx1 = region[0], region[1], region[2], region[3]
    uy0, uy1, ux0, ux1 = ry1, ry0, rx1, rx0
    for g in range(extents.shape[0]):
        row = geoms[g]
        ex, ey, ez = extents[g, 0], extents[g, 1], extents[g, 2]
        cz = row[GEOM_CENTRE + 2]
        reach = abs(row[GEOM_ROT + 6]) * ex + abs(row[GEOM_ROT + 7]) * ey + abs(row[GEOM_ROT + 8]) * ez
        zmin, zmax = cz - reach, cz + reach
        boxes[g, 0] = boxes[g, 1] = boxes[g, BOX_IN_FRONT] = 0  # empty unless set below
        if zmax < znear or zmin > zfar:
            continue
        in_front = zmin > znear
        if in_front:  # wholly in front of the camera: the box of the projected corners
            umin, umax, vmin, vmax = np.inf, -np.inf, np.inf, -np.inf
            for corner in range(8):
                sx = ex if corner & 1 else -ex
                sy = ey if corner & 2 else -ey
                sz = ez if corner & 4 else -ez
                px = row[GEOM_CENTRE] + row[GEOM_ROT] * sx + row[GEOM_ROT + 1] * sy + row[GEOM_ROT + 2] * sz
                py = row[GEOM_CENTRE + 1] + row[GEOM_ROT + 3] * sx + row[GEOM_ROT + 4] * sy + row[GEOM_ROT + 5] * sz
                pz = cz + row[GEOM_ROT + 6] * sx + row[GEOM_ROT + 7] * sy + row[GEOM_ROT + 8] * sz
                u = fx * px / pz + cx
                v = fy * py / pz + cy
                umin, umax = min(umin, u), max(umax, u)
                vmin, vmax = min(vmin, v), max(vmax, v)
            y0 = max(ry0, int(math.floor(max(vmin, -1.0))))
            y1 = min(ry1, int(math.floor(min(vmax, PIXEL_CLAMP))) + 1)
            x0 = max(rx0, int(math.floor(max(umin, -1.0))))
            x1 = min(rx1, int(math.floor(min(umax, PIXEL_CLAMP))) + 1)
        else:  # crosses the near plane: any ray of the region may enter it beyond znear
            y0, y1, x0, x1 = ry0, ry1, rx0, rx1
        if y0 >= y1 or x0 >= x1:
            continue
        boxes[g, 0], boxes[g, 1], boxes[g, 2], boxes[g, 3] = y0, y1, x0, x1
        boxes[g, BOX_IN_FRONT] = 1 if in_front else 0
        uy0, uy1, ux0, ux1 = min(uy0, y0), max(uy1, y1), min(ux0, x0), max(ux1, x1)
    return uy0, uy1, ux0, ux1


@njit(cache=True, error_model="numpy")
def _trace(qpos, model, view, region, scratch):
    """Depth of one pose ``qpos`` ``(nq,)`` into ``scratch.zbufs[0]`` (float32 mm, inf = nothing) over
    the rows ``[y0, y1)`` of the returned union box ``(y0, y1, x0, x1)`` within ``region`` ``(y0, y1, x0, x1)``
    px, in each row within the columns ``scratch.extents[0, y]`` (which may reach past the box to whole
    SIMD vectors); elsewhere nothing is drawn and the z-buffer is inf, as it must be everywhere on entry: the
    reader of the result (:func:`_sums`, :func:`_render_one`) sets the extents back to inf. Uses row 0 of every
    :class:`Scratch` buffer."""
    zbuf, bodies, geoms, boxes = scratch.zbufs[0], scratch.bodies[0], scratch.geoms[0], scratch.boxes[0]
    extents, bounds, counts = scratch.extents[0], scratch.bounds[0], scratch.counts[0]
    counts[COUNT_HYPOTHESES] += 1
    _kinematics(qpos, model, bodies)
    _geoms_in_camera(bodies, model, view, geoms)
    uy0, uy1, ux0, ux1 = _pixel_boxes(geoms, model, view, region, boxes)
    if uy0 >= uy1:
        return uy0, uy0, ux0, ux0
    for y in range(uy0, uy1):
        extents[y, 0], extents[y, 1] = zbuf.shape[1], 0  # none yet: min() and max() take the first span whole
    geom_type, geom_size = model.geom_type, model.geom_size  # read once (see _kinematics)
    for g in range(geom_type.shape[0]):
        y0, y1, x0, x1 = boxes[g, 0], boxes[g, 1], boxes[g, 2], boxes[g, 3]
        if y0 >= y1:
            continue
        box = (y0, y1, x0, x1)
        spans = boxes[g, BOX_IN_FRONT] == 1 and (x1 - x0) > SPAN_MIN_WIDTH
        row, size, kind = geoms[g], geom_size[g], geom_type[g]
        # each kind gets its own copy of the pixel loop, with no branch on the kind inside
        if kind == CAPSULE:
            tested = _cast(CAPSULE, row, size, box, spans, view, zbuf, extents, bounds)
        elif kind == SPHERE:
            tested = _cast(SPHERE, row, size, box, spans, view, zbuf, extents, bounds)
        elif kind == BOX:
            tested = _cast(BOX, row, size, box, spans, view, zbuf, extents, bounds)
        elif kind == CYLINDER:
            tested = _cast(CYLINDER, row, size, box, spans, view, zbuf, extents, bounds)
        else:
            tested = _cast(ELLIPSOID, row, size, box, spans, view, zbuf, extents, bounds)
        counts[COUNT_RAY_TESTS] += tested
    return uy0, uy1, ux0, ux1


@njit(cache=True, error_model="numpy")
def _residual(t, z, clamp):
    """``min(|z - r|, T)`` in float32 for traced depth ``t`` (inf: nothing) and observed ``z`` (0: none); a
    pixel seen by one side only gives ``min(depth, T)``, as :func:`hand_fit_env.objective.pixel_sums`."""
    r = np.float32(t) if t < np.inf else np.float32(0.0)
    return min(abs(z - r), clamp)


@njit(cache=True, error_model="numpy", fastmath={"reassoc"})
def _sums(zbuf, extents, rows, frame):
    """``(depth residual, rendered, overlap, one-sided drawn)`` of one traced hypothesis against the
    :class:`ObservedFrame`; sets the z-buffer's extents back to inf as it reads them.

    ``rows``: the traced rows ``(y0, y1)``; ``extents`` ``(H, 2)``: the columns in use in each. There every
    pixel adds :func:`_residual` (branch-free; one float32 sum per row, which ``reassoc`` lets LLVM vectorise
    into 8-wide lanes, added to the float64 total: within (W / 8) float32 epsilons of the exact sum),
    except an unknown one (observed depth < 0), which adds nothing, drawn or not;
    elsewhere nothing is drawn, so each observed pixel adds ``min(z, T)``, taken from the
    frame's prefix sums. Differences of equal prefixes are exactly 0, so a hypothesis that covers every
    observed pixel gets no rounding from them. A one-sided pixel (stored as unknown) that is drawn adds its
    residual against the frame's one-sided layer and counts as drawn, observed and overlapping (a pass of its
    own over the rows that have one).
    """
    uy0, uy1 = rows
    observed, row_prefix, rows_prefix, clamp = frame.depth, frame.row_prefix, frame.rows_prefix, frame.clamp
    height, width = observed.shape
    residual = rows_prefix[uy0] + (rows_prefix[height] - rows_prefix[uy1])
    rendered = 0
    overlap = 0
    one_sided_drawn = 0
    for y in range(uy0, uy1):
        lo, hi = extents[y, 0], extents[y, 1]
        if lo >= hi:
            residual += row_prefix[y, width]
            continue
        residual += row_prefix[y, lo] + (row_prefix[y, width] - row_prefix[y, hi])
        zseg = zbuf[y, lo:hi]
        oseg = observed[y, lo:hi]
        n = zseg.shape[0]
        if frame.one_sided_rows[y]:  # before the loop below sets the z-buffer back to inf
            drawn_residual, drawn = _one_sided_row(zseg, frame.one_sided[y, lo:hi], clamp)
            residual += drawn_residual
            rendered += drawn
            overlap += drawn
            one_sided_drawn += drawn
        row_sum = _ZERO
        row_rendered = row_overlap = _ZERO  # counts in float32, exact up to 2**24 per row, 8 lanes wide
        for i in range(n):
            t = zseg[i]
            zseg[i] = _INF  # back to nothing drawn, for the next hypothesis (_trace)
            z = oseg[i]
            known = z >= 0  # z < 0: a pixel the objective leaves out (ObservedFrame)
            drawn = (t < np.inf) & known
            row_rendered += _ONE if drawn else _ZERO
            row_overlap += _ONE if drawn & (z > 0) else _ZERO
            row_sum += _residual(t, z, clamp) if known else _ZERO
        residual += row_sum
        rendered += int(row_rendered)
        overlap += int(row_overlap)
    return residual, rendered, overlap, one_sided_drawn


@njit(cache=True, error_model="numpy")
def _one_sided_row(zseg, layer, clamp):
    """``(residual, drawn)``: the sum of :func:`_residual` over the pixels of one row segment where the layer has
    a one-sided depth (> 0) and the z-buffer ``zseg`` a drawn one, and how many they are."""
    residual = 0.0
    drawn = 0
    for i in range(zseg.shape[0]):
        o = layer[i]
        t = zseg[i]
        if o > _ZERO and t < np.inf:
            residual += np.float64(_residual(t, o, clamp))
            drawn += 1
    return residual, drawn


@njit(cache=True, error_model="numpy")
def prefix_sums(depth, clamp, row_prefix, rows_prefix):
    """The :class:`ObservedFrame` sums of ``depth`` ``(H, W)`` float32 mm (0: no hand, -1: unknown) and ``clamp``
    (float32 mm): ``row_prefix`` ``(H, W + 1)`` float64, per row the running sum over columns of
    ``min(max(z, 0), T)``; ``rows_prefix`` ``(H + 1,)``, the running sum of whole rows; returns the number of hand
    pixels (``z > 0``). The same sums, added in the same order, as ``np.cumsum`` of those values, in one pass."""
    height, width = depth.shape
    pixels = 0
    rows_prefix[0] = 0.0
    for y in range(height):
        total = 0.0
        row_prefix[y, 0] = 0.0
        for x in range(width):
            z = depth[y, x]
            total += np.float64(min(max(z, _ZERO), clamp))
            row_prefix[y, x + 1] = total
            pixels += 1 if z > _ZERO else 0
        rows_prefix[y + 1] = rows_prefix[y] + total
    return pixels


# --------------------------------------------------------------------------- batches
# Arguments of every batch kernel: ``qpos`` ``(N, nq)`` float64, a :class:`ModelArrays`, a :class:`View`,
# ``region`` ``(y0, y1, x0, x1)`` int64 px, (scoring) an :class:`ObservedFrame`, a :class:`Scratch` (row 0 is
# used), ``out``, ``taken``. They run in the calling thread without the GIL; the renderer runs one in each of
# its threads at once, each with a Scratch of its own row and all with the same ``taken``.
@intrinsic
def _take(typingctx, counter):
    """``counter[0] += 1`` as one atomic step; returns the value before (int64)."""
    if not (isinstance(counter, types.Array) and counter.dtype == types.int64):
        return None

    def codegen(context, builder, signature, args):
        array_type = signature.args[0]
        array = context.make_array(array_type)(context, builder, args[0])
        first = cgutils.get_item_pointer(context, builder, array_type, array, [context.get_constant(types.intp, 0)])
        return builder.atomic_rmw("add", first, context.get_constant(types.int64, 1), "monotonic")

    return types.int64(counter), codegen


@njit(cache=True, error_model="numpy")
def _score_one(i, qpos, model, view, region, frame, scratch, out):
    box = _trace(qpos[i], model, view, region, scratch)
    extents, summed = scratch.extents[0], 0
    for y in range(box[0], box[1]):
        summed += max(0, extents[y, 1] - extents[y, 0])
    scratch.counts[0, COUNT_PIXELS_SUMMED] += summed
    residual, rendered, overlap, one_sided_drawn = _sums(scratch.zbufs[0], extents, (box[0], box[1]), frame)
    out[i, 0] = residual
    out[i, 1] = rendered
    out[i, 2] = overlap
    out[i, 3] = one_sided_drawn


@njit(cache=True, nogil=True, error_model="numpy")
def score_batch(qpos, model, view, region, frame, scratch, out, taken):
    """``out[i] = (depth residual, rendered, overlap, one-sided drawn)`` ``(N, 4)`` float64 of the poses
    ``qpos[i]`` against ``frame`` over ``region`` (the full image, for the objective), taking one ``i`` at a time
    from ``taken`` ``(1,)`` int64 (the first hypothesis no thread has taken: 0 at the start of the batch) until
    none is left.
    Threads that share ``taken`` share the batch, each pose scored once, by whichever thread is free."""
    i = _take(taken)
    while i < qpos.shape[0]:
        _score_one(i, qpos, model, view, region, frame, scratch, out)
        i = _take(taken)


@njit(cache=True, error_model="numpy")
def _render_one(i, qpos, model, view, region, scratch, out):
    uy0, uy1, _, _ = _trace(qpos[i], model, view, region, scratch)
    zbuf, extents = scratch.zbufs[0], scratch.extents[0]
    image = out[i]
    image[:, :] = 0.0
    for y in range(uy0, uy1):  # the extents may reach past the region by SIMD padding
        for x in range(max(extents[y, 0], region[2]), min(extents[y, 1], region[3])):
            t = zbuf[y, x]
            if t < np.inf:
                image[y - region[0], x - region[2]] = np.float32(t)
        for x in range(extents[y, 0], extents[y, 1]):  # back to nothing drawn, for the next hypothesis
            zbuf[y, x] = _INF


@njit(cache=True, nogil=True, error_model="numpy")
def render_batch(qpos, model, view, region, scratch, out, taken):
    """Depth images ``out`` ``(N, h, w)`` float32 mm (0 = nothing) of the ``region`` of the poses, taken one at
    a time from ``taken`` as :func:`score_batch`."""
    i = _take(taken)
    while i < qpos.shape[0]:
        _render_one(i, qpos, model, view, region, scratch, out)
        i = _take(taken)


@njit(cache=True, nogil=True, error_model="numpy")
def cast_inputs(qpos, model, view, region, scratch, geoms_out, boxes_out, unions_out, taken):
    """What the device ray caster (:mod:`~hand_fit_env.render.cuda_kernels`) needs of poses ``qpos`` ``(N, nq)``:
    the drawn geoms in the camera frame ``geoms_out`` ``(N, G, GEOM_FLOATS)``, their pixel boxes within
    ``region`` ``boxes_out`` ``(N, G, BOX_INTS)`` and the boxes' union ``unions_out`` ``(N, 4)`` (``y0, y1, x0,
    x1``; ``y0 >= y1``: nothing seen), as :func:`_trace` computes them; the poses taken one at a time from
    ``taken`` as :func:`score_batch` takes them, ``scratch``'s body buffer used."""
    bodies = scratch.bodies[0]
    i = _take(taken)
    while i < qpos.shape[0]:
        _kinematics(qpos[i], model, bodies)
        _geoms_in_camera(bodies, model, view, geoms_out[i])
        uy0, uy1, ux0, ux1 = _pixel_boxes(geoms_out[i], model, view, region, boxes_out[i])
        unions_out[i, 0], unions_out[i, 1], unions_out[i, 2], unions_out[i, 3] = uy0, uy1, ux0, ux1
        i = _take(taken)


@njit(cache=True, error_model="numpy")
def kinematics_serial(qpos, model, view, bodies_out, geoms_out):
    """Body poses ``bodies_out`` ``(N, nbody, BODY_FLOATS)`` (xpos m, xquat, xmat) and drawn geoms in the
    camera frame ``geoms_out`` ``(N, G, GEOM_FLOATS)`` (centre mm, rotation geom -> camera) of every pose
    ``qpos`` ``(N, nq)``: for tests."""
    for i in range(qpos.shape[0]):
        _kinematics(qpos[i], model, bodies_out[i])
        _geoms_in_camera(bodies_out[i], model, view, geoms_out[i])
