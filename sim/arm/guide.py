"""The guide: an obstacle-aware desired path for the end effector, from a navigation field.

The PFNN's future-trajectory input is the desired motion, the arm's counterpart of the
original's gamepad-driven trajectory. A straight line to the goal (``robopfnn.controller``'s
default) runs into any obstacle between start and goal, and a state-feedback policy cannot
know to go around it. The guide gives the desired path a route instead: once per scene it
computes, on a grid over the arm's workspace, the geodesic cost to the goal (Dijkstra over the
26-neighbour grid, :func:`scipy.sparse.csgraph.dijkstra`), where cells near obstacles or the
floor cost more and cells inside them are closed. The desired path from any point is its
chain in the shortest-path tree, pulled taut (straight wherever the way is clear), so it is a
pure function of (scene, end effector): the same query gives the same path in data
generation, in the expert and at run time, and it bends around obstacles before the arm
reaches them.

The grid lives in the robot base frame; cells out of the arm's reach (a sphere about the
shoulder) and a column around the arm's own base are closed.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from scipy.sparse import coo_matrix, csr_matrix
from scipy.sparse.csgraph import dijkstra

from robopfnn.controller import ArmFeatureConfig
from robopfnn.errors import ConfigError
from sim import robot as robotlib
from sim.env import GeomClasses


@dataclass(frozen=True)
class GuideConfig:
    """Navigation field settings.

    Attributes:
        cell_m: Grid spacing [m].
        half_width_m: The grid spans ``[-w, w]`` in x and y of the base frame [m].
        height_m: The grid spans ``[0, height]`` in z of the base frame [m].
        reach_m: Cells farther than this from the shoulder are closed [m].
        margin_m: Within this distance of an obstacle or the floor a cell costs more [m].
        closed_m: Cells closer than this to an obstacle are closed [m].
        penalty: Extra cost factor at the closed distance (quadratic in the intrusion).
        base_radius_m: Radius of the closed column around the arm's base axis [m].
        base_height_m: Height of that column above the base [m].
    """

    cell_m: float = 0.02
    half_width_m: float = 0.46
    height_m: float = 0.50
    reach_m: float = 0.40
    margin_m: float = 0.06
    closed_m: float = 0.01
    penalty: float = 20.0
    base_radius_m: float = 0.07
    base_height_m: float = 0.20

    def __post_init__(self) -> None:
        if self.cell_m <= 0:
            raise ConfigError(f"guide cell_m must be > 0, got {self.cell_m}")
        if self.margin_m < self.closed_m:
            raise ConfigError("guide margin_m must be >= closed_m")


def _geom_sdf(model: mujoco.MjModel, data: mujoco.MjData, g: int, p: np.ndarray) -> np.ndarray:
    """Signed distance [m] from world points ``p`` ``(N, 3)`` to geom ``g`` (negative inside).

    Exact for spheres, boxes, cylinders, capsules and planes; other shapes use their bounding
    sphere (conservative).
    """
    rot = data.geom_xmat[g].reshape(3, 3)
    local = (p - data.geom_xpos[g]) @ rot  # (N, 3) in the geom frame
    size = model.geom_size[g]
    t = model.geom_type[g]
    if t == mujoco.mjtGeom.mjGEOM_PLANE:
        return np.asarray(local[:, 2])
    if t == mujoco.mjtGeom.mjGEOM_SPHERE:
        return np.asarray(np.linalg.norm(local, axis=1) - size[0])
    if t == mujoco.mjtGeom.mjGEOM_BOX:
        q = np.abs(local) - size
        outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
        return np.asarray(outside + np.minimum(q.max(axis=1), 0.0))
    if t == mujoco.mjtGeom.mjGEOM_CYLINDER:
        radial = np.hypot(local[:, 0], local[:, 1]) - size[0]
        d = np.stack([radial, np.abs(local[:, 2]) - size[1]], 1)
        outside = np.linalg.norm(np.maximum(d, 0.0), axis=1)
        return np.asarray(outside + np.minimum(d.max(axis=1), 0.0))
    if t == mujoco.mjtGeom.mjGEOM_CAPSULE:
        z = np.clip(local[:, 2], -size[1], size[1])
        axis_pt = np.stack([np.zeros_like(z), np.zeros_like(z), z], 1)
        return np.asarray(np.linalg.norm(local - axis_pt, axis=1) - size[0])
    return np.asarray(np.linalg.norm(local, axis=1) - model.geom_rbound[g])


class GuideField:
    """Geodesic cost-to-goal field of one scene and the desired paths it gives.

    Args:
        model: The compiled scene (robot, obstacles, floor, goal site).
        goal: Goal in the world frame ``(3,)`` [m]; default: the scene's goal site.
        config: Grid and cost settings.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        goal: np.ndarray | None = None,
        config: GuideConfig | None = None,
    ) -> None:
        self.cfg = config or GuideConfig()
        data, shoulder = self._place(model, goal)
        pts = self._grid_points()
        clear, closed, intrusion, node_cost = self._node_costs(model, data, pts, shoulder)
        graph = self._graph(closed, node_cost)
        dist, pred = dijkstra(graph, directed=False, indices=len(pts), return_predecessors=True)
        self._store_field(dist, pred, closed, clear, intrusion)

    def _place(
        self, model: mujoco.MjModel, goal: np.ndarray | None
    ) -> tuple[mujoco.MjData, np.ndarray]:
        """Set the base frame (``base_pos`` [m], ``base_rot`` (3, 3)) of the arm at home and
        the ``goal`` in it [m] (default: the goal site); returns the home ``MjData`` and the
        shoulder in the base frame ``(3,)`` [m] (the second actuated joint's anchor)."""
        data = mujoco.MjData(model)
        home = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, robotlib.HOME_KEY)
        if home >= 0:
            data.qpos[:] = model.key_qpos[home]
        mujoco.mj_kinematics(model, data)
        ee = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, robotlib.EE_SITE)
        if ee < 0:
            raise ConfigError(f"guide needs the end-effector site {robotlib.EE_SITE!r}")
        base = int(model.body_rootid[model.site_bodyid[ee]])
        self.base_pos = data.xpos[base].copy()
        self.base_rot = data.xmat[base].reshape(3, 3).copy()
        if goal is None:
            gs = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, robotlib.GOAL_SITE)
            if gs < 0:
                raise ConfigError(f"guide needs a goal or the goal site {robotlib.GOAL_SITE!r}")
            goal = data.site_xpos[gs]
        self.goal = self._to_base(np.asarray(goal, dtype=float)[None])[0]
        # the shoulder: the second actuated joint's anchor (the first lift axis of a serial arm)
        jnts = model.actuator_trnid[:, 0]
        anchor = data.xanchor[jnts[min(1, len(jnts) - 1)]]
        return data, self._to_base(anchor[None])[0]

    def _grid_points(self) -> np.ndarray:
        """Set the grid's ``origin`` [m] and ``shape`` (cells per axis); returns its nodes in
        the base frame ``(N, 3)`` [m], in C order of ``shape``."""
        c = self.cfg
        n_xy = round(2 * c.half_width_m / c.cell_m) + 1
        n_z = round(c.height_m / c.cell_m) + 1
        self.origin = np.array([-c.half_width_m, -c.half_width_m, 0.0])
        self.shape = (n_xy, n_xy, n_z)
        ii, jj, kk = np.meshgrid(np.arange(n_xy), np.arange(n_xy), np.arange(n_z), indexing="ij")
        return np.asarray(self.origin + c.cell_m * np.stack([ii, jj, kk], -1).reshape(-1, 3))

    def _node_costs(
        self, model: mujoco.MjModel, data: mujoco.MjData, pts: np.ndarray, shoulder: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Per node of ``pts`` ``(N, 3)`` [m, base frame]: the clearance to obstacles and floor
        [m], whether it is closed (too near an obstacle, under the floor, out of reach of the
        ``shoulder`` ``(3,)`` [m] or at the base), the margin intrusion (0 outside every
        margin, 1 at the closed distance) and the travel cost [-], each ``(N,)``."""
        c = self.cfg
        world = self.base_pos + pts @ self.base_rot.T
        classes = GeomClasses(model)
        sdf = np.full(len(pts), np.inf)
        for g in classes.obstacle:
            sdf = np.minimum(sdf, _geom_sdf(model, data, int(g), world))
        floor = np.full(len(pts), np.inf)
        for g in classes.floor:
            floor = np.minimum(floor, _geom_sdf(model, data, int(g), world))
        clear = np.minimum(sdf, floor)
        closed = (sdf < c.closed_m) | (floor < 0.0)
        closed |= np.linalg.norm(pts - shoulder, axis=1) > c.reach_m
        closed |= (np.hypot(pts[:, 0], pts[:, 1]) < c.base_radius_m) & (pts[:, 2] < c.base_height_m)
        intrusion = np.clip((c.margin_m - clear) / max(c.margin_m - c.closed_m, 1e-9), 0.0, 1.0)
        node_cost = 1.0 + c.penalty * intrusion**2  # (N,)
        return clear, closed, intrusion, node_cost

    def _graph(self, closed: np.ndarray, node_cost: np.ndarray) -> csr_matrix:
        """Sparse ``(N + 1, N + 1)`` graph of the open nodes (``closed``: ``(N,)`` bool), each
        edge weighted by its length [m] times the mean ``node_cost`` ``(N,)`` of its ends, plus
        a virtual source (index N) at the exact goal, joined to the open corners of its cell."""
        c = self.cfg
        idx = np.arange(len(closed)).reshape(self.shape)
        rows: list[np.ndarray] = []
        cols: list[np.ndarray] = []
        wts: list[np.ndarray] = []
        for off in _half_offsets():
            a = idx[_slice(off, self.shape, 0)].ravel()
            b = idx[_slice(off, self.shape, 1)].ravel()
            ok = ~closed[a] & ~closed[b]
            a, b = a[ok], b[ok]
            length = c.cell_m * float(np.linalg.norm(off))
            rows.append(a)
            cols.append(b)
            wts.append(length * 0.5 * (node_cost[a] + node_cost[b]))
        src = len(closed)
        corners = self._cell_corners(self.goal)
        for n, d in [(n, d) for n, d in corners if not closed[n]]:
            rows.append(np.array([src]))
            cols.append(np.array([n]))
            wts.append(np.array([max(d, 1e-6) * node_cost[n]]))
        return coo_matrix(
            (np.concatenate(wts), (np.concatenate(rows), np.concatenate(cols))),
            shape=(src + 1, src + 1),
        ).tocsr()

    def _store_field(
        self,
        dist: np.ndarray,
        pred: np.ndarray,
        closed: np.ndarray,
        clear: np.ndarray,
        intrusion: np.ndarray,
    ) -> None:
        """Keep the field from the shortest paths out of the virtual source (``dist`` [m],
        ``pred``: ``(N + 1,)``, source last): closed and cut-off cells are raised above every
        open one by their depth inside the margin (``clear``: ``(N,)`` [m])."""
        c = self.cfg
        src = len(closed)
        dist, pred = dist[:src], pred[:src]
        pred[pred == src] = -1  # the goal's corners lead straight to the goal
        finite = np.isfinite(dist) & ~closed
        if not finite.any():
            raise ConfigError(
                "guide: the goal is enclosed (inside an obstacle's closed zone or cut off); "
                "no open cell reaches it"
            )
        # closed and cut-off cells rise above everything open, so the interpolated value
        # (:meth:`value`) keeps falling along any route out of them
        top = float(dist[finite].max())
        dist[~finite] = top + c.cell_m + np.maximum(c.margin_m - clear[~finite], 0.0)
        self.field = dist.reshape(self.shape)
        self._open_flat = finite  # (N,) open and connected to the goal
        self._intrusion = intrusion  # (N,) 0 outside every margin, 1 at the closed distance
        self._pred = np.where(finite, pred, -1)

    def _to_base(self, p: np.ndarray) -> np.ndarray:
        return np.asarray((p - self.base_pos) @ self.base_rot)

    def world_route(self, p_world: np.ndarray) -> np.ndarray:
        """:meth:`path` from a world-frame point, in the world frame ``(K, 3)`` [m]."""
        route = self.path(self._to_base(np.asarray(p_world, dtype=float)[None])[0])
        return np.asarray(self.base_pos + route @ self.base_rot.T)

    def _cell_corners(self, p: np.ndarray) -> list[tuple[int, float]]:
        c = self.cfg.cell_m
        g = np.clip((p - self.origin) / c, 0, np.array(self.shape) - 1.000001)
        i0 = np.floor(g).astype(int)
        out = []
        for di in (0, 1):
            for dj in (0, 1):
                for dk in (0, 1):
                    n = i0 + np.array([di, dj, dk])
                    flat = int(np.ravel_multi_index(tuple(n), self.shape))
                    out.append((flat, float(np.linalg.norm(self.origin + c * n - p))))
        return out

    def value(self, p: np.ndarray) -> float:
        """Field value (weighted path length to the goal [m]) at base-frame point ``p``,
        trilinearly interpolated; points outside the grid are clamped onto it."""
        c = self.cfg.cell_m
        g = np.clip((p - self.origin) / c, 0.0, np.array(self.shape) - 1.000001)
        i0 = np.floor(g).astype(int)
        f = g - i0
        i, j, k = i0
        v = self.field[i : i + 2, j : j + 2, k : k + 2]  # (2, 2, 2)
        wx, wy, wz = (np.array([1 - f[a], f[a]]) for a in range(3))
        return float(np.einsum("i,j,k,ijk->", wx, wy, wz, v))

    def _entry_node(self, p: np.ndarray) -> int | None:
        """The open node from which ``p`` joins the field's tree: the corner of ``p``'s cell
        (or, deep in a closed region, a node of the 5x5x5 block around it) minimising
        distance plus cost-to-go; None if there is none."""
        c = self.cfg.cell_m
        g = np.clip((p - self.origin) / c, 0.0, np.array(self.shape) - 1.000001)
        i0 = np.floor(g).astype(int)
        for lo, hi in ((0, 2), (-2, 4)):
            rng = [np.arange(max(0, i0[a] + lo), min(self.shape[a], i0[a] + hi)) for a in range(3)]
            ii, jj, kk = np.meshgrid(*rng, indexing="ij")
            flat = np.ravel_multi_index((ii.ravel(), jj.ravel(), kk.ravel()), self.shape)
            ok = self._open_flat[flat]
            if ok.any():
                flat = flat[ok]
                pos = self.origin + c * np.stack(np.unravel_index(flat, self.shape), 1)
                score = np.linalg.norm(pos - p, axis=1) + self.field.ravel()[flat]
                return int(flat[np.argmin(score)])
        return None

    def _visible(self, a: np.ndarray, ends: np.ndarray, limit: float) -> np.ndarray:
        """Which segments ``a -> ends[j]`` stay open with intrusion at most ``limit``, ``(J,)``."""
        c = self.cfg.cell_m
        seg = ends - a  # (J, 3)
        n = np.maximum(2, np.ceil(np.linalg.norm(seg, axis=1).max() / (0.5 * c)).astype(int) + 1)
        t = np.linspace(0.0, 1.0, n)
        pts = a + t[None, :, None] * seg[:, None, :]  # (J, n, 3)
        idx = np.rint((pts - self.origin) / c).astype(int)
        inside = np.all((idx >= 0) & (idx < np.array(self.shape)), axis=2)
        idx = np.clip(idx, 0, np.array(self.shape) - 1)
        flat = np.ravel_multi_index((idx[..., 0], idx[..., 1], idx[..., 2]), self.shape)
        ok = self._open_flat[flat] & (self._intrusion[flat] <= limit) & inside
        return np.asarray(ok.all(axis=1))

    def path(self, p: np.ndarray, length: float = np.inf) -> np.ndarray:
        """The route ``(K, 3)`` from base-frame point ``p`` to the goal, base frame [m].

        The chain of the field's shortest-path tree from ``p``'s entry node, pulled taut:
        from each corner the route runs straight to the farthest chain node it can see
        without crossing a closed cell or going deeper into an obstacle's margin than its
        ends. ``length``: the route may stop once it is this long (it always ends on a chain
        node or the goal). Straight to the goal when ``p`` has no entry node.
        """
        p = np.asarray(p, dtype=float)
        node = self._entry_node(p)
        if node is None:
            return np.array([p, self.goal])
        chain = [node]
        while self._pred[chain[-1]] >= 0 and len(chain) < self._pred.size:
            chain.append(int(self._pred[chain[-1]]))
        pos = self.origin + self.cfg.cell_m * np.stack(np.unravel_index(chain, self.shape), 1)
        nodes = np.vstack([pos, self.goal[None]])  # the chain ends at the goal
        limit_slack = 0.05
        out = [p]
        here = p
        here_intr = self._intrusion_at(p)
        j = 0
        travelled = 0.0
        while j < len(nodes):
            ends = nodes[j:]
            limit = max(here_intr, float(self._intrusion[chain[j]]) if j < len(chain) else 0.0)
            vis = self._visible(here, ends, limit + limit_slack)
            far = int(np.flatnonzero(vis)[-1]) if vis.any() else 0
            here = ends[far]
            travelled += float(np.linalg.norm(here - out[-1]))
            out.append(here)
            j += far + 1
            here_intr = float(self._intrusion[chain[j - 1]]) if j - 1 < len(chain) else 0.0
            if travelled >= length:
                break
        return np.array(out)

    def _intrusion_at(self, p: np.ndarray) -> float:
        idx = np.clip(
            np.rint((p - self.origin) / self.cfg.cell_m).astype(int), 0, np.array(self.shape) - 1
        )
        return float(self._intrusion[np.ravel_multi_index(tuple(idx), self.shape)])

    def future(
        self, ee_pos: np.ndarray, goal_offset: np.ndarray, dt: float, cfg: ArmFeatureConfig
    ) -> np.ndarray:
        """Desired future end-effector points relative to ``ee_pos``, ``(n_samples, 3)`` [m].

        Points along :meth:`path` at ``cfg.nominal_speed``, never beyond the goal; the
        signature of :data:`robopfnn.controller.FutureFn`. ``goal_offset`` is not needed (the
        field knows its goal) but is part of that signature.
        """
        t = dt * cfg.stride * np.arange(1, cfg.n_samples + 1)
        want = cfg.nominal_speed * t  # (n,) arc lengths
        poly = self.path(np.asarray(ee_pos, dtype=float), float(want[-1]))
        seg = np.linalg.norm(np.diff(poly, axis=0), axis=1)
        s = np.concatenate([[0.0], np.cumsum(seg)])
        s_cap = np.minimum(want, s[-1])
        out = np.stack([np.interp(s_cap, s, poly[:, a]) for a in range(3)], 1)
        return np.asarray(out - ee_pos)


def _half_offsets() -> list[np.ndarray]:
    """The 13 neighbour offsets of a 26-neighbourhood with a positive first non-zero entry."""
    out = []
    for di in (-1, 0, 1):
        for dj in (-1, 0, 1):
            for dk in (-1, 0, 1):
                off = np.array([di, dj, dk])
                nz = off[off != 0]
                if nz.size and nz[0] > 0:
                    out.append(off)
    return out


def _slice(off: np.ndarray, shape: tuple[int, int, int], side: int) -> tuple[slice, ...]:
    """Index slices pairing each cell (side 0) with its neighbour at ``off`` (side 1)."""
    sl = []
    for o, n in zip(off, shape, strict=True):
        if o == 0:
            sl.append(slice(0, n))
        elif (o > 0) == (side == 0):
            sl.append(slice(0, n - abs(o)))
        else:
            sl.append(slice(abs(o), n))
    return tuple(sl)
