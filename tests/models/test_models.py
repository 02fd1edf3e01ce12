"""Every shipped robot: compiles, names, servo-realistic actuation, stability, size."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from hardware.servo_map import SERVO_MODELS, load_servo_map
from models_xml import ROBOTS, servos_toml
from robopfnn.errors import ConfigError
from sim.robot import (
    COLLISION_GROUP,
    EE_SITE,
    FLOOR_GEOM,
    GOAL_SITE,
    HOME_KEY,
    OBSTACLE_CONAFFINITY,
    OBSTACLE_CONTYPE,
    OBSTACLE_GROUP,
    ROBOT_CONAFFINITY,
    ROBOT_CONTYPE,
    VISUAL_GROUP,
    actuated_joint_names,
    load_model,
    reset_home,
    robot_info,
    robot_spec,
    total_mass,
)

LEGGED = ("biped", "quadruped")
OBJ = mujoco.mjtObj


def _name(model: mujoco.MjModel, kind: mujoco.mjtObj, i: int) -> str:
    return mujoco.mj_id2name(model, kind, i) or ""


@pytest.fixture(scope="module", params=ROBOTS)
def robot(request: pytest.FixtureRequest) -> str:
    return str(request.param)


def test_compiles_bare_and_in_scene(robot: str) -> None:
    bare = load_model(robot, scene=False)
    scene = load_model(robot)
    assert bare.nu == scene.nu > 0
    assert scene.ngeom > bare.ngeom
    assert robot_spec(robot).compile().nu == scene.nu


def test_everything_referenced_is_named(robot: str) -> None:
    model = load_model(robot)
    for kind, count in (
        (OBJ.mjOBJ_BODY, model.nbody),
        (OBJ.mjOBJ_JOINT, model.njnt),
        (OBJ.mjOBJ_ACTUATOR, model.nu),
        (OBJ.mjOBJ_SITE, model.nsite),
    ):
        unnamed = [i for i in range(1 if kind == OBJ.mjOBJ_BODY else 0, count)
                   if not _name(model, kind, i)]
        assert not unnamed, f"{robot}: unnamed {kind.name} ids {unnamed}"
    unnamed_geoms = [i for i in range(model.ngeom)
                     if model.geom_group[i] != VISUAL_GROUP and not _name(model, OBJ.mjOBJ_GEOM, i)]
    assert not unnamed_geoms, f"{robot}: unnamed non-visual geoms {unnamed_geoms}"
    info = robot_info(robot)
    assert mujoco.mj_name2id(model, OBJ.mjOBJ_BODY, info.base_body) >= 0
    for geom in (*info.foot_geoms, FLOOR_GEOM):
        assert mujoco.mj_name2id(model, OBJ.mjOBJ_GEOM, geom) >= 0, geom
    assert mujoco.mj_name2id(model, OBJ.mjOBJ_SITE, GOAL_SITE) >= 0
    assert mujoco.mj_name2id(model, OBJ.mjOBJ_KEY, HOME_KEY) >= 0
    if robot == "arm":
        assert mujoco.mj_name2id(model, OBJ.mjOBJ_SITE, EE_SITE) >= 0
    # Actuators are named after the joints they drive.
    assert actuated_joint_names(model) == tuple(
        _name(model, OBJ.mjOBJ_ACTUATOR, i) for i in range(model.nu)
    )


def test_position_actuators_within_joint_ranges(robot: str) -> None:
    model = load_model(robot)
    for i in range(model.nu):
        name = _name(model, OBJ.mjOBJ_ACTUATOR, i)
        kp = model.actuator_gainprm[i, 0]
        # A <position> actuator: force = kp * (ctrl - q) - kv * qdot.
        assert model.actuator_gaintype[i] == mujoco.mjtGain.mjGAIN_FIXED, name
        assert model.actuator_biastype[i] == mujoco.mjtBias.mjBIAS_AFFINE, name
        assert model.actuator_biasprm[i, 1] == -kp, name
        assert model.actuator_ctrllimited[i] and model.actuator_forcelimited[i], name
        jid = model.actuator_trnid[i, 0]
        assert model.jnt_limited[jid], name
        lo, hi = model.jnt_range[jid]
        clo, chi = model.actuator_ctrlrange[i]
        assert lo <= clo < chi <= hi, f"{name}: ctrlrange {clo, chi} outside joint {lo, hi}"


def test_forcerange_is_stall_torque_of_mapped_servo(robot: str) -> None:
    model = load_model(robot)
    smap = load_servo_map(servos_toml(robot))
    for entry in smap.servos:
        aid = mujoco.mj_name2id(model, OBJ.mjOBJ_ACTUATOR, entry.joint)
        torque = SERVO_MODELS[entry.model].stall_torque_nm
        np.testing.assert_allclose(model.actuator_forcerange[aid], [-torque, torque],
                                   err_msg=f"{robot}.{entry.joint} ({entry.model})")


def test_servo_classes_consistent(robot: str) -> None:
    """Joints driven by one servo model share its parameters; kp scales with stall torque."""
    model = load_model(robot)
    smap = load_servo_map(servos_toml(robot))
    per_model: dict[str, set[tuple[float, ...]]] = {}
    for entry in smap.servos:
        jid = mujoco.mj_name2id(model, OBJ.mjOBJ_JOINT, entry.joint)
        aid = mujoco.mj_name2id(model, OBJ.mjOBJ_ACTUATOR, entry.joint)
        dof = model.jnt_dofadr[jid]
        kp = float(model.actuator_gainprm[aid, 0])
        params = (kp, float(model.dof_damping[dof]), float(model.dof_armature[dof]),
                  float(model.dof_frictionloss[dof]))
        per_model.setdefault(entry.model, set()).add(params)
        # Torque saturates at the same position error for every servo (OP3: 4.1 / 21.1 rad).
        assert SERVO_MODELS[entry.model].stall_torque_nm / kp == pytest.approx(4.1 / 21.1, rel=0.01)
        assert 0.0 < params[3] < SERVO_MODELS[entry.model].stall_torque_nm
    for name, variants in per_model.items():
        assert len(variants) == 1, f"{robot}: {name} joints differ: {variants}"


def test_servo_map_matches_actuators(robot: str) -> None:
    model = load_model(robot)
    smap = load_servo_map(servos_toml(robot))
    assert smap.robot == robot
    # Exactly one servo per actuated joint, in actuator order, and IDs unique.
    assert smap.joint_names == actuated_joint_names(model)
    assert len(set(smap.ids)) == len(smap.ids) == model.nu
    for entry in smap.servos:
        jid = mujoco.mj_name2id(model, OBJ.mjOBJ_JOINT, entry.joint)
        aid = mujoco.mj_name2id(model, OBJ.mjOBJ_ACTUATOR, entry.joint)
        lo, hi = model.jnt_range[jid]
        assert lo <= entry.min_rad < entry.max_rad <= hi, entry.joint
        # The bridge clamps where the simulator clamps.
        np.testing.assert_allclose([entry.min_rad, entry.max_rad], model.actuator_ctrlrange[aid],
                                   atol=1e-6, err_msg=entry.joint)


def test_contact_conventions(robot: str) -> None:
    model = load_model(robot)
    floor = mujoco.mj_name2id(model, OBJ.mjOBJ_GEOM, FLOOR_GEOM)
    assert (model.geom_contype[floor], model.geom_conaffinity[floor]) == (
        OBSTACLE_CONTYPE, OBSTACLE_CONAFFINITY)
    robot_geoms = [i for i in range(model.ngeom) if model.geom_bodyid[i] != 0]
    assert robot_geoms
    for i in robot_geoms:
        group = model.geom_group[i]
        assert group != OBSTACLE_GROUP
        bits = (model.geom_contype[i], model.geom_conaffinity[i])
        if group == VISUAL_GROUP:
            assert bits == (0, 0) and model.geom_rgba[i, 3] > 0
        else:
            assert group == COLLISION_GROUP and bits == (ROBOT_CONTYPE, ROBOT_CONAFFINITY)
    # Visual geoms are massless: deleting them all leaves the mass unchanged.
    spec = robot_spec(robot)
    visuals = [g for g in spec.geoms if g.group == VISUAL_GROUP]
    assert visuals
    for g in visuals:
        spec.delete(g)
    assert total_mass(spec.compile()) == pytest.approx(total_mass(model), abs=1e-12)


def test_obstacle_convention_collides_with_robot_only(robot: str) -> None:
    spec = robot_spec(robot)
    model0 = spec.compile()
    data0 = mujoco.MjData(model0)
    reset_home(model0, data0)
    base = robot_info(robot).base_body
    target = data0.body(base).xpos.copy()
    # A static box through the robot's base and into the floor.
    box = spec.worldbody.add_geom()
    box.name = "obstacle_0"
    box.type = mujoco.mjtGeom.mjGEOM_BOX
    box.size = [0.03, 0.03, 0.5]
    box.pos = [target[0], target[1], 0.0]
    box.group = OBSTACLE_GROUP
    box.contype = OBSTACLE_CONTYPE
    box.conaffinity = OBSTACLE_CONAFFINITY
    model = spec.compile()
    data = mujoco.MjData(model)
    reset_home(model, data)
    oid = mujoco.mj_name2id(model, OBJ.mjOBJ_GEOM, "obstacle_0")
    floor = mujoco.mj_name2id(model, OBJ.mjOBJ_GEOM, FLOOR_GEOM)
    partners = {int(c.geom2 if c.geom1 == oid else c.geom1)
                for c in data.contact[: data.ncon] if oid in (c.geom1, c.geom2)}
    if robot == "arm":
        # The arm's base is welded to the world: static-static pairs are never collided, so
        # test the moving links instead by checking the filter bits directly.
        link = mujoco.mj_name2id(model, OBJ.mjOBJ_GEOM, "upper_arm_servo")
        assert model.geom_contype[link] & model.geom_conaffinity[oid]
    else:
        assert partners, f"{robot}: obstacle through the base touches nothing"
    assert floor not in partners
    assert not (model.geom_contype[oid] & model.geom_conaffinity[floor]
                or model.geom_contype[floor] & model.geom_conaffinity[oid])


def test_no_self_contact_at_home(robot: str) -> None:
    model = load_model(robot)
    data = mujoco.MjData(model)
    reset_home(model, data)
    floor = mujoco.mj_name2id(model, OBJ.mjOBJ_GEOM, FLOOR_GEOM)
    selfc = [(_name(model, OBJ.mjOBJ_GEOM, c.geom1), _name(model, OBJ.mjOBJ_GEOM, c.geom2))
             for c in data.contact[: data.ncon] if floor not in (c.geom1, c.geom2)]
    assert not selfc, f"{robot}: self contacts at home: {selfc}"


def test_random_control_noise_is_stable(robot: str) -> None:
    model = load_model(robot)
    data = mujoco.MjData(model)
    reset_home(model, data)
    rng = np.random.default_rng(0)
    lo, hi = model.actuator_ctrlrange.T
    for _ in range(round(2.0 / model.opt.timestep)):
        data.ctrl[:] = rng.uniform(lo, hi)
        mujoco.mj_step(model, data)
    warnings = {mujoco.mjtWarning(i).name: int(w.number)
                for i, w in enumerate(data.warning) if w.number}
    assert not warnings, f"{robot}: MuJoCo warnings {warnings}"
    for field in ("qpos", "qvel", "qacc", "act", "ctrl"):
        assert np.all(np.isfinite(getattr(data, field))), field


@pytest.mark.parametrize("legged", LEGGED)
def test_legged_robot_holds_home(legged: str) -> None:
    model = load_model(legged)
    data = mujoco.MjData(model)
    reset_home(model, data)
    info = robot_info(legged)
    base = mujoco.mj_name2id(model, OBJ.mjOBJ_BODY, info.base_body)
    floor = mujoco.mj_name2id(model, OBJ.mjOBJ_GEOM, FLOOR_GEOM)
    feet = {mujoco.mj_name2id(model, OBJ.mjOBJ_GEOM, g) for g in info.foot_geoms}
    key = mujoco.mj_name2id(model, OBJ.mjOBJ_KEY, HOME_KEY)
    # Position control at the home pose: the keyframe's ctrl is the home joint angles.
    qadr = model.jnt_qposadr[model.actuator_trnid[:, 0]]
    np.testing.assert_allclose(data.ctrl, model.key_qpos[key, qadr])
    h0 = data.xpos[base, 2]
    heights = []
    touched: set[int] = set()
    for _ in range(round(5.0 / model.opt.timestep)):
        mujoco.mj_step(model, data)
        heights.append(data.xpos[base, 2])
        for c in data.contact[: data.ncon]:
            if floor in (c.geom1, c.geom2):
                touched.add(int(c.geom2 if c.geom1 == floor else c.geom1))
    drift = np.max(np.abs(np.array(heights) - h0)) / h0
    assert drift < 0.10, f"{legged}: base height drifted {100 * drift:.1f} %"
    foreign = sorted(_name(model, OBJ.mjOBJ_GEOM, g) for g in touched - feet)
    assert not foreign, f"{legged}: touched the floor with {foreign}"
    assert touched == feet, "every foot should carry load"
    # Upright: the base z axis stays within 10 degrees of vertical.
    assert data.xmat[base].reshape(3, 3)[2, 2] > math.cos(math.radians(10))


def _extent(model: mujoco.MjModel, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
    """World AABB (lo, hi) of all robot collision geoms."""
    los, his = [], []
    for i in range(model.ngeom):
        if model.geom_bodyid[i] == 0 or model.geom_group[i] != COLLISION_GROUP:
            continue
        rot = data.geom_xmat[i].reshape(3, 3)
        center = data.geom_xpos[i] + rot @ model.geom_aabb[i, :3]
        size = model.geom_size[i]
        if model.geom_type[i] == mujoco.mjtGeom.mjGEOM_SPHERE:
            half = np.full(3, size[0])
        elif model.geom_type[i] == mujoco.mjtGeom.mjGEOM_CAPSULE:
            half = np.abs(rot[:, 2]) * size[1] + size[0]
        else:  # boxes and cylinders: the rotated local AABB is exact or conservative
            half = np.abs(rot) @ model.geom_aabb[i, 3:]
        los.append(center - half)
        his.append(center + half)
    return np.min(los, axis=0), np.max(his, axis=0)


def test_mass_and_dimensions(robot: str) -> None:
    model = load_model(robot)
    data = mujoco.MjData(model)
    smap = load_servo_map(servos_toml(robot))
    servo_mass = sum(SERVO_MODELS[s.model].mass_kg for s in smap.servos)
    mass = total_mass(model)
    # Every servo is in the model, and frames/electronics are at most as heavy again.
    assert servo_mass <= mass <= 2.0 * servo_mass, (robot, mass, servo_mass)
    reset_home(model, data)
    lo, hi = _extent(model, data)
    if robot == "arm":
        data.qpos[:] = 0.0  # stretched straight up
        mujoco.mj_forward(model, data)
        shoulder = data.body("upper_arm").xpos
        reach = np.linalg.norm(data.site(EE_SITE).xpos - shoulder)
        assert 0.3 <= reach <= 0.5, reach
        assert data.site(EE_SITE).xpos[2] > shoulder[2]
    elif robot == "biped":
        assert lo[2] == pytest.approx(0.0, abs=2e-3)  # soles on the floor
        assert 0.40 <= hi[2] - lo[2] <= 0.50, hi[2] - lo[2]
    else:
        assert 0.30 <= hi[0] - lo[0] <= 0.40, hi[0] - lo[0]
        assert lo[2] == pytest.approx(0.0, abs=2e-3)


def test_arm_end_effector_between_jaws() -> None:
    model = load_model("arm")
    data = mujoco.MjData(model)
    reset_home(model, data)
    # Closed gripper: the site lies on the segment between the jaw centres (within 5 mm).
    gid = mujoco.mj_name2id(model, OBJ.mjOBJ_JOINT, "gripper")
    data.qpos[model.jnt_qposadr[gid]] = 0.0
    mujoco.mj_forward(model, data)
    ee = data.site(EE_SITE).xpos
    fixed, moving = data.geom("fixed_jaw").xpos, data.geom("moving_jaw").xpos
    mid = 0.5 * (fixed + moving)
    assert np.linalg.norm(ee - mid) < 0.005


def test_home_keyframe_inside_ranges(robot: str) -> None:
    model = load_model(robot)
    key = mujoco.mj_name2id(model, OBJ.mjOBJ_KEY, HOME_KEY)
    for i in range(model.nu):
        jid = model.actuator_trnid[i, 0]
        q = model.key_qpos[key, model.jnt_qposadr[jid]]
        lo, hi = model.actuator_ctrlrange[i]
        assert lo <= q <= hi, _name(model, OBJ.mjOBJ_ACTUATOR, i)
        assert model.key_ctrl[key, i] == q  # position control holds the keyframe pose


def test_simulation_is_deterministic(robot: str) -> None:
    model = load_model(robot)
    finals = []
    for _ in range(2):
        data = mujoco.MjData(model)
        reset_home(model, data)
        rng = np.random.default_rng(7)
        lo, hi = model.actuator_ctrlrange.T
        for _ in range(200):
            data.ctrl[:] = rng.uniform(lo, hi)
            mujoco.mj_step(model, data)
        finals.append(data.qpos.copy())
    np.testing.assert_array_equal(finals[0], finals[1])


def test_biped_balances_on_one_foot() -> None:
    """Feet and ankle servos suffice for single support: lean over the left foot, lift the right."""
    model = load_model("biped")
    data = mujoco.MjData(model)
    reset_home(model, data)
    names = [_name(model, OBJ.mjOBJ_ACTUATOR, i) for i in range(model.nu)]
    home = data.ctrl.copy()
    lean = home.copy()
    for side in ("left", "right"):
        lean[names.index(f"{side}_hip_roll")] = -0.16
        lean[names.index(f"{side}_ankle_roll")] = 0.16
    lift = lean.copy()
    lift[names.index("right_hip_pitch")] -= 0.4
    lift[names.index("right_knee")] += 0.8
    lift[names.index("right_ankle_pitch")] -= 0.4
    floor = mujoco.mj_name2id(model, OBJ.mjOBJ_GEOM, FLOOR_GEOM)
    right = mujoco.mj_name2id(model, OBJ.mjOBJ_GEOM, "right_foot")
    dt = model.opt.timestep
    for k in range(round(5.0 / dt)):
        t = k * dt
        a, b = min(1.0, t), min(1.0, max(0.0, t - 1.5))
        data.ctrl[:] = home + a * (lean - home) + b * (lift - lean)
        mujoco.mj_step(model, data)
    touching = {int(c.geom2 if c.geom1 == floor else c.geom1)
                for c in data.contact[: data.ncon] if floor in (c.geom1, c.geom2)}
    assert touching == {mujoco.mj_name2id(model, OBJ.mjOBJ_GEOM, "left_foot")}
    assert right not in touching
    assert data.body("torso").xmat.reshape(3, 3)[2, 2] > math.cos(math.radians(10))
    assert data.body("torso").xpos[2] > 0.9 * model.key_qpos[0, 2]


def test_unknown_robot_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match="unknown robot 'hexapod'; known robots: arm, biped"):
        load_model("hexapod")
    with pytest.raises(ConfigError, match="unknown robot"):
        robot_spec("hexapod")
