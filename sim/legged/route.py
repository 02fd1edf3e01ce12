"""The floor route: a shortest 2-D path to the goal around inflated obstacle footprints.

A legged robot's PFNN needs a desired future trajectory (the original's gamepad) and its expert
needs velocity commands; both come from one route so that expert, data and run time agree. The
route is the shortest path on the floor from the robot to the goal that keeps out of every
obstacle footprint grown by the robot's half-width plus a margin.

The grown footprints (a box grows into a rounded rectangle, a cylinder into a larger disk) are
replaced by convex polygons that *contain* them (circumscribed arcs, ``segments`` per full
turn), so a path along the polygons never enters a grown footprint. Shortest paths among convex
polygons run straight between polygon corners (a visibility graph), so the route is built once
per scene: the corners, the corner pairs that see each other and are tangent to both their
polygons, and Dijkstra's distances from every corner to the goal. A query from a point then only
tests which tangent corners it sees (pure numpy, well under a millisecond for six obstacles;
``tests/sim/legged/test_route.py`` measures it).

Points are world ``(x, y)`` [m]; a base pose is ``(x, y, yaw)`` [m, m, rad]; the base frame on
the floor is ``(forward, left)`` as in :mod:`robopfnn.motion.trajectory`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from robopfnn.errors import ConfigError
from robopfnn.geometry import wrap_angles
from sim import robot as robotlib
from sim.legged import kernels
from sim.scene import Obstacle, Scene

_EPS = 1e-7  # [m] polygons are shrunk by this for the "enters the interior" tests
_ROUND_TYPES = frozenset(
    int(t)
    for t in (mujoco.mjtGeom.mjGEOM_CYLINDER, mujoco.mjtGeom.mjGEOM_SPHERE,
              mujoco.mjtGeom.mjGEOM_CAPSULE)
)  # fmt: skip
"""Geom types whose floor outline is the circle of their radius (``size[0]``)."""


@dataclass(frozen=True)
class Footprint2D:
    """An obstacle's outline on the floor.

    Attributes:
        kind: ``"box"`` (a rectangle) or ``"circle"``.
        centre: ``(x, y)`` [m].
        half: Rectangle half-extents ``(hx, hy)`` [m], or ``(radius, radius)`` for a circle.
        yaw: Rectangle rotation about z [rad].
    """

    kind: str
    centre: tuple[float, float]
    half: tuple[float, float]
    yaw: float = 0.0

    def distance(self, p: np.ndarray) -> np.ndarray:
        """Signed distance [m] from points ``p`` ``(..., 2)`` to the outline (negative inside)."""
        d = np.asarray(p, dtype=float) - np.asarray(self.centre)
        if self.kind == "circle":
            return np.asarray(np.linalg.norm(d, axis=-1) - self.half[0])
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        local = np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]], -1)
        q = np.abs(local) - np.asarray(self.half)
        outside = np.linalg.norm(np.maximum(q, 0.0), axis=-1)
        return np.asarray(outside + np.minimum(q.max(axis=-1), 0.0))

    def polygon(self, inflate: float, segments: int = 32) -> np.ndarray:
        """Convex polygon ``(M, 2)``, counter-clockwise, containing the outline grown by
        ``inflate`` [m] (its arcs circumscribed by ``segments``-gons per full turn)."""
        k = 4 * max(2, -(-int(segments) // 4))  # a multiple of 4 keeps box sides tangent
        ang = 2 * np.pi * (np.arange(k) + 0.5) / k
        ring = np.stack([np.cos(ang), np.sin(ang)], 1)
        if self.kind == "circle":
            r = (self.half[0] + inflate) / math.cos(math.pi / k)
            return np.asarray(self.centre) + r * ring
        r = inflate / math.cos(math.pi / k)
        hx, hy = self.half
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        rot = np.array([[c, -s], [s, c]])
        pts = []
        # each corner keeps the ring vertices of its own quadrant: together they are the
        # convex hull of four circumscribed rings, already in counter-clockwise order
        for sx, sy, quadrant in ((1, 1, 0), (-1, 1, 1), (-1, -1, 2), (1, -1, 3)):
            sel = (ang >= quadrant * np.pi / 2) & (ang < (quadrant + 1) * np.pi / 2)
            pts.append(np.array([sx * hx, sy * hy]) + r * ring[sel])
        return np.asarray(self.centre) + np.concatenate(pts) @ rot.T


def obstacle_footprint(ob: Obstacle) -> Footprint2D:
    """The floor outline of a scene obstacle: a box's rectangle, the circle of a vertical
    cylinder's or capsule's radius (a sphere counts by its widest circle)."""
    if ob.kind == "box":
        return Footprint2D("box", (ob.pos[0], ob.pos[1]), (ob.size[0], ob.size[1]), ob.yaw)
    return Footprint2D("circle", (ob.pos[0], ob.pos[1]), (ob.size[0], ob.size[0]))


def model_footprints(model: mujoco.MjModel) -> list[Footprint2D]:
    """Floor outlines of the obstacle geoms (group :data:`sim.robot.OBSTACLE_GROUP`) of a
    compiled scene (boxes turned about z, vertical cylinders and capsules, as
    :func:`sim.scene.build_spec` adds them); other shapes count by their bounding circle."""
    out = []
    for g in np.flatnonzero(
        (model.geom_bodyid == 0) & (model.geom_group == robotlib.OBSTACLE_GROUP)
    ):
        t = int(model.geom_type[g])
        pos, size, q = model.geom_pos[g], model.geom_size[g], model.geom_quat[g]
        centre = (float(pos[0]), float(pos[1]))
        if t == int(mujoco.mjtGeom.mjGEOM_BOX):
            yaw = 2.0 * math.atan2(float(q[3]), float(q[0]))  # obstacles only turn about z
            out.append(Footprint2D("box", centre, (float(size[0]), float(size[1])), yaw))
        elif t in _ROUND_TYPES:
            out.append(Footprint2D("circle", centre, (float(size[0]), float(size[0]))))
        else:
            r = float(model.geom_rbound[g])
            out.append(Footprint2D("circle", centre, (r, r)))
    return out


def _model_goal(model: mujoco.MjModel) -> np.ndarray:
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, robotlib.GOAL_BODY)
    if body >= 0:
        return np.array(model.body_pos[body][:2], dtype=float)
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, robotlib.GOAL_SITE)
    if site < 0:
        raise ConfigError("scene has neither a goal mocap body nor a goal site")
    return np.array(model.site_pos[site][:2], dtype=float)


@dataclass(frozen=True)
class RouteConfig:
    """Polygon resolution and the velocity-command law.

    Attributes:
        segments: Polygon vertices per full turn of a grown arc.
        max_speed: Forward speed limit [m/s] (Stanford Pupper's class of robot).
        max_yaw_rate: Turn rate limit [rad/s].
        lookahead_m: Distance along the route to the point the robot steers at [m].
        yaw_gain: Turn rate per heading error [1/s].
        turn_in_place_rad: Heading error at and beyond which forward speed is zero [rad];
            below it the speed falls linearly with the error.
        slow_radius_m: Within this route distance of the goal the speed falls linearly [m].
        min_speed: Forward speed floor while slowing for the goal [m/s].
        stop_radius_m: Within this distance of the goal the command is zero [m].
    """

    segments: int = 32
    max_speed: float = 0.25
    max_yaw_rate: float = 1.0
    lookahead_m: float = 0.3
    yaw_gain: float = 2.0
    turn_in_place_rad: float = math.pi / 2
    slow_radius_m: float = 0.5
    min_speed: float = 0.03
    stop_radius_m: float = 0.03

    def __post_init__(self) -> None:
        if self.segments < 8:
            raise ConfigError(f"route segments must be >= 8, got {self.segments}")
        if self.max_speed <= 0 or self.max_yaw_rate <= 0 or self.lookahead_m <= 0:
            raise ConfigError("route speed, yaw-rate and lookahead limits must be > 0")


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.asarray(a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0])


class FloorRoute:
    """Shortest floor path to one goal around the grown obstacle footprints of one scene.

    Args:
        scene: A :class:`sim.scene.Scene` (obstacles and goal from it) or a compiled scene
            model (obstacle geoms of group :data:`sim.robot.OBSTACLE_GROUP`, the goal body).
        robot_half_width: The robot's half-width [m].
        margin: Extra clearance [m]; footprints grow by ``robot_half_width + margin``.
        goal: Goal ``(x, y)`` [m] instead of the scene's.
        config: Polygon resolution and command limits.

    Raises:
        ConfigError: the goal lies inside a grown footprint.
    """

    def __init__(
        self,
        scene: Scene | mujoco.MjModel,
        robot_half_width: float,
        margin: float = 0.05,
        *,
        goal: np.ndarray | None = None,
        config: RouteConfig | None = None,
    ) -> None:
        self.cfg = cfg = config or RouteConfig()
        if isinstance(scene, Scene):
            feet = [obstacle_footprint(o) for o in scene.obstacles]
            g = np.array(scene.goal[:2], dtype=float)
        else:
            feet = model_footprints(scene)
            g = _model_goal(scene)
        self.goal: np.ndarray = np.asarray(goal, dtype=float)[:2] if goal is not None else g
        self.inflate = float(robot_half_width + margin)
        self.footprints: tuple[Footprint2D, ...] = tuple(feet)
        self.polygons: tuple[np.ndarray, ...] = tuple(
            f.polygon(self.inflate, cfg.segments) for f in feet
        )
        self._last: tuple[tuple[float, float], np.ndarray, float] | None = None
        self._build()

    # --- construction -------------------------------------------------------------------

    def _build(self) -> None:
        polys = self.polygons
        P = len(polys)
        H = max((len(p) for p in polys), default=1)
        normal = np.zeros((max(P, 1), H, 2))
        offset = np.ones((max(P, 1), H))  # padding: 0 . x <= 1 always holds
        verts, prev, nxt, pid = [], [], [], []
        start = 0
        for k, poly in enumerate(polys):
            m = len(poly)
            edge = np.roll(poly, -1, axis=0) - poly
            n = np.stack([edge[:, 1], -edge[:, 0]], 1)  # outward for counter-clockwise
            n /= np.linalg.norm(n, axis=1, keepdims=True)
            normal[k, :m] = n
            offset[k, :m] = np.sum(n * poly, axis=1) - _EPS
            idx = np.arange(m)
            verts.append(poly)
            prev.append(start + (idx - 1) % m)
            nxt.append(start + (idx + 1) % m)
            pid.append(np.full(m, k))
            start += m
        self._normal, self._offset, self._npoly = normal, offset, P
        V = np.concatenate(verts) if verts else np.zeros((0, 2))
        self._verts = V
        self._prev = np.concatenate(prev) if prev else np.zeros(0, int)
        self._next = np.concatenate(nxt) if nxt else np.zeros(0, int)
        self._pid = np.concatenate(pid) if pid else np.zeros(0, int)
        if self._inside(self.goal[None]).any():
            raise ConfigError(
                f"goal {self.goal.round(3).tolist()} lies within {self.inflate:.3f} m of an "
                "obstacle: no route can reach it"
            )
        self._valid = ~self._inside(V) if len(V) else np.zeros(0, bool)
        nodes = np.concatenate([V, self.goal[None]])  # the goal is the last node
        n_nodes = len(nodes)
        rows, cols, w = [], [], []
        ii, jj = np.triu_indices(len(V), 1)
        keep = self._valid[ii] & self._valid[jj]
        ii, jj = ii[keep], jj[keep]
        keep = self._tangent(jj, V[ii]) & self._tangent(ii, V[jj])
        ii, jj = ii[keep], jj[keep]
        if len(ii):
            clear = self._clear(V[ii], V[jj])
            rows.append(ii[clear])
            cols.append(jj[clear])
        # corners that see the goal directly
        vi = np.flatnonzero(self._valid)
        vi = vi[self._tangent(vi, np.broadcast_to(self.goal, (len(vi), 2)))]
        if len(vi):
            clear = self._clear(V[vi], np.broadcast_to(self.goal, (len(vi), 2)))
            rows.append(vi[clear])
            cols.append(np.full(int(clear.sum()), n_nodes - 1))
        r = np.concatenate(rows) if rows else np.zeros(0, int)
        c = np.concatenate(cols) if cols else np.zeros(0, int)
        w = np.linalg.norm(nodes[r] - nodes[c], axis=1)
        graph = coo_matrix((w, (r, c)), shape=(n_nodes, n_nodes)).tocsr()
        dist, pred = dijkstra(graph, directed=False, indices=n_nodes - 1, return_predecessors=True)
        self._dist = np.asarray(dist[:-1])  # (V,) route length from each corner to the goal
        self._pred = np.asarray(pred[:-1])  # next node on the way (index n_nodes-1 = goal)
        self._nodes = nodes
        self._reachable = np.flatnonzero(self._valid & np.isfinite(self._dist))
        self.n_edges = len(r)
        self._prepare_queries()

    def _prepare_queries(self) -> None:
        """Per-scene constants of a query from one point (:meth:`_route`), so that it costs a
        handful of numpy calls: the tangent test and the clipping are linear in the point."""
        cand = self._reachable
        pv = self._verts[cand]
        e_prev = self._verts[self._prev[cand]] - pv
        e_next = self._verts[self._next[cand]] - pv
        # cross(q - pv, e) = q . (e_y, -e_x) - cross(pv, e): both tests in one product
        self._tan_mat = np.concatenate(
            [np.stack([e_prev[:, 1], -e_prev[:, 0]], 1), np.stack([e_next[:, 1], -e_next[:, 0]], 1)]
        ).T  # (2, 2R)
        self._tan_off = np.concatenate([_cross(pv, e_prev), _cross(pv, e_next)])  # (2R,)
        self._cand_pts = pv
        self._ends = np.concatenate([pv, self.goal[None]])  # corners, then the goal
        P, H = self._offset.shape
        self._flat = self._normal.reshape(P * H, 2).T  # (2, P*H)
        self._flat_off = self._offset.reshape(P * H)
        self._ends_n = self._ends @ self._flat  # (R+1, P*H): ends . normals
        # the compiled query's inputs (sim.legged.kernels.route_query), contiguous
        self._k_normal = np.ascontiguousarray(self._normal[: self._npoly])
        self._k_offset = np.ascontiguousarray(self._offset[: self._npoly])
        self._k_len = np.array([len(p) for p in self.polygons], dtype=np.int64)
        self._k_ends = np.ascontiguousarray(self._ends)
        self._k_tan_mat = np.ascontiguousarray(self._tan_mat)
        self._k_tan_off = np.ascontiguousarray(self._tan_off)
        self._k_dist = np.ascontiguousarray(self._dist[cand])
        self._k_head = np.empty((4, 2))
        self._chains: dict[int, np.ndarray] = {}

    def _inside(self, p: np.ndarray) -> np.ndarray:
        """``(N,)`` bool: points strictly inside some (shrunk) polygon."""
        if not self._npoly:
            return np.zeros(len(p), bool)
        s = np.einsum("phk,nk->nph", self._normal, p) - self._offset[None]  # (N, P, H)
        return np.asarray((s < 0).all(axis=2).any(axis=1))

    def _inside_which(self, p: np.ndarray) -> np.ndarray:
        """Polygons containing point ``p`` ``(2,)``."""
        if not self._npoly:
            return np.zeros(0, int)
        s = (p @ self._flat - self._flat_off).reshape(self._offset.shape)
        return np.flatnonzero((s < 0).all(axis=1))

    def _tangent(self, v: np.ndarray, other: np.ndarray) -> np.ndarray:
        """``(N,)`` bool: the line from corner ``v[i]`` to ``other[i]`` leaves the corner's
        polygon on one side (only such corners lie on shortest paths)."""
        pv = self._verts[v]
        d = other - pv
        a = _cross(d, self._verts[self._prev[v]] - pv)
        b = _cross(d, self._verts[self._next[v]] - pv)
        scale = np.linalg.norm(d, axis=1) * 1e-9
        return np.asarray(a * b >= -scale)

    def _clear(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """``(N,)`` bool: segments ``a[i] -> b[i]`` stay out of every polygon's interior
        (Cyrus-Beck clipping against each polygon's half-planes)."""
        if not self._npoly:
            return np.ones(len(a), bool)
        d = b - a
        P, H = self._offset.shape
        flat = self._normal.reshape(P * H, 2).T  # a matrix product: einsum's loop was slower
        na = (a @ flat).reshape(len(a), P, H) - self._offset[None]  # (N, P, H)
        nd = (d @ flat).reshape(len(a), P, H)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = -na / nd
        enter = np.where(nd < 0, t, -np.inf).max(axis=2)
        leave = np.where(nd > 0, t, np.inf).min(axis=2)
        parallel_out = ((nd == 0) & (na >= 0)).any(axis=2)
        lo = np.maximum(enter, 0.0)
        hi = np.minimum(leave, 1.0)
        hits = (hi > lo) & ~parallel_out
        return np.asarray(~hits.any(axis=1))

    # --- queries ------------------------------------------------------------------------

    def route(self, p_xy: np.ndarray) -> tuple[np.ndarray, float]:
        """The whole route from ``p_xy`` ``(2,)``: polyline ``(K, 2)`` from ``p_xy`` to the goal
        and its length [m] (``inf`` with a straight polyline when no route exists).

        A point inside a grown footprint (the robot strayed) first leaves it the shortest way.
        """
        p = np.asarray(p_xy, dtype=float)[:2]
        key = (float(p[0]), float(p[1]))
        if self._last is not None and self._last[0] == key:
            return self._last[1].copy(), self._last[2]
        pts, length = self._route(p)
        self._last = (key, pts, length)  # a control step asks for the same point repeatedly
        return pts.copy(), length

    def _route(self, p: np.ndarray) -> tuple[np.ndarray, float]:
        if not kernels.AVAILABLE:
            return self._route_numpy(p)
        kind, n_head, corner, length = kernels.route_query(
            p, self._k_normal, self._k_offset, self._k_len, _EPS, self._k_ends,
            self._k_tan_mat, self._k_tan_off, self._k_dist, self._k_head,
        )  # fmt: skip
        head = self._k_head[:n_head]
        if kind != kernels.VIA_CORNER:
            return np.concatenate([head, self.goal[None]]), length
        return np.concatenate([head, self._chain(int(self._reachable[corner]))]), length

    def _chain(self, corner: int) -> np.ndarray:
        """Nodes ``(K, 2)`` of the shortest route from a corner to the goal (both included)."""
        chain = self._chains.get(corner)
        if chain is None:
            nodes = [corner]
            goal_node = len(self._nodes) - 1
            while nodes[-1] != goal_node:
                nodes.append(int(self._pred[nodes[-1]]))
            chain = self._chains[corner] = self._nodes[nodes]
        return chain

    def _route_numpy(self, p: np.ndarray) -> tuple[np.ndarray, float]:
        """:meth:`_route` in numpy (the reference of :func:`sim.legged.kernels.route_query`)."""
        head = [p]
        q = p
        for _ in range(3):
            inside = self._inside_which(q)
            if not len(inside):
                break
            q = self._push_out(q, int(inside[0]))
            head.append(q)
        out = np.stack(head)
        lead = float(np.sum(np.linalg.norm(np.diff(out, axis=0), axis=1)))
        # tangent corners seen from q, and the goal (last): one clipping pass for all
        R = len(self._reachable)
        d = self._ends - q  # (R+1, 2)
        dist = np.sqrt(np.einsum("ij,ij->i", d, d))
        ab = (q @ self._tan_mat - self._tan_off).reshape(2, R)
        pick = np.flatnonzero(np.append(ab[0] * ab[1] >= -1e-9 * dist[:R], True))
        clear = self._clear_from(q, pick)
        if clear[-1]:  # the straight line is the shortest of all
            return np.concatenate([out, self.goal[None]]), lead + float(dist[R])
        seen = pick[:-1][clear[:-1]]
        if not len(seen):
            return np.concatenate([out, self.goal[None]]), math.inf
        cost = dist[seen] + self._dist[self._reachable[seen]]
        i = int(np.argmin(cost))
        return np.concatenate([out, self._chain(int(self._reachable[seen[i]]))]), lead + float(
            cost[i]
        )

    def _clear_from(self, q: np.ndarray, pick: np.ndarray) -> np.ndarray:
        """:meth:`_clear` for the segments from one point ``q`` to the query ends ``pick``
        (indices into the corners-then-goal array), from the per-scene products."""
        if not self._npoly:
            return np.ones(len(pick), bool)
        qn = q @ self._flat  # (P*H,)
        na = qn - self._flat_off
        nd = self._ends_n[pick] - qn  # (N, P*H)
        P, H = self._offset.shape
        with np.errstate(divide="ignore", invalid="ignore"):
            t = -na / nd
        t = t.reshape(len(pick), P, H)
        nd = nd.reshape(len(pick), P, H)
        enter = np.where(nd < 0, t, -np.inf).max(axis=2)
        leave = np.where(nd > 0, t, np.inf).min(axis=2)
        parallel_out = ((nd == 0) & (na.reshape(P, H) >= 0)).any(axis=2)
        hits = (np.minimum(leave, 1.0) > np.maximum(enter, 0.0)) & ~parallel_out
        return np.asarray(~hits.any(axis=1))

    def _push_out(self, q: np.ndarray, k: int) -> np.ndarray:
        m = len(self.polygons[k])
        n, c = self._normal[k, :m], self._offset[k, :m] + _EPS
        depth = c - n @ q  # (m,) > 0 inside each half-plane
        e = int(np.argmin(depth))
        return np.asarray(q + n[e] * (depth[e] + 10 * _EPS))

    def length(self, p_xy: np.ndarray) -> float:
        """Route length [m] from ``p_xy`` to the goal (``inf`` when unreachable)."""
        return self.route(p_xy)[1]

    def path(self, p_xy: np.ndarray, length: float | None = None) -> np.ndarray:
        """The route ahead of ``p_xy``: polyline ``(K, 2)`` [m] starting at ``p_xy``, cut at
        ``length`` [m] along it (default: all the way to the goal)."""
        pts, _ = self.route(p_xy)
        if length is None:
            return pts
        return _cut(pts, float(length))

    def future(
        self,
        base_pose: np.ndarray,
        n_samples: int,
        dt_per_sample: float,
        speed: float,
        max_yaw_rate: float | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Desired future samples along the route, in the base frame.

        Sample ``i`` (1-based) lies ``speed * dt_per_sample * i`` [m] along the route (held at
        the goal), facing the route's direction there; with ``max_yaw_rate`` [rad/s] the
        facing turns from the current heading no faster than that (what a robot can do).

        Args:
            base_pose: ``(x, y, yaw)`` [m, m, rad] in the world.
            n_samples: Number of future samples.
            dt_per_sample: Time between samples [s].
            speed: Speed along the route [m/s].
            max_yaw_rate: Optional turn-rate limit of the facing [rad/s].

        Returns:
            Points ``(n, 2)`` [m] and unit facing directions ``(n, 2)``, both as
            ``(forward, left)`` in the base frame.
        """
        x, y, yaw = (float(v) for v in np.asarray(base_pose)[:3])
        pts, total = self.route(np.array([x, y]))
        if not math.isfinite(total):
            total = float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1)))
        if kernels.AVAILABLE:
            local, dirs = np.empty((n_samples, 2)), np.empty((n_samples, 2))
            kernels.future_samples(
                pts, total, np.array([x, y, yaw]), n_samples, float(dt_per_sample), float(speed),
                math.nan if max_yaw_rate is None else float(max_yaw_rate), local, dirs,
            )  # fmt: skip
            return local, dirs
        return self._future_numpy(pts, total, (x, y, yaw), n_samples, dt_per_sample, speed,
                                  max_yaw_rate)  # fmt: skip

    @staticmethod
    def _future_numpy(
        pts: np.ndarray,
        total: float,
        pose: tuple[float, float, float],
        n_samples: int,
        dt_per_sample: float,
        speed: float,
        max_yaw_rate: float | None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`future` in numpy (the reference of :func:`sim.legged.kernels.future_samples`)."""
        x, y, yaw = pose
        t = dt_per_sample * np.arange(1, n_samples + 1)
        s = np.minimum(speed * t, total)
        world, heading = _along(pts, s)
        if heading is None:
            heading = np.full(n_samples, yaw)
        if max_yaw_rate is not None:
            turn = wrap_angles(heading - yaw)
            heading = yaw + np.clip(turn, -max_yaw_rate * t, max_yaw_rate * t)
        c, sn = math.cos(yaw), math.sin(yaw)
        rel = world - np.array([x, y])
        local = np.stack([c * rel[:, 0] + sn * rel[:, 1], -sn * rel[:, 0] + c * rel[:, 1]], 1)
        rel_yaw = heading - yaw
        dirs = np.stack([np.cos(rel_yaw), np.sin(rel_yaw)], 1)
        return local, dirs

    def velocity_command(self, base_pose: np.ndarray) -> tuple[float, float]:
        """Forward speed [m/s] and turn rate [rad/s] that follow the route (pure pursuit).

        The robot steers at the route point ``lookahead_m`` ahead; forward speed falls
        linearly with the heading error (zero from ``turn_in_place_rad`` on) and within
        ``slow_radius_m`` of the goal; both are zero within ``stop_radius_m`` of it.
        """
        c = self.cfg
        x, y, yaw = (float(v) for v in np.asarray(base_pose)[:3])
        pts, total = self.route(np.array([x, y]))
        if not math.isfinite(total):
            total = float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1)))
        if total <= c.stop_radius_m:
            return 0.0, 0.0
        aim, _ = _along(pts, np.array([min(c.lookahead_m, total)]))
        d = aim[0] - np.array([x, y])
        err = math.remainder(math.atan2(d[1], d[0]) - yaw, 2 * math.pi)
        yaw_rate = float(np.clip(c.yaw_gain * err, -c.max_yaw_rate, c.max_yaw_rate))
        v = c.max_speed * max(0.0, 1.0 - abs(err) / c.turn_in_place_rad)
        if total < c.slow_radius_m:
            v = min(v, max(c.min_speed, c.max_speed * total / c.slow_radius_m))
        return float(v), yaw_rate


def _cut(pts: np.ndarray, length: float) -> np.ndarray:
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    if length >= cum[-1]:
        return pts
    k = int(np.searchsorted(cum, length, side="right"))  # pts[k-1] <= length < pts[k]
    end, _ = _along(pts, np.array([length]))
    return np.concatenate([pts[:k], end])


def _along(pts: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
    """Points ``(n, 2)`` at arc lengths ``s`` ``(n,)`` along polyline ``pts`` and the heading
    [rad] of the segment each lies on (None for a polyline of zero length)."""
    d = pts[1:] - pts[:-1]
    seg = np.sqrt(np.einsum("ij,ij->i", d, d))
    start = pts[:-1]
    keep = seg > 1e-12
    if not keep.all():
        if not keep.any():
            return np.repeat(pts[:1], len(s), axis=0), None
        start, d, seg = start[keep], d[keep], seg[keep]
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    k = np.minimum(np.maximum(np.searchsorted(cum, s, side="right") - 1, 0), len(seg) - 1)
    frac = np.minimum(np.maximum((s - cum[k]) / seg[k], 0.0), 1.0)
    dk = d[k]
    return start[k] + frac[:, None] * dk, np.arctan2(dk[:, 1], dk[:, 0])
