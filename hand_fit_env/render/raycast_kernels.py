"""Numba kernels of the ray-casting backend (:mod:`hand_fit_env.render.raycast`).

One hypothesis at a time, in one thread, with no allocation:

1. forward kinematics over the body tree (hinge and slide joints), MuJoCo's
   ``mj_kinematics`` formulas, in metres;
2. each drawn geom moved into the depth camera's frame (OpenCV axes, millimetres)
   and its oriented bounding box projected to a pixel box;
3. for every pixel of a geom's box, the ray through the pixel centre is
   intersected with the exact primitive in the geom's own frame; the nearest
   entry point with ``znear <= depth <= zfar`` wins (a z-buffer over the union of
   the boxes);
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

Batches run over hypotheses with ``prange``; each thread uses its own scratch
rows (``numba.get_thread_id()``), so results do not depend on the thread count.
No ``fastmath``: IEEE arithmetic in a fixed order, bit-identical run to run.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numba import njit, prange

# MuJoCo enum values (mjtGeom, mjtJoint); numba folds module-level ints into constants
SPHERE, CAPSULE, ELLIPSOID, CYLINDER, BOX = 2, 3, 4, 5, 6
SLIDE, HINGE = 2, 3

# Scratch rows: per body 16 floats, xpos (m, 3), xquat (4), row-major xmat (9); per drawn geom 12 floats,
# its centre in the camera frame (mm, 3) and its row-major rotation geom -> camera (9).


# --------------------------------------------------------------------------- small vector algebra
@njit(cache=True, inline="always", error_model="numpy")
def _mul_quat(a0, a1, a2, a3, b0, b1, b2, b3):
    return (a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3,
            a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2,
            a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1,
            a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0)


@njit(cache=True, inline="always", error_model="numpy")
def _rotate(q0, q1, q2, q3, x, y, z):
    """``x, y, z`` rotated by the unit quaternion ``q`` (MuJoCo's ``mju_rotVecQuat``)."""
    # t = q_w v + q_xyz x v ; result = v + 2 q_xyz x t
    tx = q0 * x + q2 * z - q3 * y
    ty = q0 * y + q3 * x - q1 * z
    tz = q0 * z + q1 * y - q2 * x
    return (x + 2.0 * (q2 * tz - q3 * ty),
            y + 2.0 * (q3 * tx - q1 * tz),
            z + 2.0 * (q1 * ty - q2 * tx))


@njit(cache=True, inline="always", error_model="numpy")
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


# --------------------------------------------------------------------------- forward kinematics
@njit(cache=True, error_model="numpy")
def _kinematics(qpos, body_parent, body_jntadr, body_jntnum, body_pos, body_quat,
                jnt_type, jnt_qposadr, jnt_pos, jnt_axis, qpos0, bodies):
    """Body poses of one ``qpos`` into ``bodies`` ``(nbody, 16)``: xpos (m), xquat, xmat (row-major)."""
    bodies[0, 0:3] = 0.0
    bodies[0, 3] = 1.0
    bodies[0, 4:7] = 0.0
    _quat_to_mat(bodies[0], 7, 1.0, 0.0, 0.0, 0.0)
    for i in range(1, body_parent.shape[0]):
        p = body_parent[i]
        par = bodies[p]
        bx, by, bz = body_pos[i, 0], body_pos[i, 1], body_pos[i, 2]
        px = par[7] * bx + par[8] * by + par[9] * bz + par[0]
        py = par[10] * bx + par[11] * by + par[12] * bz + par[1]
        pz = par[13] * bx + par[14] * by + par[15] * bz + par[2]
        q0, q1, q2, q3 = _mul_quat(par[3], par[4], par[5], par[6],
                                   body_quat[i, 0], body_quat[i, 1], body_quat[i, 2], body_quat[i, 3])
        for j in range(body_jntadr[i], body_jntadr[i] + body_jntnum[i]):
            value = qpos[jnt_qposadr[j]] - qpos0[jnt_qposadr[j]]
            if jnt_type[j] == SLIDE:
                ax, ay, az = _rotate(q0, q1, q2, q3, jnt_axis[j, 0], jnt_axis[j, 1], jnt_axis[j, 2])
                px += ax * value
                py += ay * value
                pz += az * value
            else:  # HINGE: rotate about the anchor
                vx, vy, vz = _rotate(q0, q1, q2, q3, jnt_pos[j, 0], jnt_pos[j, 1], jnt_pos[j, 2])
                anchor_x, anchor_y, anchor_z = px + vx, py + vy, pz + vz
                if value == 0.0:
                    l0, l1, l2, l3 = 1.0, 0.0, 0.0, 0.0
                else:
                    s = math.sin(0.5 * value)
                    l0, l1, l2, l3 = math.cos(0.5 * value), jnt_axis[j, 0] * s, jnt_axis[j, 1] * s, jnt_axis[j, 2] * s
                q0, q1, q2, q3 = _mul_quat(q0, q1, q2, q3, l0, l1, l2, l3)
                vx, vy, vz = _rotate(q0, q1, q2, q3, jnt_pos[j, 0], jnt_pos[j, 1], jnt_pos[j, 2])
                px, py, pz = anchor_x - vx, anchor_y - vy, anchor_z - vz
        norm = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
        if norm < 1e-15:
            q0, q1, q2, q3 = 1.0, 0.0, 0.0, 0.0
        else:
            q0, q1, q2, q3 = q0 / norm, q1 / norm, q2 / norm, q3 / norm
        row = bodies[i]
        row[0], row[1], row[2] = px, py, pz
        row[3], row[4], row[5], row[6] = q0, q1, q2, q3
        _quat_to_mat(row, 7, q0, q1, q2, q3)


@njit(cache=True, error_model="numpy")
def _geoms_in_camera(bodies, geom_body, geom_pos, geom_quat, cam_pos, cam_axes, geoms):
    """Each drawn geom's centre in the camera frame (mm) and its rotation geom -> camera into ``geoms``
    ``(G, 12)``. ``cam_axes`` ``(3, 3)``: rows are the camera's x (right), y (down) and z (forward) axes
    in the world."""
    for g in range(geom_body.shape[0]):
        b = bodies[geom_body[g]]
        gx, gy, gz = geom_pos[g, 0], geom_pos[g, 1], geom_pos[g, 2]
        wx = b[7] * gx + b[8] * gy + b[9] * gz + b[0] - cam_pos[0]
        wy = b[10] * gx + b[11] * gy + b[12] * gz + b[1] - cam_pos[1]
        wz = b[13] * gx + b[14] * gy + b[15] * gz + b[2] - cam_pos[2]
        row = geoms[g]
        for k in range(3):
            row[k] = 1000.0 * (cam_axes[k, 0] * wx + cam_axes[k, 1] * wy + cam_axes[k, 2] * wz)
        q0, q1, q2, q3 = _mul_quat(b[3], b[4], b[5], b[6], geom_quat[g, 0], geom_quat[g, 1], geom_quat[g, 2],
                                   geom_quat[g, 3])
        _quat_to_mat(row, 3, q0, q1, q2, q3)  # world rotation, then turned into the camera frame in place
        for c in range(3):
            m0, m1, m2 = row[3 + c], row[6 + c], row[9 + c]
            for r in range(3):
                row[3 + 3 * r + c] = cam_axes[r, 0] * m0 + cam_axes[r, 1] * m1 + cam_axes[r, 2] * m2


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
_TINY = np.float32(1e-30)


@njit(cache=True, inline="always", error_model="numpy")
def _sphere_entry(ox, oy, oz, dx, dy, dz, r):
    a = dx * dx + dy * dy + dz * dz
    b = ox * dx + oy * dy + oz * dz
    wx = oy * dz - oz * dy
    wy = oz * dx - ox * dz
    wz = ox * dy - oy * dx
    disc = a * (r * r) - (wx * wx + wy * wy + wz * wz)
    t = (-b - np.sqrt(max(disc, _ZERO))) / a
    return t if disc >= _ZERO else _INF


@njit(cache=True, inline="always", error_model="numpy")
def _capsule_entry(ox, oy, oz, dx, dy, dz, r, h):
    """Capsule along the local z axis, half-length ``h``, radius ``r``.

    If the first point of the ray in the infinite cylinder lies within ``|z| <= h`` it is the entry;
    otherwise the ray can only enter through the sphere at that end (``z > h``: the top one). A ray
    parallel to the axis (``a = 0``) gives ``t1 = 0`` and ``z1 = oz``: the end nearer the camera.
    """
    rr = r * r
    a = dx * dx + dy * dy
    b = ox * dx + oy * dy
    wz = ox * dy - oy * dx
    disc = a * rr - wz * wz
    t1 = (-b - np.sqrt(max(disc, _ZERO))) / max(a, _TINY)
    z1 = oz + t1 * dz
    side = abs(z1) <= h
    oc = oz - (h if z1 > _ZERO else -h)  # the camera seen from that end's sphere centre
    aa = a + dz * dz
    bb = b + oc * dz
    wx = oy * dz - oc * dy
    wy = oc * dx - ox * dz
    disc2 = aa * rr - (wx * wx + wy * wy + wz * wz)
    t2 = (-bb - np.sqrt(max(disc2, _ZERO))) / aa
    t = t1 if side else t2
    return t if (disc >= _ZERO) & (side | (disc2 >= _ZERO)) else _INF


@njit(cache=True, inline="always", error_model="numpy")
def _slab(o, d, half):
    """The ray's ``t`` interval inside ``|o + t d| <= half`` (``d = 0``: +-huge, or far away if outside)."""
    inverse = np.float32(1.0) / (d if d != _ZERO else _TINY)
    t1 = (-half - o) * inverse
    t2 = (half - o) * inverse
    return min(t1, t2), max(t1, t2)


@njit(cache=True, inline="always", error_model="numpy")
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


@njit(cache=True, inline="always", error_model="numpy")
def _box_entry(ox, oy, oz, dx, dy, dz, sx, sy, sz):
    x_in, x_out = _slab(ox, dx, sx)
    y_in, y_out = _slab(oy, dy, sy)
    z_in, z_out = _slab(oz, dz, sz)
    t_in = max(max(x_in, y_in), z_in)
    t_out = min(min(x_out, y_out), z_out)
    return t_in if t_in <= t_out else _INF


@njit(cache=True, inline="always", error_model="numpy")
def _entry(kind, ox, oy, oz, dx, dy, dz, s0, s1, s2):
    """Depth (mm, float32) where the ray enters geom ``kind`` of size ``s`` (mm, MuJoCo's meaning); inf on a
    miss. ``kind`` is a constant at every call site (:func:`_trace`), so the branches fold away."""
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


# --------------------------------------------------------------------------- one hypothesis
@njit(cache=True, inline="always", error_model="numpy")
def _row_span(kind, ox, oy, oz, bx, by, bz, ex, ey, ez, s0, s1, s2, fx, cx, x0, x1):
    """Pixels ``[xa, xb)`` of one image row whose rays can meet the geom, within ``[x0, x1)``.

    The ray of column ``xn = (x - cx) / fx`` has direction ``b + e xn`` in the geom frame; it meets the
    bounding quadric (the sphere, the unit sphere of the scaled ellipsoid, or the infinite cylinder of a
    capsule or cylinder) where ``disc(xn) = (o.d)^2 - |d|^2 (|o|^2 - r^2) >= 0``, a quadratic in ``xn``
    that is >= 0 on one interval when the geom lies wholly in front of the camera (``A < 0``). Boxes, and
    any other case, keep the whole row; one pixel of margin on each side absorbs rounding.
    """
    if kind == BOX:
        return x0, x1
    if kind == ELLIPSOID:
        ox, oy, oz, bx, by, bz, ex, ey, ez = ox / s0, oy / s1, oz / s2, bx / s0, by / s1, bz / s2, ex / s0, \
            ey / s1, ez / s2
        radius = 1.0
    else:
        radius = s0
    if kind == CAPSULE or kind == CYLINDER:  # the infinite cylinder: the xy parts only
        oz, bz, ez = 0.0, 0.0, 0.0
    c = ox * ox + oy * oy + oz * oz - radius * radius
    b0 = ox * bx + oy * by + oz * bz
    b1 = ox * ex + oy * ey + oz * ez
    a0 = bx * bx + by * by + bz * bz
    a1 = 2.0 * (bx * ex + by * ey + bz * ez)
    a2 = ex * ex + ey * ey + ez * ez
    qa = b1 * b1 - c * a2
    qb = 2.0 * b0 * b1 - c * a1
    qc = b0 * b0 - c * a0
    if not qa < 0.0:
        return x0, x1
    disc = qb * qb - 4.0 * qa * qc
    if disc < 0.0:
        return x0, x0
    root = math.sqrt(disc)
    lo = (-qb + root) / (2.0 * qa)  # qa < 0: this is the smaller root
    hi = (-qb - root) / (2.0 * qa)
    ua = cx + fx * lo
    ub = cx + fx * hi
    if not (ub >= x0 - 1.0 and ua <= x1 + 1.0):
        return x0, x0
    return max(x0, int(math.floor(ua)) - 1), min(x1, int(math.floor(ub)) + 2)


@njit(cache=True, inline="always", error_model="numpy")
def _cast(kind, row, size, y0, y1, x0, x1, intrinsics, columns, zbuf, spans):
    """Cast the rays of pixels ``[y0, y1) x [x0, x1)`` at one geom (``row``: its centre in the camera frame,
    mm, and rotation geom -> camera) and keep the nearest entry between the near and far planes in ``zbuf``
    (float32). ``columns`` ``(W,)`` float32: ``(x - cx) / fx`` of each column. With ``spans``, each row is
    narrowed to the pixels that can meet the geom (:func:`_row_span`, in float64)."""
    fx, fy, cx, cy = intrinsics[0], intrinsics[1], intrinsics[2], intrinsics[3]
    znear, zfar = np.float32(intrinsics[4]), np.float32(intrinsics[5])
    s0, s1, s2 = size[0], size[1], size[2]
    f0, f1, f2 = np.float32(s0), np.float32(s1), np.float32(s2)
    # the camera centre in the geom frame, and the ray direction there: d = ex * xn + ey * yn + ez
    ox = -(row[3] * row[0] + row[6] * row[1] + row[9] * row[2])
    oy = -(row[4] * row[0] + row[7] * row[1] + row[10] * row[2])
    oz = -(row[5] * row[0] + row[8] * row[1] + row[11] * row[2])
    ox32, oy32, oz32 = np.float32(ox), np.float32(oy), np.float32(oz)
    exx, exy, exz = row[3], row[4], row[5]
    eyx, eyy, eyz = row[6], row[7], row[8]
    ezx, ezy, ezz = row[9], row[10], row[11]
    ex32, ey32, ez32 = np.float32(exx), np.float32(exy), np.float32(exz)
    for y in range(y0, y1):
        yn = (y - cy) / fy
        bx, by, bz = eyx * yn + ezx, eyy * yn + ezy, eyz * yn + ezz
        xa, xb = x0, x1
        if spans:
            xa, xb = _row_span(kind, ox, oy, oz, bx, by, bz, exx, exy, exz, s0, s1, s2, fx, cx, x0, x1)
        if xa >= xb:
            continue
        # whole vectors of 8: the loop then never falls back to its scalar remainder. The extra pixels are
        # tested exactly like the others; outside the geom's box they miss, so they change nothing read.
        width = ((xb - xa + 7) // 8) * 8
        xb = min(zbuf.shape[1], xa + width)
        xa = max(0, xb - width)
        bx32, by32, bz32 = np.float32(bx), np.float32(by), np.float32(bz)
        segment = zbuf[y, xa:xb]  # indices from 0 and a select per pixel: the loop vectorises
        xns = columns[xa:xb]
        for i in range(segment.shape[0]):
            xn = xns[i]
            t = _entry(kind, ox32, oy32, oz32, bx32 + ex32 * xn, by32 + ey32 * xn, bz32 + ez32 * xn, f0, f1, f2)
            seen = (t >= znear) & (t <= zfar) & (t < segment[i])
            segment[i] = t if seen else segment[i]


@njit(cache=True, error_model="numpy")
def _trace(qpos, tree, geom_body, geom_pos, geom_quat, geom_type, geom_size, geom_extent,
           cam_pos, cam_axes, intrinsics, columns, region, zbuf, bodies, geoms, boxes):
    """Depth of one pose into ``zbuf`` (mm, inf = nothing) over the returned union box ``(y0, y1, x0, x1)``.

    ``intrinsics`` = ``(fx, fy, cx, cy, znear_mm, zfar_mm)``; ``columns`` ``(W,)`` float32 ``(x - cx) / fx``;
    ``region`` = ``(y0, y1, x0, x1)``; ``zbuf`` float32;
    ``boxes`` ``(G, 5)`` int64 scratch (pixel box, wholly in front); ``geom_extent`` ``(G, 3)``:
    half-extents of each geom's oriented bounding box, mm.
    """
    body_parent, body_jntadr, body_jntnum, body_pos, body_quat, jnt_type, jnt_qposadr, jnt_pos, jnt_axis, \
        qpos0 = tree
    _kinematics(qpos, body_parent, body_jntadr, body_jntnum, body_pos, body_quat, jnt_type, jnt_qposadr,
                jnt_pos, jnt_axis, qpos0, bodies)
    _geoms_in_camera(bodies, geom_body, geom_pos, geom_quat, cam_pos, cam_axes, geoms)
    fx, fy, cx, cy, znear, zfar = intrinsics[0], intrinsics[1], intrinsics[2], intrinsics[3], intrinsics[4], \
        intrinsics[5]
    ry0, ry1, rx0, rx1 = region[0], region[1], region[2], region[3]
    uy0, uy1, ux0, ux1 = ry1, ry0, rx1, rx0
    ngeom = geom_body.shape[0]
    for g in range(ngeom):
        row = geoms[g]
        ex, ey, ez = geom_extent[g, 0], geom_extent[g, 1], geom_extent[g, 2]
        reach = abs(row[9]) * ex + abs(row[10]) * ey + abs(row[11]) * ez
        zmin, zmax = row[2] - reach, row[2] + reach
        boxes[g, 0] = 0
        boxes[g, 1] = 0  # empty unless set below
        boxes[g, 4] = 0
        if zmax < znear or zmin > zfar:
            continue
        in_front = zmin > znear
        if in_front:  # wholly in front of the camera: the box of the projected corners
            umin, umax, vmin, vmax = np.inf, -np.inf, np.inf, -np.inf
            for corner in range(8):
                sx = ex if corner & 1 else -ex
                sy = ey if corner & 2 else -ey
                sz = ez if corner & 4 else -ez
                px = row[0] + row[3] * sx + row[4] * sy + row[5] * sz
                py = row[1] + row[6] * sx + row[7] * sy + row[8] * sz
                pz = row[2] + row[9] * sx + row[10] * sy + row[11] * sz
                u = fx * px / pz + cx
                v = fy * py / pz + cy
                umin, umax = min(umin, u), max(umax, u)
                vmin, vmax = min(vmin, v), max(vmax, v)
            y0 = max(ry0, int(math.floor(max(vmin, -1.0))))
            y1 = min(ry1, int(math.floor(min(vmax, 1e9))) + 1)
            x0 = max(rx0, int(math.floor(max(umin, -1.0))))
            x1 = min(rx1, int(math.floor(min(umax, 1e9))) + 1)
        else:  # crosses the near plane: any ray of the region may enter it beyond znear
            y0, y1, x0, x1 = ry0, ry1, rx0, rx1
        if y0 >= y1 or x0 >= x1:
            continue
        boxes[g, 0], boxes[g, 1], boxes[g, 2], boxes[g, 3] = y0, y1, x0, x1
        boxes[g, 4] = 1 if in_front else 0
        uy0, uy1, ux0, ux1 = min(uy0, y0), max(uy1, y1), min(ux0, x0), max(ux1, x1)
    if uy0 >= uy1:
        return uy0, uy0, ux0, ux0
    for y in range(uy0, uy1):
        for x in range(ux0, ux1):
            zbuf[y, x] = np.inf
    for g in range(ngeom):
        y0, y1, x0, x1 = boxes[g, 0], boxes[g, 1], boxes[g, 2], boxes[g, 3]
        if y0 >= y1:
            continue
        row = geoms[g]
        kind = geom_type[g]
        spans = boxes[g, 4] == 1 and (boxes[g, 3] - boxes[g, 2]) > 16  # narrow boxes: not worth it
        # each kind gets its own copy of the pixel loop, with no branch on the kind inside
        if kind == CAPSULE:
            _cast(CAPSULE, row, geom_size[g], y0, y1, x0, x1, intrinsics, columns, zbuf, spans)
        elif kind == SPHERE:
            _cast(SPHERE, row, geom_size[g], y0, y1, x0, x1, intrinsics, columns, zbuf, spans)
        elif kind == BOX:
            _cast(BOX, row, geom_size[g], y0, y1, x0, x1, intrinsics, columns, zbuf, spans)
        elif kind == CYLINDER:
            _cast(CYLINDER, row, geom_size[g], y0, y1, x0, x1, intrinsics, columns, zbuf, spans)
        else:
            _cast(ELLIPSOID, row, geom_size[g], y0, y1, x0, x1, intrinsics, columns, zbuf, spans)
    return uy0, uy1, ux0, ux1


@njit(cache=True, inline="always", error_model="numpy")
def _residual(t, z, clamp):
    """``min(|z - r|, T)`` in float32 for traced depth ``t`` (inf: nothing) and observed ``z`` (0: none); a
    pixel seen by one side only gives ``min(depth, T)``, as :func:`hand_fit_env.objective.pixel_sums`."""
    r = np.float32(t) if t < np.inf else np.float32(0.0)
    return min(abs(z - r), clamp)


@njit(cache=True, error_model="numpy")
def _sums(zbuf, box, observed, row_prefix, rows_prefix, clamp):
    """``(depth residual, rendered, overlap)`` of one traced hypothesis against the observed frame.

    Inside the union box every pixel adds :func:`_residual` (branch-free, four partial sums per row so
    the additions do not wait on each other); outside it nothing is drawn, so each observed pixel adds
    ``min(z, T)``, taken from the frame's prefix sums (``row_prefix`` ``(H, W + 1)``: per row, over
    columns; ``rows_prefix`` ``(H + 1,)``: over whole rows). Differences of equal prefixes are exactly 0,
    so a hypothesis that covers every observed pixel gets no rounding from them.
    """
    uy0, uy1, ux0, ux1 = box
    height, width = observed.shape
    residual = rows_prefix[uy0] + (rows_prefix[height] - rows_prefix[uy1])
    rendered = 0
    overlap = 0
    for y in range(uy0, uy1):
        residual += row_prefix[y, ux0] + (row_prefix[y, width] - row_prefix[y, ux1])
        zseg = zbuf[y, ux0:ux1]
        oseg = observed[y, ux0:ux1]
        n = zseg.shape[0]
        acc0 = acc1 = acc2 = acc3 = 0.0
        for i in range(n):
            t = zseg[i]
            z = oseg[i]
            drawn = t < np.inf
            rendered += drawn
            overlap += drawn & (z > 0)
        i = 0
        while i + 4 <= n:
            acc0 += _residual(zseg[i], oseg[i], clamp)
            acc1 += _residual(zseg[i + 1], oseg[i + 1], clamp)
            acc2 += _residual(zseg[i + 2], oseg[i + 2], clamp)
            acc3 += _residual(zseg[i + 3], oseg[i + 3], clamp)
            i += 4
        while i < n:
            acc0 += _residual(zseg[i], oseg[i], clamp)
            i += 1
        residual += (acc0 + acc1) + (acc2 + acc3)
    return residual, rendered, overlap


# --------------------------------------------------------------------------- batches
@njit(cache=True, error_model="numpy")
def _score_one(i, qpos, tree, geom_body, geom_pos, geom_quat, geom_type, geom_size, geom_extent, cam_pos,
               cam_axes, intrinsics, columns, region, observed, row_prefix, rows_prefix, clamp, zbuf, bodies,
               geoms, boxes, out):
    box = _trace(qpos[i], tree, geom_body, geom_pos, geom_quat, geom_type, geom_size, geom_extent, cam_pos,
                 cam_axes, intrinsics, columns, region, zbuf, bodies, geoms, boxes)
    residual, rendered, overlap = _sums(zbuf, box, observed, row_prefix, rows_prefix, clamp)
    out[i, 0] = residual
    out[i, 1] = rendered
    out[i, 2] = overlap


@njit(cache=True, parallel=True, error_model="numpy")
def score_parallel(qpos, tree, geom_body, geom_pos, geom_quat, geom_type, geom_size, geom_extent, cam_pos,
                   cam_axes, intrinsics, columns, region, observed, row_prefix, rows_prefix, clamp, zbufs,
                   bodies, geoms, boxes, out):
    """``out[i] = (depth residual, rendered, overlap)`` of every pose ``qpos[i]``, threads over poses."""
    for i in prange(qpos.shape[0]):
        tid = numba.get_thread_id()
        _score_one(i, qpos, tree, geom_body, geom_pos, geom_quat, geom_type, geom_size, geom_extent, cam_pos,
                   cam_axes, intrinsics, columns, region, observed, row_prefix, rows_prefix, clamp, zbufs[tid],
                   bodies[tid], geoms[tid], boxes[tid], out)


@njit(cache=True, error_model="numpy")
def score_serial(qpos, tree, geom_body, geom_pos, geom_quat, geom_type, geom_size, geom_extent, cam_pos,
                 cam_axes, intrinsics, columns, region, observed, row_prefix, rows_prefix, clamp, zbufs,
                 bodies, geoms, boxes, out):
    """:func:`score_parallel` in the calling thread (no threading layer: safe in forked children)."""
    for i in range(qpos.shape[0]):
        _score_one(i, qpos, tree, geom_body, geom_pos, geom_quat, geom_type, geom_size, geom_extent, cam_pos,
                   cam_axes, intrinsics, columns, region, observed, row_prefix, rows_prefix, clamp, zbufs[0],
                   bodies[0], geoms[0], boxes[0], out)


@njit(cache=True, error_model="numpy")
def _render_one(i, qpos, tree, geom_body, geom_pos, geom_quat, geom_type, geom_size, geom_extent, cam_pos,
                cam_axes, intrinsics, columns, region, zbuf, bodies, geoms, boxes, out):
    uy0, uy1, ux0, ux1 = _trace(qpos[i], tree, geom_body, geom_pos, geom_quat, geom_type, geom_size, geom_extent,
                                cam_pos, cam_axes, intrinsics, columns, region, zbuf, bodies, geoms, boxes)
    image = out[i]
    image[:, :] = 0.0
    for y in range(uy0, uy1):
        for x in range(ux0, ux1):
            t = zbuf[y, x]
            if t < np.inf:
                image[y - region[0], x - region[2]] = np.float32(t)


@njit(cache=True, parallel=True, error_model="numpy")
def render_parallel(qpos, tree, geom_body, geom_pos, geom_quat, geom_type, geom_size, geom_extent, cam_pos,
                    cam_axes, intrinsics, columns, region, zbufs, bodies, geoms, boxes, out):
    """Depth images ``out`` ``(N, h, w)`` float32 mm (0 = nothing) of the ``region`` of every pose."""
    for i in prange(qpos.shape[0]):
        tid = numba.get_thread_id()
        _render_one(i, qpos, tree, geom_body, geom_pos, geom_quat, geom_type, geom_size, geom_extent, cam_pos,
                    cam_axes, intrinsics, columns, region, zbufs[tid], bodies[tid], geoms[tid], boxes[tid], out)


@njit(cache=True, error_model="numpy")
def render_serial(qpos, tree, geom_body, geom_pos, geom_quat, geom_type, geom_size, geom_extent, cam_pos,
                  cam_axes, intrinsics, columns, region, zbufs, bodies, geoms, boxes, out):
    """:func:`render_parallel` in the calling thread."""
    for i in range(qpos.shape[0]):
        _render_one(i, qpos, tree, geom_body, geom_pos, geom_quat, geom_type, geom_size, geom_extent, cam_pos,
                    cam_axes, intrinsics, columns, region, zbufs[0], bodies[0], geoms[0], boxes[0], out)


@njit(cache=True, error_model="numpy")
def kinematics_serial(qpos, tree, geom_body, geom_pos, geom_quat, cam_pos, cam_axes, bodies_out, geoms_out):
    """Body poses ``bodies_out`` ``(N, nbody, 16)`` (xpos m, xquat, xmat) and drawn geoms in the camera
    frame ``geoms_out`` ``(N, G, 12)`` (centre mm, rotation geom -> camera) of every pose: for tests."""
    body_parent, body_jntadr, body_jntnum, body_pos, body_quat, jnt_type, jnt_qposadr, jnt_pos, jnt_axis, \
        qpos0 = tree
    for i in range(qpos.shape[0]):
        _kinematics(qpos[i], body_parent, body_jntadr, body_jntnum, body_pos, body_quat, jnt_type, jnt_qposadr,
                    jnt_pos, jnt_axis, qpos0, bodies_out[i])
        _geoms_in_camera(bodies_out[i], geom_body, geom_pos, geom_quat, cam_pos, cam_axes, geoms_out[i])
