"""What the contact setting does to a standing robot's feet below their friction limit.

A robot standing at ``home`` under position control, pushed sideways at its base by 30 % of
the friction limit (mu m g): a foot in static friction should not slide. MuJoCo's default
pyramidal cones at impratio 1 (the models' setting, ``models_xml/*/README.md`` says why) let
its contacts creep (about 0.65 cm/s here); elliptic cones at impratio 10 hold them (about
0.03 cm/s). The measurement behind the choice, ``bench/bench_foot_creep.py``, rests on this.
"""

from __future__ import annotations

import mujoco
import numpy as np

from sim.robot import load_model, robot_info


def _pushed_slip(robot: str, fraction: float, elliptic: bool) -> tuple[float, float]:
    """Mean slip speed [m/s] of the feet's contacts over the second second of the push, and
    the base's travel [m] over the push's 2 s; ``elliptic``: elliptic cones at impratio 10,
    else MuJoCo's default pyramidal cones at impratio 1."""
    model = load_model(robot)
    if elliptic:
        model.opt.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
        model.opt.impratio = 10.0
    else:
        model.opt.cone = mujoco.mjtCone.mjCONE_PYRAMIDAL
        model.opt.impratio = 1.0
    data = mujoco.MjData(model)
    key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "home")
    mujoco.mj_resetDataKeyframe(model, data, key)
    base = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, robot_info(robot).base_body)
    feet = {mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, g)
            for g in robot_info(robot).foot_geoms}  # fmt: skip
    mu = max(float(model.geom_friction[g, 0]) for g in feet)
    steps = round(1.0 / model.opt.timestep)
    mujoco.mj_step(model, data, steps)
    x0 = data.xpos[base][:2].copy()
    data.xfrc_applied[base, 1] = fraction * mu * mujoco.mj_getTotalmass(model) * 9.81
    slip, vel = [], np.zeros(6)
    for k in range(2 * steps):
        mujoco.mj_step(model, data)
        if k < steps:
            continue
        for c in data.contact[: data.ncon]:
            g = int(c.geom1) if int(c.geom1) in feet else int(c.geom2)
            if g not in feet or c.dist > 0:
                continue
            mujoco.mj_objectVelocity(model, data, mujoco.mjtObj.mjOBJ_GEOM, g, vel, 0)
            v = vel[3:] + np.cross(vel[:3], np.asarray(c.pos) - data.geom_xpos[g])
            slip.append(float(np.hypot(v[0], v[1])))
    return float(np.mean(slip)), float(np.hypot(*(data.xpos[base][:2] - x0)))


def test_elliptic_cones_hold_a_pushed_quadruped_where_the_default_creeps() -> None:
    slip, travel = _pushed_slip("quadruped", 0.3, elliptic=True)
    assert slip < 0.002  # [m/s]
    assert travel < 0.005  # [m]: the legs' give, not sliding
    slip, travel = _pushed_slip("quadruped", 0.3, elliptic=False)
    assert slip > 0.004 and travel > 0.01


def test_the_legged_models_keep_mujocos_default_contacts() -> None:
    for robot in ("quadruped", "biped"):
        model = load_model(robot)
        assert model.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL and model.opt.impratio == 1
