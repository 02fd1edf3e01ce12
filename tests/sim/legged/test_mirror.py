"""Left-right mirroring of legged rows, checked against the mirrored scene itself: the input
the features compute for a mirrored robot among mirrored obstacles is the mirror of the
original's."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

from robopfnn.errors import ConfigError
from sim.legged.gait import trot, walk
from sim.legged.mirror import Mirror, joint_mirror, phase_shift
from sim.legged.scenes import LeggedScene, compile_legged_scene
from sim.legged.task import LeggedWalkTask
from sim.scene import Obstacle

TASK = LeggedWalkTask("quadruped")
FEET = ("fl_foot", "fr_foot", "hl_foot", "hr_foot")


def _mirror_scene(scene: LeggedScene) -> LeggedScene:
    """The scene reflected through the world's x-z plane (start at the origin, facing +x)."""
    obs = tuple(
        Obstacle(o.kind, (o.pos[0], -o.pos[1], o.pos[2]), o.size, -o.yaw) for o in scene.obstacles
    )
    g = scene.goal
    return dataclasses.replace(scene, obstacles=obs, goal=(g[0], -g[1], g[2]))


def test_joint_map_pairs_legs_and_flips_abduction_only() -> None:
    model = compile_legged_scene(TASK.scene(0))
    perm, sign = joint_mirror(model)
    names = [model.joint(int(j)).name for j in model.actuator_trnid[:, 0]]
    for i, n in enumerate(names):
        other = names[perm[i]]
        assert other[:2] != n[:2] and other[3:] == n[3:]
        assert sign[i] == (-1.0 if n.endswith("abduction") else 1.0)
    assert phase_shift(trot(), np.array([1, 0, 3, 2])) == pytest.approx(np.pi)
    # the lateral-sequence walk (fl, hr, fr, hl) mirrors by half a cycle too
    assert phase_shift(walk(), np.array([1, 0, 3, 2])) == pytest.approx(np.pi)
    spec = dataclasses.replace(walk(), offsets=(0.0, 0.25, 0.5, 0.75))  # not symmetric
    with pytest.raises(ConfigError, match="no mirror image"):
        phase_shift(spec, np.array([1, 0, 3, 2]))


def test_mirrored_scene_gives_the_mirrored_input() -> None:
    base = TASK.scene(7)
    scene = dataclasses.replace(base, start=(0.0, 0.0, 0.0))
    mirrored = _mirror_scene(scene)
    xs = []
    for sc, flip in ((scene, False), (mirrored, True)):
        stage = TASK.stage(sc)
        m = stage.model
        d = mujoco.MjData(m)
        mujoco.mj_resetDataKeyframe(m, d, 0)
        adr = m.jnt_qposadr[m.body_jntadr[stage.spec.base_body]]
        dof = m.jnt_dofadr[m.body_jntadr[stage.spec.base_body]]
        perm, sign = joint_mirror(m)
        act = m.actuator_trnid[:, 0]
        q = np.random.default_rng(1).normal(0, 0.1, len(act)) + d.qpos[m.jnt_qposadr[act]]
        dq = np.random.default_rng(2).normal(0, 0.5, len(act))
        roll, pitch, yaw = 0.1, 0.05, 0.3
        lin, ang = np.array([0.1, 0.05, 0.0]), np.array([0.2, -0.1, 0.4])
        if flip:
            q, dq = sign * q[perm], sign * dq[perm]
            roll, yaw = -roll, -yaw
            lin, ang = lin * [1, -1, 1], ang * [-1, 1, -1]
        quat = np.zeros(4)
        mujoco.mju_euler2Quat(quat, [roll, pitch, yaw], "xyz")
        d.qpos[adr + 3 : adr + 7] = quat
        d.qpos[m.jnt_qposadr[act]] = q
        d.qvel[m.jnt_dofadr[act]] = dq
        d.qvel[dof : dof + 3] = lin
        d.qvel[dof + 3 : dof + 6] = ang
        lead = 0.02 * np.arange(len(act), dtype=float)  # servo targets ahead of the joints
        d.ctrl[:] = q + (sign * lead[perm] if flip else lead)
        mujoco.mj_forward(m, d)
        stage.begin(TASK.rollout_config().settings())
        xs.append(stage.observe(d).x)
    lay_in, lay_out = TASK.layouts(None)
    mir = Mirror(TASK.stage(scene).model, FEET, TASK.features, trot(), lay_in, lay_out)
    got = mir.inputs(xs[0][None])[0]
    np.testing.assert_allclose(got, xs[1], atol=1e-6)


