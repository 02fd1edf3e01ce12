"""Compiled loops of the legged features and judge: the route query from one point, the route's
future samples, the past samples from the pose history, the vertical height rays against boxes
and cylinders, the obstacle fan's ray directions, the foot contacts and the judge's contact
classes.

Each control step asks the floor route for the path from the robot, casts 36 height rays and
classifies the contacts; in numpy that is some 100 small array operations whose call overhead,
not their arithmetic, is the cost (about half a millisecond per step once the physics has
cooled the caches). The same arithmetic as plain loops, compiled by numba, costs a few
microseconds. The numpy versions stay in :mod:`sim.legged.route`, :mod:`sim.legged.features`
and :mod:`sim.legged.task` as the reference: they run where numba is missing
(:data:`AVAILABLE`), and ``tests/sim/legged/test_kernels.py`` holds both to the same results.

Shapes follow :class:`sim.legged.route.FloorRoute`'s per-scene arrays: ``P`` polygons of at
most ``H`` half-planes each (``normal (P, H, 2)``, ``offset (P, H)``, padding rows
``0 . x <= 1``), ``R`` reachable corners.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from typing import Any, TypeVar

import numpy as np

_log = logging.getLogger(__name__)

F = TypeVar("F", bound=Callable[..., Any])

try:
    from numba import njit as _njit

    AVAILABLE = True
except ImportError:  # pragma: no cover - numba is a dependency; a platform may lack it
    AVAILABLE = False
    _log.info("numba is not installed: the legged features run their numpy versions")


def _compiled(fn: F) -> F:
    if not AVAILABLE:
        return fn
    return _njit(cache=True, nogil=True)(fn)  # type: ignore[return-value]


# the route query's outcome
STRAIGHT, VIA_CORNER, UNREACHABLE = 0, 1, 2


@_compiled
def route_query(
    p: np.ndarray,
    normal: np.ndarray,
    offset: np.ndarray,
    poly_len: np.ndarray,
    eps: float,
    ends: np.ndarray,
    tan_mat: np.ndarray,
    tan_off: np.ndarray,
    corner_dist: np.ndarray,
    head: np.ndarray,
) -> tuple[int, int, int, float]:
    """The first leg of the shortest route from ``p`` ``(2,)``.

    Mirrors :meth:`sim.legged.route.FloorRoute._route`: a point inside a (shrunk) polygon
    first leaves it across its nearest edge (at most three times); from there the route runs
    straight to the goal (``ends[-1]``) when that segment clears every polygon, else to the
    tangent corner ``ends[i]`` it sees with the least ``|corner - q| + corner_dist[i]``.

    Args:
        p: Query point [m].
        normal, offset: The polygons' outward edge normals and shrunk offsets.
        poly_len: Edges of each polygon ``(P,)``.
        eps: The shrink of ``offset`` [m] (``_push_out`` undoes it).
        ends: Reachable corners, then the goal ``(R + 1, 2)`` [m].
        tan_mat, tan_off: The tangent test as ``q @ tan_mat - tan_off`` ``(2R,)``.
        corner_dist: Route length from each reachable corner to the goal ``(R,)`` [m].
        head: Output ``(4, 2)``: ``p`` and the points it was pushed out to.

    Returns:
        ``(kind, n_head, corner, length)``: :data:`STRAIGHT`, :data:`VIA_CORNER` or
        :data:`UNREACHABLE`; rows of ``head`` used; the corner's index into ``ends``
        (``-1`` unless via a corner); the route length [m] (``inf`` when unreachable).
    """
    n_head, qx, qy = _leave_polygons(p, normal, offset, poly_len, eps, head)
    lead = _polyline_length(head, n_head)
    # q . n of every half-plane, once: each segment from q clips against the same values
    qn = _normal_dots(qx, qy, normal)
    goal = len(corner_dist)
    dx, dy = ends[goal, 0] - qx, ends[goal, 1] - qy
    goal_dist = math.sqrt(dx * dx + dy * dy)
    if _clear(qn, ends[goal, 0], ends[goal, 1], normal, offset):
        return STRAIGHT, n_head, -1, lead + goal_dist
    best, best_cost = _best_corner(qx, qy, qn, ends, tan_mat, tan_off, corner_dist, normal, offset)
    if best < 0:
        return UNREACHABLE, n_head, -1, math.inf
    return VIA_CORNER, n_head, best, lead + best_cost


@_compiled
def _leave_polygons(
    p: np.ndarray,
    normal: np.ndarray,
    offset: np.ndarray,
    poly_len: np.ndarray,
    eps: float,
    head: np.ndarray,
) -> tuple[int, float, float]:
    """Push ``p`` ``(2,)`` [m] out of the (shrunk) polygons it lies in, each time across the
    nearest edge, at most three times (as :meth:`FloorRoute._push_out`); writes ``p`` and the
    points it was pushed out to into ``head`` ``(4, 2)`` [m].

    Returns:
        ``(n_head, qx, qy)``: rows of ``head`` used and the last of them [m].
    """
    qx, qy = p[0], p[1]
    head[0, 0], head[0, 1] = qx, qy
    n_head = 1
    for _ in range(3):
        inside = _polygon_at(qx, qy, normal, offset)
        if inside < 0:
            break
        best_e, best_d = 0, math.inf
        for e in range(poly_len[inside]):
            nx, ny = normal[inside, e, 0], normal[inside, e, 1]
            depth = offset[inside, e] + eps - (nx * qx + ny * qy)
            if depth < best_d:
                best_e, best_d = e, depth
        step = best_d + 10 * eps
        qx = qx + normal[inside, best_e, 0] * step
        qy = qy + normal[inside, best_e, 1] * step
        head[n_head, 0], head[n_head, 1] = qx, qy
        n_head += 1
    return n_head, qx, qy


@_compiled
def _polygon_at(qx: float, qy: float, normal: np.ndarray, offset: np.ndarray) -> int:
    """Index of the first polygon whose every half-plane holds ``(qx, qy)`` [m] strictly
    inside (``q . n - offset < 0``), or -1 when it lies in none."""
    n_poly, n_half = offset.shape
    for k in range(n_poly):
        all_in = True
        for h in range(n_half):
            if qx * normal[k, h, 0] + qy * normal[k, h, 1] - offset[k, h] >= 0:
                all_in = False
                break
        if all_in:
            return k
    return -1


@_compiled
def _polyline_length(pts: np.ndarray, n: int) -> float:
    """Length [m] of the polyline through the first ``n`` rows of ``pts`` ``(>= n, 2)`` [m]."""
    length = 0.0
    for i in range(1, n):
        dx, dy = pts[i, 0] - pts[i - 1, 0], pts[i, 1] - pts[i - 1, 1]
        length += math.sqrt(dx * dx + dy * dy)
    return length


@_compiled
def _normal_dots(qx: float, qy: float, normal: np.ndarray) -> np.ndarray:
    """``q . normal`` of every half-plane ``(P, H)`` [m] for ``q = (qx, qy)`` [m]."""
    n_poly, n_half = normal.shape[0], normal.shape[1]
    qn = np.empty((n_poly, n_half))
    for k in range(n_poly):
        for h in range(n_half):
            qn[k, h] = qx * normal[k, h, 0] + qy * normal[k, h, 1]
    return qn


@_compiled
def _best_corner(
    qx: float,
    qy: float,
    qn: np.ndarray,
    ends: np.ndarray,
    tan_mat: np.ndarray,
    tan_off: np.ndarray,
    corner_dist: np.ndarray,
    normal: np.ndarray,
    offset: np.ndarray,
) -> tuple[int, float]:
    """The reachable corner to turn at from ``q = (qx, qy)`` [m]: among the corners ``q``
    sees clear (``qn``: ``q . normal`` ``(P, H)``) and is tangent to (``q @ tan_mat - tan_off``
    ``(2R,)`` of one sign), the one with the least ``|corner - q| + corner_dist``.

    Returns:
        ``(corner, cost)``: its index into ``ends`` (-1 if none) and that cost [m] (``inf``).
    """
    n_corner = len(corner_dist)
    best, best_cost = -1, math.inf
    for i in range(n_corner):
        dx, dy = ends[i, 0] - qx, ends[i, 1] - qy
        dist = math.sqrt(dx * dx + dy * dy)
        a = qx * tan_mat[0, i] + qy * tan_mat[1, i] - tan_off[i]
        b = qx * tan_mat[0, n_corner + i] + qy * tan_mat[1, n_corner + i] - tan_off[n_corner + i]
        if a * b < -1e-9 * dist:
            continue  # not tangent: no shortest path turns there
        cost = dist + corner_dist[i]
        if cost < best_cost and _clear(qn, ends[i, 0], ends[i, 1], normal, offset):
            best, best_cost = i, cost
    return best, best_cost


@_compiled
def _clear(
    an: np.ndarray, bx: float, by: float, normal: np.ndarray, offset: np.ndarray
) -> bool:
    """Whether the segment ``a -> b`` stays out of every polygon's interior (Cyrus-Beck
    clipping against each polygon's half-planes, as :meth:`FloorRoute._clear`); ``an`` is
    ``a . normal`` ``(P, H)``."""
    n_poly, n_half = offset.shape
    for k in range(n_poly):
        enter, leave = -math.inf, math.inf
        parallel_out = False
        for h in range(n_half):
            nx, ny = normal[k, h, 0], normal[k, h, 1]
            na = an[k, h] - offset[k, h]
            nd = (bx * nx + by * ny) - an[k, h]
            if nd < 0:
                enter = max(enter, -na / nd)
            elif nd > 0:
                leave = min(leave, -na / nd)
            elif na >= 0:
                parallel_out = True
                break
        if not parallel_out and min(leave, 1.0) > max(enter, 0.0):
            return False
    return True


@_compiled
def future_samples(
    pts: np.ndarray,
    total: float,
    pose: np.ndarray,
    n: int,
    dt: float,
    speed: float,
    max_yaw_rate: float,
    local: np.ndarray,
    dirs: np.ndarray,
) -> None:
    """The route's future samples in the base frame, as :meth:`FloorRoute.future`.

    Args:
        pts: The route polyline ``(K, 2)`` [m]; ``total`` its length [m].
        pose: Base pose ``(x, y, yaw)``.
        n, dt, speed: Samples, time between them [s], speed along the route [m/s].
        max_yaw_rate: Turn-rate limit of the facing [rad/s]; NaN for none.
        local, dirs: Outputs ``(n, 2)``: points and unit facings as ``(forward, left)``.
    """
    x, y, yaw = pose[0], pose[1], pose[2]
    k_seg = len(pts) - 1
    cum = np.empty(k_seg + 1)
    segs = np.empty(k_seg)
    idx = np.empty(k_seg, np.int64)
    m = 0
    cum[0] = 0.0
    for j in range(k_seg):
        dx, dy = pts[j + 1, 0] - pts[j, 0], pts[j + 1, 1] - pts[j, 1]
        seg = math.sqrt(dx * dx + dy * dy)
        if seg > 1e-12:  # zero-length segments carry no heading
            idx[m] = j
            segs[m] = seg
            cum[m + 1] = cum[m] + seg
            m += 1
    c, sn = math.cos(yaw), math.sin(yaw)
    for i in range(n):
        t = dt * (i + 1)
        s = min(speed * t, total)
        if m == 0:
            wx, wy, heading = pts[0, 0], pts[0, 1], yaw
        else:
            k = 0  # last segment start <= s, as searchsorted(side="right") - 1, clipped
            while k + 1 < m and cum[k + 1] <= s:
                k += 1
            j = idx[k]
            dx, dy = pts[j + 1, 0] - pts[j, 0], pts[j + 1, 1] - pts[j, 1]
            frac = min(max((s - cum[k]) / segs[k], 0.0), 1.0)
            wx, wy = pts[j, 0] + frac * dx, pts[j, 1] + frac * dy
            heading = math.atan2(dy, dx)
        if not math.isnan(max_yaw_rate):
            turn = (heading - yaw + math.pi) % (2 * math.pi) - math.pi  # geometry.wrap_angle
            lim = max_yaw_rate * t
            heading = yaw + min(max(turn, -lim), lim)
        rx, ry = wx - x, wy - y
        local[i, 0] = c * rx + sn * ry
        local[i, 1] = -sn * rx + c * ry
        dirs[i, 0] = math.cos(heading - yaw)
        dirs[i, 1] = math.sin(heading - yaw)


@_compiled
def past_samples(
    buf: np.ndarray,
    count: int,
    dt: float,
    t_past: np.ndarray,
    pose: np.ndarray,
    out: np.ndarray,
) -> None:
    """The past trajectory samples in the root frame of ``pose``, as
    :meth:`sim.legged.features.BaseHistory.ago` and :func:`sim.legged.features.to_root`.

    Args:
        buf: The history's ring buffer ``(capacity, 3)`` of ``(x, y, yaw)``; ``count`` pushes.
        dt: Control period [s]; ``t_past`` ``(k,)`` how long ago each sample is [s].
        pose: The root pose ``(x, y, yaw)``.
        out: Output ``(k, 4)`` rows of ``(forward, left, dir_forward, dir_left)``.
    """
    capacity = len(buf)
    filled = min(count, capacity)
    c, s = math.cos(pose[2]), math.sin(pose[2])
    for i in range(len(t_past)):
        steps = min(int(np.rint(t_past[i] / dt)), filled - 1)
        row = (count - 1 - steps) % capacity
        rx, ry = buf[row, 0] - pose[0], buf[row, 1] - pose[1]
        rel_yaw = buf[row, 2] - pose[2]
        out[i, 0] = c * rx + s * ry
        out[i, 1] = -s * rx + c * ry
        out[i, 2] = math.cos(rel_yaw)
        out[i, 3] = math.sin(rel_yaw)


@_compiled
def sample_heights(
    samples: np.ndarray,
    pose: np.ndarray,
    side_m: float,
    z0: float,
    probe_m: float,
    drop_m: float,
    plane_z: np.ndarray,
    box_pos: np.ndarray,
    box_rot: np.ndarray,
    box_half: np.ndarray,
    cyl_pos: np.ndarray,
    cyl_radius: np.ndarray,
    cyl_half: np.ndarray,
    cyl_cap: np.ndarray,
    out: np.ndarray,
) -> bool:
    """Terrain heights under the trajectory samples, as
    :func:`sim.legged.features.terrain_heights` with its
    :meth:`~sim.legged.features.HeightPrims.tops`: rays straight down from height ``z0``
    under each sample and ``side_m`` to its right and left, against planes, boxes and upright
    cylinders and capsules (``cyl_cap`` 1: a hemisphere on top).

    Args:
        samples: ``(n, 4)`` root-frame samples; ``pose`` the root pose ``(x, y, yaw)``.
        probe_m, drop_m: ``z0`` less the base height, and what a miss reads [m].
        out: Output ``(n, 3)``: ``(right, centre, left)`` heights relative to the base [m].

    Returns:
        False when a solid reaches above ``z0`` over a ray (it would start inside it; ``out``
        is then incomplete).
    """
    c, s = math.cos(pose[2]), math.sin(pose[2])
    floor = -math.inf
    for z in plane_z:
        if z < z0:
            floor = max(floor, z)
    for i in range(len(samples)):
        cx = c * samples[i, 0] - s * samples[i, 1] + pose[0]
        cy = s * samples[i, 0] + c * samples[i, 1] + pose[1]
        lx = -(s * samples[i, 2] + c * samples[i, 3])  # the facing turned +90 deg, world
        ly = c * samples[i, 2] - s * samples[i, 3]
        for j in range(3):
            side = (j - 1) * side_m
            px, py = cx + side * lx, cy + side * ly
            best = floor
            for b in range(len(box_pos)):
                rx, ry = px - box_pos[b, 0], py - box_pos[b, 1]
                bx = rx * box_rot[b, 0, 0] + ry * box_rot[b, 1, 0]  # R^T (x, y)
                by = rx * box_rot[b, 0, 1] + ry * box_rot[b, 1, 1]
                if abs(bx) <= box_half[b, 0] and abs(by) <= box_half[b, 1]:
                    z = box_pos[b, 2] + box_half[b, 2]
                    if z >= z0:
                        return False
                    best = max(best, z)
            for k in range(len(cyl_pos)):
                rx, ry = px - cyl_pos[k, 0], py - cyl_pos[k, 1]
                r2 = rx * rx + ry * ry
                if math.sqrt(r2) <= cyl_radius[k]:
                    dome = math.sqrt(max(cyl_radius[k] * cyl_radius[k] - r2, 0.0))
                    z = cyl_pos[k, 2] + cyl_half[k] + cyl_cap[k] * dome
                    if z >= z0:
                        return False
                    best = max(best, z)
            # as from mj_ray: the probe height less the distance down to the hit
            out[i, j] = probe_m - (z0 - best) if math.isfinite(best) else -drop_m
    return True


@_compiled
def fan_directions(yaw: float, angles: np.ndarray, vec: np.ndarray) -> None:
    """Unit horizontal ray directions at ``yaw + angles`` ``(n,)`` [rad] into ``vec``
    ``(3 n,)``, as :func:`sim.legged.features.obstacle_fan` lays them out for
    ``mj_multiRay``."""
    for i in range(len(angles)):
        a = yaw + angles[i]
        vec[3 * i] = math.cos(a)
        vec[3 * i + 1] = math.sin(a)
        vec[3 * i + 2] = 0.0


@_compiled
def fan_ranges(dist: np.ndarray, range_m: float) -> None:
    """``mj_multiRay`` distances in place: misses (``-1``) and hits beyond ``range_m`` read
    ``range_m``."""
    for i in range(len(dist)):
        if dist[i] < 0 or dist[i] > range_m:
            dist[i] = range_m


# contact classes of a geom (bits of the judge's ``kind`` array)
ROBOT, OBSTACLE, FLOOR, FOOT, FALL = 1, 2, 4, 8, 16
# what the judge saw (bits of contact_flags' result)
SELF_CONTACT, OBSTACLE_CONTACT, FLOOR_CONTACT, FALLEN = 1, 2, 4, 8


@_compiled
def foot_touch(
    geom1: np.ndarray,
    geom2: np.ndarray,
    dist: np.ndarray,
    foot_slot: np.ndarray,
    is_floor: np.ndarray,
    out: np.ndarray,
) -> None:
    """Foot contacts, as :func:`sim.legged.features.foot_contacts`: ``out[foot_slot[g]] = 1``
    for each touching contact (``dist <= 0``) of a foot geom ``g`` with a floor geom.

    Args:
        geom1, geom2, dist: The contacts' geoms and distances ``(ncon,)``.
        foot_slot: Per geom, its foot's index or ``-1`` ``(ngeom,)``.
        is_floor: Per geom, whether it is floor or terrain ``(ngeom,)``.
        out: Output ``(n_feet,)``, zeroed here.
    """
    out[:] = 0.0
    for i in range(len(dist)):
        if dist[i] > 0:
            continue
        g1, g2 = geom1[i], geom2[i]
        if foot_slot[g1] >= 0 and is_floor[g2]:
            out[foot_slot[g1]] = 1.0
        elif foot_slot[g2] >= 0 and is_floor[g1]:
            out[foot_slot[g2]] = 1.0


@_compiled
def contact_flags(geom1: np.ndarray, geom2: np.ndarray, dist: np.ndarray, kind: np.ndarray) -> int:
    """The legged judge's contact verdict, as :meth:`sim.legged.task.LeggedStage.judge`
    loops over the contacts: bits :data:`SELF_CONTACT` (robot on robot),
    :data:`OBSTACLE_CONTACT`, :data:`FLOOR_CONTACT` (a robot geom but a foot on the floor)
    and :data:`FALLEN` (one of the ``FALL`` geoms on the floor).

    Args:
        geom1, geom2, dist: The contacts' geoms and distances ``(ncon,)``; ``dist > 0`` is
            inside the margin but not touching.
        kind: Per geom, its class bits (:data:`ROBOT`, :data:`OBSTACLE`, :data:`FLOOR`,
            :data:`FOOT`, :data:`FALL`) ``(ngeom,)``.
    """
    flags = 0
    for i in range(len(dist)):
        if dist[i] > 0:
            continue
        k1, k2 = kind[geom1[i]], kind[geom2[i]]
        r1, r2 = (k1 & ROBOT) != 0, (k2 & ROBOT) != 0
        if r1 and r2:
            flags |= SELF_CONTACT
        elif r1 or r2:
            mine, other = (k1, k2) if r1 else (k2, k1)
            if other & OBSTACLE:
                flags |= OBSTACLE_CONTACT
            elif other & FLOOR and not mine & FOOT:
                flags |= FLOOR_CONTACT
                if mine & FALL:
                    flags |= FALLEN
    return flags
