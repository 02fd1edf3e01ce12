"""A joint-space sampling planner (RRT-Connect with shortcut smoothing), the expert's last resort.

Collision checking is exact on the scene model: a configuration is free when no robot geom is
within ``margin`` of an obstacle and the robot touches neither the floor nor itself; an edge is
free when configurations along it every ``resolution`` [rad] are free. Randomness comes from a
passed-in generator, so plans are reproducible.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from sim.arm.features import arm_feature_spec, link_obstacle_features
from sim.arm.scenes import arm_joint_mask
from sim.env import GeomClasses, count_contacts


@dataclass(frozen=True)
class PlannerConfig:
    """Planner settings: step [rad], edge check resolution [rad], clearance margin [m]."""

    step: float = 0.25
    resolution: float = 0.05
    margin: float = 0.008
    max_iters: int = 1500
    shortcuts: int = 60
    goal_bias: float = 0.1


class JointPlanner:
    """Plans collision-free joint paths for the actuated hinge joints of a scene."""

    def __init__(self, model: mujoco.MjModel, config: PlannerConfig | None = None) -> None:
        self.model = model
        self.cfg = config or PlannerConfig()
        self.data = mujoco.MjData(model)
        self.classes = GeomClasses(model)
        self.spec = arm_feature_spec(model, distmax=self.cfg.margin * 2)
        jnt = model.actuator_trnid[:, 0]
        self.qpos_adr = model.jnt_qposadr[jnt]
        self.lo = model.jnt_range[jnt, 0]
        self.hi = model.jnt_range[jnt, 1]
        self.active = arm_joint_mask(model, self.spec.ee_site)
        self.checks = 0

    def free(self, q: np.ndarray) -> bool:
        """Whether configuration ``q`` (actuator order) keeps the margin and has no contacts."""
        self.checks += 1
        self.data.qpos[self.qpos_adr] = q
        mujoco.mj_forward(self.model, self.data)
        c = count_contacts(self.data, self.classes)
        if c.floor or c.self_ or c.obstacle:
            return False
        dist, _ = link_obstacle_features(self.model, self.data, self.spec)
        return bool(dist.min() > self.cfg.margin) if dist.size else True

    def sample(self, rng: np.random.Generator, rest: np.ndarray) -> np.ndarray:
        """A random configuration ``(n,)`` [rad]: the joints that move the end effector
        uniform over their ranges, the others (the gripper) as in ``rest``."""
        return np.asarray(np.where(self.active, rng.uniform(self.lo, self.hi), rest))

    def edge_free(self, a: np.ndarray, b: np.ndarray) -> bool:
        """Whether the straight joint-space segment ``a -> b`` is free."""
        n = max(1, int(np.ceil(np.max(np.abs(b - a)) / self.cfg.resolution)))
        return all(self.free(a + (b - a) * (i / n)) for i in range(1, n + 1))

    def _extend(
        self, nodes: list[np.ndarray], parents: list[int], target: np.ndarray
    ) -> tuple[int, bool]:
        """Grow ``nodes`` one step toward ``target``; returns (new index or -1, reached)."""
        arr = np.asarray(nodes)
        i = int(np.argmin(np.max(np.abs(arr - target), axis=1)))
        d = target - nodes[i]
        dist = float(np.max(np.abs(d)))
        reached = dist <= self.cfg.step
        new = target.copy() if reached else nodes[i] + d * (self.cfg.step / dist)
        if not self.edge_free(nodes[i], new):
            return -1, False
        nodes.append(new)
        parents.append(i)
        return len(nodes) - 1, reached

    @staticmethod
    def _path(nodes: list[np.ndarray], parents: list[int], i: int) -> list[np.ndarray]:
        out = []
        while i >= 0:
            out.append(nodes[i])
            i = parents[i]
        return out[::-1]

    def plan(
        self, q_start: np.ndarray, q_goal: np.ndarray, rng: np.random.Generator
    ) -> list[np.ndarray] | None:
        """A free path ``[q_start, ..., q_goal]`` or None (the ends must be free themselves)."""
        q_start = np.asarray(q_start, dtype=float)
        q_goal = np.asarray(q_goal, dtype=float)
        if not self.free(q_goal):
            return None
        if self.edge_free(q_start, q_goal):
            return [q_start, q_goal]
        trees = [([q_start], [-1]), ([q_goal], [-1])]
        for it in range(self.cfg.max_iters):
            a, b = trees[it % 2], trees[(it + 1) % 2]
            if rng.random() < self.cfg.goal_bias:
                sample = b[0][0].copy()
            else:
                sample = self.sample(rng, q_start)
            ia, _ = self._extend(a[0], a[1], sample)
            if ia < 0:
                continue
            # connect: grow the other tree toward the new node until blocked or joined
            while True:
                ib, reached = self._extend(b[0], b[1], a[0][ia])
                if ib < 0:
                    break
                if reached:
                    pa = self._path(a[0], a[1], ia)
                    pb = self._path(b[0], b[1], ib)
                    path = pa + pb[::-1][1:]
                    if it % 2 == 1:
                        path = path[::-1]
                    return self.shortcut(path, rng)
        return None

    def shortcut(self, path: list[np.ndarray], rng: np.random.Generator) -> list[np.ndarray]:
        """Randomised shortcutting: replace sub-paths by free straight segments."""
        path = list(path)
        for _ in range(self.cfg.shortcuts):
            if len(path) < 3:
                break
            i, j = sorted(rng.choice(len(path), size=2, replace=False))
            if j - i < 2:
                continue
            if self.edge_free(path[i], path[j]):
                path = path[: i + 1] + path[j:]
        return path