def test_mirroring_twice_is_the_identity() -> None:
    lay_in, lay_out = TASK.layouts(None)
    model = compile_legged_scene(TASK.scene(0))
    mir = Mirror(model, FEET, TASK.features, trot(), lay_in, lay_out)
    rng = np.random.default_rng(3)
    X, Y = rng.normal(size=(5, lay_in.size)), rng.normal(size=(5, lay_out.size))
    P = rng.uniform(0, 2 * np.pi, 5)
    X2, Y2, P2 = mir.rows(*mir.rows(X, Y, P))
    np.testing.assert_allclose(X2, X)
    np.testing.assert_allclose(Y2, Y)
    np.testing.assert_allclose(P2, P)


def test_mirror_keeps_the_style_and_shifts_each_row_by_its_gait() -> None:
    cfg = dataclasses.replace(TASK.features, n_styles=3)
    lay_in, lay_out = TASK.layouts(cfg)
    rng = np.random.default_rng(4)
    X, Y = rng.normal(size=(6, lay_in.size)), rng.normal(size=(6, lay_out.size))
    style = np.array([0, 1, 2, 2, 1, 0])
    w = np.zeros((6, cfg.n_samples, 3))
    w[np.arange(6), :, style] = 1.0
    X[:, lay_in.slice("traj_style")] = w.reshape(6, -1)
    P = rng.uniform(0, 2 * np.pi, 6)
    # a bound (front pair, then hind pair) as a third style: its mirror image needs no shift
    odd = dataclasses.replace(trot(), name="bound", offsets=(0.0, 0.0, 0.5, 0.5))
    assert phase_shift(odd, np.array([1, 0, 3, 2])) == pytest.approx(0.0)
    model = compile_legged_scene(TASK.scene(0))
    mir = Mirror(model, FEET, cfg, trot(), lay_in, lay_out, style_gaits=[trot(), walk(), odd])
    Xm, _, Pm = mir.rows(X, Y, P)
    sty = lay_in.slice("traj_style")
    np.testing.assert_array_equal(Xm[:, sty], X[:, sty])
    shift = np.array([np.pi, np.pi, 0.0])[style]
    np.testing.assert_allclose(Pm, (P + shift) % (2 * np.pi))
    with pytest.raises(ConfigError, match="2 style gaits for a style input of 3"):
        Mirror(model, FEET, cfg, trot(), lay_in, lay_out, style_gaits=[trot(), walk()])


def test_task_mirrors_styled_rows_with_their_styles() -> None:
    cfg = dataclasses.replace(TASK.features, n_styles=3)
    lay_in, lay_out = TASK.layouts(cfg)
    X = np.zeros((2, lay_in.size), np.float32)
    X[:, lay_in.slice("traj_style")] = np.tile([0.0, 0.0, 1.0], cfg.n_samples)
    Y, P = np.zeros((2, lay_out.size), np.float32), np.zeros(2, np.float32)
    Xm, _, Pm = TASK.mirror_rows(X, Y, P, cfg)
    sty = lay_in.slice("traj_style")
    np.testing.assert_array_equal(Xm[:, sty], X[:, sty])
    np.testing.assert_allclose(Pm, np.pi, rtol=1e-6)  # the walk mirrors by half a cycle
