"""Servo rig commands: ``scan``, ``calibrate``, ``mock-rig`` and ``deploy``.

- ``robopfnn scan --port P [--baud B] [--robot R] [--reboot ID ...] [--find-baud]``: broadcast
  ping; lists ID, model and firmware of every servo; with ``--robot`` checks them against
  servos.toml; ``--find-baud`` tries every baud rate.
- ``robopfnn calibrate --robot R --port P [--pose FILE] [--out FILE] [--yes]``: torque off,
  the user puts the robot in the pose (all zeros, or the angles in a JSON/TOML pose file),
  the present positions become the zero offsets, written to the user's own servo map
  (``$XDG_CONFIG_HOME/robopfnn/<robot>/servos.toml``) unless ``--out`` says otherwise; the
  maps shipped with the package are read-only defaults. ``scan``, ``mock-rig`` and
  ``deploy`` take ``--servo-map PATH``; without it they use the user's map if there is one,
  else the shipped one.
- ``robopfnn mock-rig --robot R [--baud B] [--fault SPEC ...] [--wire-time] [--physics
  [--scene-seed S | --goal X,Y,Z [--obstacles N] [--seed S]]]``: virtual servos behind a pty;
  prints the port path alone on the first stdout line; serves until SIGINT/SIGTERM. With
  ``--physics`` the servos move a MuJoCo simulation of the robot in the scene those flags
  name (the scene ``rollout`` and ``deploy`` build from them; none: the robot alone), paced
  in real time (:mod:`sim.physics_rig`).
- ``robopfnn deploy --robot R (--port P | --dry-run) (--goal X,Y,Z [--obstacles N] [--seed S]
  | --scene-seed S [--model M] | --trajectory FILE)``: streams the targets (PFNN controller
  fed with the measured servo state, or a trajectory) to the rig; writes the per-tick CSV log,
  a PNG plot of it and a JSON summary. With a goal the summary (and the printed line) says
  whether it was reached, the final error and the obstacle contacts, judged from the measured
  joints by the task's judge on a kinematic copy of the scene. ``--dry-run`` streams into an
  in-process mock rig. Exit code 0 when the goal was reached without touching an obstacle (or
  the trajectory / ``--max-seconds`` ran out), 1 on any other stop.

Every number is a declared parameter (:func:`robopfnn.params.param`) with its range; output
paths are checked while parsing. Heavy imports (dynamixel-sdk, mujoco, matplotlib, the sim
package) happen inside handlers.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import signal
import sys
import tomllib
from dataclasses import dataclass
from pathlib import Path
from types import FrameType
from typing import TYPE_CHECKING, Any

from robopfnn.cli._commands import COMMANDS_HELP
from robopfnn.cli._paths import chosen_model, in_file, model_file, out_file
from robopfnn.errors import ConfigError, HardwareError
from robopfnn.params import add_flags, bounded, check_fields, from_args, param

if TYPE_CHECKING:

    from hardware.servo_map import ServoMap
    from sim.scene import Scene

log = logging.getLogger(__name__)

MAX_SEED = 2**32 - 1
MAX_OBSTACLES = 12
"""What :func:`sim.arm.goals.scene_for_goal` takes."""


@dataclass(frozen=True)
class PortFlags:
    """How to reach the servos.

    Attributes:
        baud: Baud rate [bit/s]; None: the servo map's (1 Mbit/s without a map).
        latency_ms: USB latency allowance per direction [ms]; None: the adapter's.
    """

    baud: int | None = param(None, "baud rate [bit/s] (default: the robot's, else 1000000)",
                             ge=9600, le=4_500_000)
    latency_ms: float | None = param(
        None, "USB latency allowance per direction [ms] (default: the adapter's latency timer "
        "from sysfs)", ge=0, le=1000)

    def __post_init__(self) -> None:
        check_fields(self, "port")


@dataclass(frozen=True)
class SceneFlags:
    """Which scene a physics rig simulates and a deploy judges (as ``rollout`` builds it).

    Attributes:
        scene_seed: The task's scene of this seed (``rollout --seed S`` alone).
        obstacles: With a goal: number of random obstacles.
        seed: With a goal: seed of the random obstacles.
    """

    scene_seed: int | None = param(
        None, "the task's scene of this seed, goal and obstacles included (the scene "
        "'rollout --seed S' runs; held-out scenes are >= 1000000)", ge=0, le=MAX_SEED)
    obstacles: int = param(0, "with --goal: number of random obstacles", ge=0,
                           le=MAX_OBSTACLES)
    seed: int = param(0, "with --goal: seed of the random obstacles (mock-rig: also of its "
                      "random faults)", ge=0, le=MAX_SEED)

    def __post_init__(self) -> None:
        check_fields(self, "scene")


@dataclass(frozen=True)
class DeployFlags:
    """Streaming settings of ``deploy``.

    Attributes:
        rate: Control rate [Hz]; None: the model's (100 Hz for a trajectory).
        max_step: Largest change of a joint command per tick [rad]; None: 0.05 rad, or for a
            legged robot its slowest servo's no-load speed over one tick (a gait's joints move
            near it: at 0.05 rad the quadruped followed commands 2.5x worse).
        max_seconds: Time limit [s].
    """

    rate: float | None = param(
        None, "control rate [Hz] (default: the PFNN model's control rate with --goal or "
        "--scene-seed, 100 Hz with --trajectory)", gt=0, le=1000)
    max_step: float | None = param(
        None, "max change of a joint command per tick [rad] (default: 0.05; a legged robot: "
        "its slowest servo's no-load speed over one tick, e.g. 0.12 for the quadruped at 50 Hz)",
        gt=0, le=3.2)
    max_seconds: float = param(60.0, "stop after this long [s]", gt=0, le=86_400)

    def __post_init__(self) -> None:
        check_fields(self, "deploy")


def _servo_id(text: str) -> int:
    """argparse type of a Dynamixel ID (0..252)."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"takes a whole number, got {text!r}") from None
    if not 0 <= v <= 252:
        raise argparse.ArgumentTypeError(f"must be in [0, 252], got {text}")
    return v


if TYPE_CHECKING:
    Subparsers = argparse._SubParsersAction[argparse.ArgumentParser]


def register(sub: Subparsers) -> None:
    """Add ``scan``, ``calibrate``, ``mock-rig`` and ``deploy``."""
    _register_scan(sub)
    _register_calibrate(sub)
    _register_mock_rig(sub)
    _register_deploy(sub)


def _register_scan(sub: Subparsers) -> None:
    p = sub.add_parser("scan", help="list the Dynamixel servos on a port (broadcast ping)")
    p.add_argument("--port", required=True, help="serial device or pyserial URL")
    add_flags(p, PortFlags)
    p.add_argument("--robot", default=None, help="check the servos against this robot's map")
    p.add_argument("--servo-map", type=in_file(), default=None, metavar="PATH",
                   help=_SERVO_MAP_HELP)
    p.add_argument("--reboot", type=_servo_id, nargs="*", default=(), metavar="ID",
                   help="reboot these IDs first (clears a hardware-error shutdown); IDs 0..252")
    p.add_argument("--find-baud", action="store_true",
                   help="try every supported baud rate and report where servos answer")
    p.set_defaults(func=_cmd_scan)


def _register_calibrate(sub: Subparsers) -> None:
    p = sub.add_parser(
        "calibrate", help="record servo zero offsets into your own servos.toml",
        description="Torque off, you put the robot in the calibration pose, the present "
                    "positions become the zero offsets. The result goes to --out, by default "
                    "to your calibration file $XDG_CONFIG_HOME/robopfnn/<robot>/servos.toml "
                    "(~/.config/robopfnn/<robot>/servos.toml if XDG_CONFIG_HOME is unset), "
                    "which scan, mock-rig and deploy then use; the maps shipped with robopfnn "
                    "are read-only defaults.")
    p.add_argument("--robot", required=True)
    p.add_argument("--servo-map", type=in_file(), default=None, metavar="PATH",
                   help="servos.toml to start from (default: your calibration if it exists, "
                        "else the shipped map)")
    p.add_argument("--port", required=True)
    add_flags(p, PortFlags)
    p.add_argument("--pose", type=in_file(), default=None,
                   help="JSON/TOML {joint: angle_rad} of the calibration pose (default all 0)")
    p.add_argument("--out", type=out_file(".toml"), default=None,
                   help="servos.toml to write (default: $XDG_CONFIG_HOME/robopfnn/<robot>/"
                        "servos.toml, ~/.config/... if unset; never the shipped map)")
    p.add_argument("--yes", action="store_true", help="do not wait for Enter")
    p.set_defaults(func=_cmd_calibrate)


def _register_mock_rig(sub: Subparsers) -> None:
    p = sub.add_parser(
        "mock-rig", help="serve virtual servos on a pty (prints its path)",
        description="Virtual Dynamixel X servos behind a pseudo-terminal; the first stdout "
                    "line is its path. --physics: the servos move a MuJoCo simulation of the "
                    "robot (and of the scene that --scene-seed, or --goal with --obstacles and "
                    "--seed, name: the scene rollout and deploy build from the same flags), "
                    "paced in real time; Position P Gain, Profile Velocity / Velocity Limit, "
                    "Current Limit and Torque Enable (off: limp) act on it.")
    p.add_argument("--robot", required=True)
    p.add_argument("--servo-map", type=in_file(), default=None, metavar="PATH",
                   help=_SERVO_MAP_HELP)
    add_flags(p, PortFlags, skip=("latency_ms",))
    p.add_argument("--fault", action="append", default=[], metavar="SPEC",
                   help="inject KIND[:ID][@AFTER_PACKETS][=VALUE]; KIND: silent, crc, delay "
                        "(ms), alert (bits), temp (degC), voltage (V), disconnect")
    p.add_argument("--wire-time", action="store_true",
                   help="emulate transmission time at the baud rate")
    p.add_argument("--physics", action="store_true",
                   help="present values from a MuJoCo simulation of the robot in its scene")
    p.add_argument("--goal", default=None,
                   help="with --physics: goal of the scene, as deploy --goal")
    p.add_argument("--imu-id", type=_servo_id, default=None, metavar="ID",
                   help="a floating-base robot's IMU: a virtual OpenCR board at this ID "
                        "(default 200, as on the ROBOTIS OP3), fed by the simulated trunk "
                        "with --physics, level at rest without")
    p.add_argument("--state-out", type=out_file(".json"), default=None, metavar="PATH",
                   help="with --physics: when the rig stops, write the simulated robot's "
                        "state (time, joints, base position and orientation; a floating base "
                        "also where it was when the servos last let go) to this JSON")
    add_flags(p, SceneFlags)
    p.add_argument("--scene", type=in_file(), default=None, metavar="FILE",
                   help="with --physics: the scene of a scene file, or an MJCF course with "
                        "--goal (as rollout --scene)")
    _pose_flags(p)
    p.set_defaults(func=_cmd_mock_rig)


def _pose_flags(p: argparse.ArgumentParser) -> None:
    """mock-rig's simulated absolute pose source (motion capture from the simulation's truth)."""
    p.add_argument("--pose-to", default=None, metavar="udp://HOST:PORT",
                   help="with --physics, a legged robot: send the simulated base's true pose, "
                        "as motion capture would, to this address (deploy --pose-source)")
    p.add_argument("--pose-rate", type=bounded(float, gt=0, le=1000), default=10.0,
                   metavar="HZ", help="poses per second [10]")
    p.add_argument("--pose-noise", type=bounded(float, ge=0, le=1), default=0.01, metavar="M",
                   help="standard deviation of the pose's x and y [m] (and yaw [rad]) [0.01]")
    p.add_argument("--pose-delay", type=bounded(float, ge=0, le=5), default=0.05, metavar="S",
                   help="latency from capture to sending [s] [0.05]")


def _register_deploy(sub: Subparsers) -> None:
    p = sub.add_parser("deploy", help="stream controller targets to a servo rig")
    p.add_argument("--robot", required=True)
    p.add_argument("--servo-map", type=in_file(), default=None, metavar="PATH",
                   help=_SERVO_MAP_HELP)
    p.add_argument("--port", default=None, help="serial device or URL (not with --dry-run)")
    add_flags(p, PortFlags)
    p.add_argument("--goal", default=None,
                   help="goal of the PFNN controller: the arm's X,Y,Z, a legged robot's X,Y [m]")
    p.add_argument("--model", type=model_file(), default=None,
                   help="PFNN model: a file, or a robot's name (or 'default') for its shipped one")
    p.add_argument("--trajectory", type=in_file(), default=None,
                   help="stream a CSV/npz joint trajectory instead of the controller")
    p.add_argument("--commands", default=None, metavar="FILE|keyboard|gamepad",
                   help="a legged robot: steer its PFNN by commands instead of to a goal: "
                        f"{COMMANDS_HELP} (the terminal's keys: arrows/WASD, space stops); "
                        "a source silent for 0.3 s stops the robot; --scene-seed or --scene "
                        "give obstacles (default: an open floor)")
    add_flags(p, SceneFlags)
    p.add_argument("--scene", type=in_file(), default=None, metavar="FILE",
                   help="the scene of a scene file, or an MJCF course with --goal (as rollout "
                        "--scene)")
    add_flags(p, DeployFlags)
    p.add_argument("--log", type=out_file(".csv", beside=(".png", ".json")),
                   default=Path("deploy_log.csv"),
                   help="per-tick CSV log; a .png plot and a .json summary go beside it")
    p.add_argument("--dry-run", action="store_true", help="stream into an in-process mock rig")
    p.add_argument("--fault", action="append", default=[], metavar="SPEC",
                   help="with --dry-run: inject a mock-rig fault (see mock-rig --help)")
    p.add_argument("--imu-id", type=_servo_id, default=None, metavar="ID",
                   help="a legged robot's base state: the ID of the OpenCR board on the bus "
                        "whose IMU gives attitude and gyro (leg odometry the position; "
                        "default 200, as on the ROBOTIS OP3)")
    p.add_argument("--pose-source", default=None, metavar="udp://HOST:PORT",
                   help="a legged robot: absolute poses of the base (motion capture, a camera, "
                        "a localiser) as datagrams of hardware.pose_source, fused into the "
                        "odometry; binds to loopback unless HOST is given")
    p.add_argument("--estimator", default=None, metavar="NAME",
                   help="a legged robot's base state on the rig: 'ekf' (a Kalman filter of the "
                        "IMU and the stance feet's leg kinematics) or 'odometry' (the IMU's "
                        "attitude and leg odometry) [the task's default: ekf]")
    p.set_defaults(func=_cmd_deploy)


def _servo_map_paths(robot: str) -> tuple[Path, Path]:
    """(shipped default, user calibration) servo maps of ``robot``."""
    import models_xml
    from hardware.servo_map import user_servo_map_path

    try:
        shipped = models_xml.servos_toml(robot)
    except KeyError as exc:
        raise ConfigError(str(exc.args[0])) from None
    return shipped, user_servo_map_path(robot)


def _servo_map(robot: str, explicit: Path | None = None) -> ServoMap:
    """The servo map a command uses: ``--servo-map``, else the user's calibration if there is
    one, else the shipped default (``-v`` logs which)."""
    from hardware.servo_map import choose_servo_map, load_servo_map

    shipped, user = _servo_map_paths(robot)
    path = choose_servo_map(shipped, user, explicit)
    log.debug("servo map of %r: %s", robot, path)
    servo_map = load_servo_map(path)
    if servo_map.robot != robot:
        raise ConfigError(f"{path} is the servo map of {servo_map.robot!r}, not {robot!r}")
    return servo_map


_SERVO_MAP_HELP = ("servos.toml to use (default: your calibration, "
                   "$XDG_CONFIG_HOME/robopfnn/<robot>/servos.toml [~/.config if unset], if it "
                   "exists, else the map shipped with robopfnn)")


def _check_mjcf(servo_map: ServoMap) -> None:
    """Servo limits inside the MJCF joint ranges (mujoco is fine here, in the CLI)."""
    from hardware.calibration import check_against_mjcf
    from sim.robot import load_model

    model = load_model(servo_map.robot, scene=False)
    ranges = {}
    for name in servo_map.joint_names:
        try:
            j = model.joint(name)
        except KeyError:
            continue
        ranges[name] = (float(j.range[0]), float(j.range[1]))
    check_against_mjcf(servo_map, ranges)


def _cmd_scan(args: argparse.Namespace) -> int:
    from dynamixel_sdk import COMM_SUCCESS, PacketHandler

    from hardware.bus import CHECKLIST, Bus
    from hardware.control_table import BAUD_CODES, FACTORY_BAUD_CODE, model_name
    from hardware.port import SUPPORTED_BAUDRATES, open_port

    if args.servo_map is not None and not args.robot:
        raise ConfigError("--servo-map needs --robot")
    servo_map = _servo_map(args.robot, args.servo_map) if args.robot else None
    baud = args.baud or (servo_map.baudrate if servo_map else 1_000_000)
    port = open_port(args.port, baud, args.latency_ms)
    try:
        ph = PacketHandler(2.0)
        if args.find_baud:
            hits = {}
            for b in SUPPORTED_BAUDRATES:
                port.setBaudRate(b)
                ids = sorted(ph.broadcastPing(port)[0])
                print(f"{b:>8} baud: {', '.join(map(str, ids)) if ids else 'no servo'}",
                      flush=True)
                if ids:
                    hits[b] = ids
            if not hits:
                raise HardwareError(f"no servo answered on {args.port} at any baud rate: "
                                    f"{CHECKLIST}")
            return 0
        for servo_id in args.reboot:
            result, _ = ph.reboot(port, servo_id)
            if result != COMM_SUCCESS:
                raise HardwareError(f"servo {servo_id} did not answer the reboot: {CHECKLIST}")
            print(f"rebooted servo {servo_id}")
        if args.reboot:
            import time

            time.sleep(0.5)  # servos are back after a few hundred ms
        found, _ = ph.broadcastPing(port)
        if not found:
            raise HardwareError(
                f"no servo answered on {args.port} at {baud} baud: {CHECKLIST}; "
                f"try --find-baud (factory default is {BAUD_CODES[FACTORY_BAUD_CODE]})"
            )
        print(f"{'ID':>3}  {'model':<12} {'number':>6} {'firmware':>8}")
        for servo_id in sorted(found):
            number, fw = found[servo_id]
            print(f"{servo_id:>3}  {model_name(number):<12} {number:>6} {fw:>8}")
        if servo_map is not None:
            Bus(port, servo_map).verify()
            print(f"all {len(servo_map.servos)} servos of {servo_map.robot!r} match servos.toml")
    finally:
        port.closePort()
    return 0


def _load_pose(path: Path | None, joint_names: tuple[str, ...]) -> list[float]:
    if path is None:
        return [0.0] * len(joint_names)
    if path.suffix.lower() not in (".json", ".toml"):
        raise ConfigError(f"{path}: a pose file is JSON or TOML (.json, .toml)")
    try:
        text = path.read_text(encoding="utf-8")
        doc = json.loads(text) if path.suffix == ".json" else tomllib.loads(text)
    except (OSError, ValueError) as exc:
        raise ConfigError(f"{path}: cannot read the pose file: {exc}") from None
    unknown = sorted(set(doc) - set(joint_names))
    if unknown:
        raise ConfigError(f"{path}: unknown joint(s) {', '.join(unknown)}")
    try:
        return [float(doc.get(j, 0.0)) for j in joint_names]
    except (TypeError, ValueError):
        raise ConfigError(f"{path}: pose angles must be numbers [rad]") from None


def _cmd_calibrate(args: argparse.Namespace) -> int:
    from hardware.bus import Bus
    from hardware.calibration import calibrate_zero_offsets
    from hardware.port import open_port
    from hardware.servo_map import dump_servo_map

    shipped, user = _servo_map_paths(args.robot)
    out = args.out if args.out is not None else user
    if out.resolve() == shipped.resolve():
        raise ConfigError(f"{out} is the servo map shipped with robopfnn, a read-only default; "
                          f"a calibration goes to your own file (default {user})")
    servo_map = _servo_map(args.robot, args.servo_map)
    pose = _load_pose(args.pose, servo_map.joint_names)
    port = open_port(args.port, args.baud or servo_map.baudrate, args.latency_ms)
    try:
        bus = Bus(port, servo_map)
        bus.verify()
        failed = bus.set_torque(False)
        if failed:
            raise HardwareError(f"servo(s) {failed} did not accept torque off")
        if not args.yes:
            print("Torque is off. Put the robot in the calibration pose "
                  f"({'all joints at 0 rad' if args.pose is None else args.pose}), then press "
                  "Enter.", flush=True)
            sys.stdin.readline()
        state = bus.read_state()
        if not state.valid.all():
            raise HardwareError("not every servo answered the position read; try again")
        new_map = calibrate_zero_offsets(servo_map, state.position, pose)
    finally:
        port.closePort()
    _check_mjcf(new_map)
    dump_servo_map(new_map, out)
    print(f"{'joint':<16} {'id':>3} {'old':>6} {'new':>6}")
    for old, new in zip(servo_map.servos, new_map.servos, strict=True):
        print(f"{old.joint:<16} {old.id:>3} {old.zero_offset:>6} {new.zero_offset:>6}")
    note = (" (scan, mock-rig and deploy use it by default)" if args.out is None
            else f" (use it with --servo-map {out})")
    print(f"wrote {out}{note}")
    return 0


def _scene(robot: str, goal_text: str | None, flags: SceneFlags,
           scene_path: Path | None = None) -> Scene | None:
    """The scene the scene flags name, built as ``rollout`` builds it: ``--scene FILE`` a
    scene file's (or an MJCF course's, with ``--goal``), ``--scene-seed S`` the task's scene S
    (``rollout --seed S``), ``--goal`` the goal among ``--obstacles`` random obstacles of
    ``--seed`` (``rollout --goal ... --obstacles N --seed S``); None when none is given."""
    from robopfnn.cli._scene import resolve_scene
    from sim.registry import task_for

    if scene_path is not None:
        if flags.scene_seed is not None or flags.obstacles:
            raise ConfigError("--scene gives the scene: --scene-seed and --obstacles go "
                              "without it")
        return resolve_scene(robot, scene_path, goal_text, None, None)[1]
    if flags.scene_seed is not None:
        if goal_text is not None:
            raise ConfigError("--scene-seed draws the whole scene, its goal included: give "
                              "--scene-seed S or --goal X,Y,Z, not both")
        if flags.obstacles:
            raise ConfigError("--scene-seed draws the scene's obstacles: --obstacles goes "
                              "with --goal")
        return task_for(robot).scene(flags.scene_seed)
    if goal_text is None:
        if flags.obstacles:
            raise ConfigError("--obstacles places obstacles around a goal: it needs --goal")
        return None
    return task_for(robot).scene_for_goal(goal_text, flags.obstacles, flags.seed)


def _cmd_mock_rig(args: argparse.Namespace) -> int:
    from hardware.control_table import BAUD_CODE_OF
    from hardware.mock_rig import Fault, MockRig, MockRigConfig
    from hardware.mock_rig.opencr import ImuSource, VirtualOpenCR, level_at_rest
    from hardware.opencr import OPENCR_ID

    flags: SceneFlags = from_args(SceneFlags, args)
    port_flags: PortFlags = from_args(PortFlags, args)
    if not args.physics and (args.goal is not None or flags.scene_seed is not None
                             or flags.obstacles or args.scene is not None):
        raise ConfigError("--goal, --obstacles, --scene-seed and --scene choose the scene of "
                          "--physics")
    servo_map = _servo_map(args.robot, args.servo_map)
    config = MockRigConfig(
        baudrate=port_flags.baud or servo_map.baudrate, wire_time=args.wire_time,
        seed=flags.seed, faults=tuple(Fault.parse(s) for s in args.fault),
    )
    if args.state_out is not None and not args.physics:
        raise ConfigError("--state-out writes the simulated robot's state: it needs --physics")
    plant = None
    what = "servo model"
    imu: ImuSource = level_at_rest
    if args.physics:
        os.environ.setdefault("MUJOCO_GL", "egl")
        from sim.physics_rig import bare_scene, physics_plant

        scene = _scene(args.robot, args.goal, flags, args.scene) or bare_scene(args.robot)
        plant = physics_plant(scene)
        imu = plant.imu
        what = (f"physics, {len(scene.obstacles)} obstacles, goal "
                f"{', '.join(f'{v:.3f}' for v in scene.goal)}, seed {scene.seed}")
    devices = []
    if _floating(args.robot):
        imu_id = OPENCR_ID if args.imu_id is None else args.imu_id
        devices.append(VirtualOpenCR(imu_id, BAUD_CODE_OF[config.baudrate], imu))
        what += f", OpenCR IMU at ID {imu_id}"
    rig = MockRig.from_servo_map(servo_map, config, plant=plant, devices=devices)
    poses = _pose_broadcast(args, plant, rig)

    def _stop(signum: int, frame: FrameType | None) -> None:
        rig.stop()

    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    print(rig.port_path, flush=True)
    log.info("mock rig for %r: %d servos at %d baud on %s (%s)", servo_map.robot,
             len(servo_map.servos), config.baudrate, rig.port_path, what)
    try:
        rig.serve()
    finally:
        if poses is not None:
            poses.close()
        rig.close()
        if plant is not None and args.state_out is not None:
            _write_plant_state(plant, args.state_out)
    return 0


def _pose_broadcast(args: argparse.Namespace, plant: Any, rig: Any) -> Any:
    """mock-rig's simulated pose source, started, or None without ``--pose-to``."""
    if args.pose_to is None:
        return None
    from hardware.pose_source import parse_pose_source

    address = parse_pose_source(args.pose_to)
    if plant is None or not plant.floating:
        raise ConfigError("--pose-to sends a legged robot's simulated pose: it needs --physics "
                          "and a floating-base robot")
    from sim.physics_rig import PoseBroadcaster

    def truth() -> Any:
        with rig.locked():
            return plant.base_pose()

    poses = PoseBroadcaster(truth, address, args.pose_rate, args.pose_noise, args.pose_delay,
                            seed=args.seed)  # fmt: skip
    poses.start()
    return poses


def _floating(robot: str) -> bool:
    """Whether ``robot`` has a free base (a legged robot, whose IMU rides on the bus)."""
    from sim.robot import robot_info

    try:
        return bool(robot_info(robot).floating)
    except (KeyError, ConfigError):
        return False


def _write_plant_state(plant: Any, path: Path) -> None:
    """The simulated robot's state now (the truth a deploy's estimates are checked against)."""
    state = plant.state()
    out: dict[str, Any] = {"time_s": plant.time_s, "joints": list(plant.joint_names),
                           "q": state.position_rad.tolist()}
    if plant.floating:
        position, quat = plant.base_pose()
        out.update({"base_position": position.tolist(), "base_quat": quat.tolist()})
        if plant.release_pose is not None:  # the servos let go before the rig stopped
            position, quat = plant.release_pose
            out.update({"base_position_at_release": position.tolist(),
                        "base_quat_at_release": quat.tolist()})
    path.write_text(json.dumps(out, indent=1), encoding="utf-8")


def _home_pose(servo_map: ServoMap) -> list[float]:
    """Joint angles [rad] of the robot's ``home`` keyframe, in servo-map order (where the
    dry-run rig starts, as the simulated robot does)."""
    from sim.robot import home_key_id, load_model

    model = load_model(servo_map.robot, scene=False)
    qpos = model.key_qpos[home_key_id(model)]
    return [float(qpos[model.jnt_qposadr[model.joint(j).id]]) for j in servo_map.joint_names]


def _model_rate_hz(robot: str, model_path: Path | None) -> float:
    """The control rate a PFNN model was trained for [Hz] (its header's control period);
    100 Hz when the header cannot be read (e.g. a stand-in source in tests)."""
    from robopfnn.errors import RobopfnnError

    try:
        from robopfnn.models import default_model_path
        from robopfnn.pfnn.modelfile import read_header

        path = model_path if model_path is not None else default_model_path(robot)
        return 1.0 / float(read_header(path)["control_period_s"])
    except (RobopfnnError, ImportError, KeyError, ValueError, ZeroDivisionError) as exc:
        log.warning("control rate of the model unknown (%s); streaming at 100 Hz", exc)
        return 100.0






def _pfnn_source(robot: str, scene: Scene, model_path: Path | None, dry_run: bool = False,
                 estimator: str | None = None) -> Any:  # fmt: skip
    """The task's PFNN target source on ``scene`` (:meth:`sim.task.Task.deploy_source`), its
    base state by ``estimator`` where one is named."""
    from sim.registry import task_for

    task = task_for(robot)
    named = {} if estimator is None else {"estimator": estimator}
    return task.deploy_source(task.stage(scene), model_path, dry_run=dry_run, **named)


def _require_sim_seam() -> None:
    """Refuse a PFNN deploy where the simulation side does not import, pointing to the way
    that needs none (a recorded trajectory)."""
    try:
        import sim.deploy  # noqa: F401 - the seam every task's source is built on
    except ImportError as exc:
        raise ConfigError(
            f"the PFNN target source (sim.deploy) is unavailable: {exc}; use --trajectory FILE"
        ) from None


def _connect_imu(source: Any, bus: Any, imu_id: int | None) -> None:
    """Give a legged robot's base state its IMU: the OpenCR at ``imu_id`` on ``bus``."""
    from hardware.opencr import OPENCR_ID, OpenCRImu

    base = getattr(source, "base_state", None)
    if base is None or not hasattr(base, "imu") or base.imu is not None:
        return
    imu = OpenCRImu(bus, OPENCR_ID if imu_id is None else imu_id)
    imu.verify()
    base.imu = imu


def _one_blas_thread() -> bool:
    """Pin numpy's OpenBLAS to one thread; True where it could be done.

    A control loop multiplies small matrices by one vector per tick, where BLAS worker
    threads cost more in wake-ups than they save and add jitter: the arm's PFNN step takes a
    median 8 ms with OpenBLAS's own threads and 2 ms with one on a loaded 2-core machine, and
    the delay between reading the servos and writing their goals is what a closed loop
    suffers from. numpy loads OpenBLAS before any handler runs (so ``OPENBLAS_NUM_THREADS``
    comes too late); its thread count is set through the library's own call."""
    import ctypes
    import glob

    import numpy as np

    folder = os.path.dirname(os.path.dirname(np.__file__))
    for path in sorted(glob.glob(os.path.join(folder, "numpy.libs", "*openblas*.so*"))):
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for name in ("scipy_openblas_set_num_threads64_", "scipy_openblas_set_num_threads",
                     "openblas_set_num_threads64_", "openblas_set_num_threads"):
            fn = getattr(lib, name, None)
            if fn is not None:
                fn(ctypes.c_int(1))
                return True
    log.debug("numpy's BLAS thread count could not be set; keeping its default")
    return False


def _cmd_deploy(args: argparse.Namespace) -> int:
    import numpy as np

    from hardware.log import load_log
    from hardware.log_plot import plot_log
    from hardware.stream import StopReason

    flags: SceneFlags = from_args(SceneFlags, args)
    dflags: DeployFlags = from_args(DeployFlags, args)
    _check_deploy_flags(args, flags)
    servo_map = _servo_map(args.robot, args.servo_map)
    _check_mjcf(servo_map)
    _one_blas_thread()
    source, rate, what, scene = _deploy_source(args, flags, dflags, servo_map)
    poses = _fuse_pose(args, source)
    last: list[np.ndarray] = []

    def measured(q: np.ndarray, dq: np.ndarray) -> np.ndarray | None:
        last[:] = [np.array(q, dtype=float)]  # the state the source last saw (logged or not)
        return source(q, dq)

    try:
        result, bus_stats = _stream(args, measured, source, servo_map, rate, what,
                                    scene is not None)  # fmt: skip
    finally:
        for held in (poses, getattr(source, "commands", None)):
            close = getattr(held, "close", None)
            if close is not None:
                close()
    summary = result.summary()
    base_state = getattr(source, "base_state", None)
    if base_state is not None:  # how far inside the tolerance it stopped (sim.deploy.stop_margin)
        from sim.deploy import stop_margin

        summary["stop_margin_m"] = stop_margin(base_state)
    if poses is not None:
        summary["pose_source"] = {"accepted": poses.accepted, "dropped": dict(poses.dropped),
                                  "fused": source.base_state.used}  # fmt: skip
    summary["bus_stats"] = bus_stats
    summary["config"] = {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()
                         if k != "func"}
    lg = load_log(args.log)
    to_goal, verdict = _judge_deploy(args, scene, source, lg, last, summary)
    json_path = args.log.with_suffix(".json")
    json_path.write_text(json.dumps(summary, indent=2), encoding="utf-8")
    png_path = args.log.with_suffix(".png")
    plot_log(lg, png_path)
    _print_deploy(summary, verdict, result.ticks, what, to_goal)
    if "checked" in summary:
        print(f"deploy: dry run of a legged robot, {result.ticks} ticks streamed "
              f"({result.reason.value}); checked: {summary['checked']}")  # fmt: skip
    print(f"log {args.log}, plot {png_path}, summary {json_path}")
    if to_goal:  # the controller must reach the goal; --max-seconds is a miss
        ok = result.reason is StopReason.DONE and verdict is not None and verdict["success"]
        return 0 if ok else 1
    return 0 if result.reason.ok else 1


def _fuse_pose(args: argparse.Namespace, source: Any) -> Any:
    """With ``--pose-source``: a listener for absolute poses, fused into the legged source's
    base state (:class:`sim.legged.odometry.PoseFused`); None without."""
    if args.pose_source is None:
        return None
    from hardware.pose_source import UdpPoseListener, parse_pose_source

    host, port = parse_pose_source(args.pose_source)
    base = getattr(source, "base_state", None)
    if base is None or args.dry_run:
        raise ConfigError("--pose-source corrects a legged robot's odometry on a rig: it needs "
                          "a legged robot, a goal and --port")
    from sim.legged.odometry import PoseFused

    listener = UdpPoseListener(host, port)
    source.base_state = PoseFused(base, listener)
    log.info("fusing absolute poses from udp://%s:%d; stopping %.0f cm inside the tolerance",
             host, listener.port, 100 * PoseFused.STOP_MARGIN_M)  # fmt: skip
    return listener


def _check_deploy_flags(args: argparse.Namespace, flags: SceneFlags) -> None:
    """Refuse contradicting deploy flags before anything is opened."""
    from robopfnn.cli._paths import check_output_file

    if (args.port is None) == (not args.dry_run):
        raise ConfigError("give exactly one of --port P or --dry-run")
    wants_goal = args.goal is not None or flags.scene_seed is not None or args.scene is not None
    if args.commands is not None:
        if args.goal is not None or args.trajectory is not None:
            raise ConfigError("--commands steers the robot: it takes no --goal or --trajectory")
        if not _floating(args.robot):
            raise ConfigError(f"--commands steers a legged robot's walk; the {args.robot} "
                              "reaches to a --goal")
    elif wants_goal == (args.trajectory is not None):
        raise ConfigError("give exactly one of --goal, --scene-seed S, --scene FILE or "
                          "--trajectory FILE")
    if args.trajectory is not None and args.model is not None:
        raise ConfigError("--model drives the PFNN controller; --trajectory streams a file instead")
    if args.fault and not args.dry_run:
        raise ConfigError("--fault only works with --dry-run")
    if args.estimator is not None and (args.trajectory is not None or not _floating(args.robot)):
        raise ConfigError("--estimator chooses how a legged robot's PFNN knows its base: it "
                          "needs a legged robot and no --trajectory")
    if args.trajectory is not None and (flags.obstacles or args.scene is not None):
        raise ConfigError("--obstacles places obstacles around a goal: it needs --goal")
    check_output_file(args.log, (".csv",), beside=(".png", ".json"))


def _deploy_source(args: argparse.Namespace, flags: SceneFlags, dflags: DeployFlags,
                   servo_map: ServoMap) -> tuple[Any, float, str, Scene | None]:
    """What deploy streams: ``(source, rate [Hz], description, scene)``; the scene is None
    for a recorded trajectory."""
    from hardware.trajectory import TrajectorySource, load_trajectory

    if args.trajectory is not None:
        t_s, q = load_trajectory(args.trajectory, servo_map.joint_names)
        rate = dflags.rate or 100.0
        return TrajectorySource(q, t_s, rate), rate, f"trajectory {args.trajectory}", None
    _require_sim_seam()
    if args.commands is not None:
        return _commanded_source(args, flags, dflags)
    scene = _scene(args.robot, args.goal, flags, args.scene)
    assert scene is not None
    model = chosen_model(args.model)
    source = _pfnn_source(args.robot, scene, model, args.dry_run, args.estimator)
    rate = dflags.rate or _model_rate_hz(args.robot, model)
    what = (f"PFNN to goal {', '.join(f'{v:.3f}' for v in scene.goal)}"
            + (f" (scene seed {flags.scene_seed})" if flags.scene_seed is not None else ""))
    return source, rate, what, scene


DEFAULT_MAX_STEP_RAD = 0.05
"""``deploy``'s step limit per tick where the robot is not legged [rad]."""


def _max_step(given: float | None, servo_map: ServoMap, rate_hz: float) -> float:
    """The stream's step limit per tick [rad]: ``given``, else for a legged robot its slowest
    servo's no-load speed over one tick, else :data:`DEFAULT_MAX_STEP_RAD`."""
    if given is not None:
        return given
    if not _floating(servo_map.robot):
        return DEFAULT_MAX_STEP_RAD
    speed = min(e.spec.no_load_speed_rad_s for e in servo_map.servos)
    return float(speed / rate_hz)


def _commanded_source(args: argparse.Namespace, flags: SceneFlags, dflags: DeployFlags
                      ) -> tuple[Any, float, str, Scene]:  # fmt: skip
    """The PFNN source steered by ``--commands`` (:class:`sim.deploy.CommandedTargetSource`),
    on the scene of ``--scene-seed``/``--scene`` or an open floor."""
    from robopfnn.cli._commands import gamepad, timeline_or_live
    from robopfnn.command.sources import KeyboardSource
    from robopfnn.command.terminal import TerminalKeys
    from robopfnn.command.watchdog import CommandWatchdog
    from sim.deploy import CommandedTargetSource
    from sim.registry import task_for

    task = task_for(args.robot)
    scene = _scene(args.robot, None, flags, args.scene) or task.command_scene(0)
    model = chosen_model(args.model)
    inner = _pfnn_source(args.robot, scene, model, args.dry_run, args.estimator)
    ranges = inner.stage.command_ranges()
    named = timeline_or_live(args.commands, ranges)
    if named is None and args.commands == "gamepad":
        named = gamepad(ranges, required=True), "gamepad"
    elif named is None:
        named = TerminalKeys(KeyboardSource(ranges)), "the terminal's keys"
    rate = dflags.rate or _model_rate_hz(args.robot, model)
    source = CommandedTargetSource(inner, named[0], CommandWatchdog(), 1.0 / rate)
    return source, rate, f"PFNN steered by {named[1]}", scene


def _stream(args: argparse.Namespace, measured: Any, source: Any, servo_map: ServoMap,
            rate: float, what: str, controller: bool) -> tuple[Any, dict[str, Any]]:
    """Open the port (or an in-process mock rig with ``--dry-run``), configure the bus and
    stream ``measured`` at ``rate``; returns the stream's result and the bus statistics.
    ``controller``: a closed-loop controller, fed the state its targets will act on."""
    from hardware.bus import Bus
    from hardware.mock_rig import Fault, MockRig, MockRigConfig
    from hardware.port import open_port
    from hardware.stream import StreamConfig, Streamer

    port_flags: PortFlags = from_args(PortFlags, args)
    dflags: DeployFlags = from_args(DeployFlags, args)
    baud = port_flags.baud or servo_map.baudrate
    rig = None
    if args.dry_run:
        rig = MockRig.from_servo_map(servo_map, MockRigConfig(
            baudrate=baud, faults=tuple(Fault.parse(s) for s in args.fault)),
            q0=_home_pose(servo_map))
        rig.start()
        port_name = rig.port_path
    else:
        port_name = args.port
    max_ticks = max(1, int(dflags.max_seconds * rate))
    latency = port_flags.latency_ms
    try:
        port = open_port(port_name, baud, latency if latency is not None
                         else (20.0 if args.dry_run else None))
        bus = Bus(port, servo_map)
        try:
            bus.verify()
            _connect_imu(source, bus, args.imu_id)
            limits = bus.configure()
            step = _max_step(dflags.max_step, servo_map, rate)
            cfg = StreamConfig(rate_hz=rate, max_step_rad=step, max_ticks=max_ticks,
                               predict_delay=controller)
            log.info("deploying %s to %s on %s", what, args.robot, port_name)
            result = Streamer(bus, cfg, args.log, limits, meta={
                "source": what, "dry_run": bool(args.dry_run)}).run(measured)
        finally:
            bus.close()
    finally:
        if rig is not None:
            rig.close()
    return result, vars(bus.stats)


def _judge_deploy(args: argparse.Namespace, scene: Scene | None, source: Any, lg: Any,
                  last: list[Any], summary: dict[str, Any]) -> tuple[bool, Any]:
    """Whether the deploy is judged by its goal, and the verdict (added to ``summary``)."""
    # a legged dry run holds the base at the start: the stream, its limits and targets are
    # what it checks, not a walk it cannot make; a commanded walk has no goal
    to_goal = scene is not None and not (args.dry_run and _floating(args.robot))
    to_goal = to_goal and args.commands is None
    verdict = None
    if to_goal:
        assert scene is not None
        verdict = _deploy_verdict(scene, source, lg, last, summary)
    elif scene is not None:
        summary["checked"] = "stream, limits and targets (the base held at the start: no walk)"
    if args.commands is not None:
        _commands_summary(source, summary, args.dry_run)
    return to_goal, verdict


def _commands_summary(source: Any, summary: dict[str, Any], dry_run: bool) -> None:
    """What a commanded walk was asked, added to ``summary`` (it has no goal to judge)."""
    log_ = [{"t_s": round(t, 3), "vx": c.vx, "vy": c.vy, "yaw_rate": c.yaw_rate,
             "stop": c.stop, "style": c.style} for t, c in source.command_log]  # fmt: skip
    summary["commands"] = {"changes": log_, "watchdog_trips": source.watchdog.trips,
                           "ticks_steered": source.ticks}  # fmt: skip
    if not dry_run:
        summary["checked"] = "stream, limits and targets (a commanded walk has no goal)"


def _deploy_verdict(scene: Scene, source: Any, lg: Any, last: list[Any],
                    summary: dict[str, Any]) -> dict[str, Any] | None:
    """The task's judge on what the controller saw (:func:`sim.deploy.judge_trajectory`),
    added to ``summary``: a legged robot's joints and estimated base every tick, else the
    logged measured joints and the state the source last saw."""
    import numpy as np

    from sim.deploy import judge_trajectory

    trace = getattr(getattr(source, "base_state", None), "trace", None)
    q_trace: list[Any] = getattr(source, "q_trace", [])
    if trace:  # a legged robot: the joints and base the controller saw, every tick
        rows = np.array(q_trace[: len(trace)])  # a failed IMU read ends one short
        bases = np.array([np.r_[b.position, b.quat] for b in trace])
        summary["base_estimate"] = {"position": trace[-1].position.tolist(),
                                    "quat": trace[-1].quat.tolist()}
    else:
        rows, bases = lg.q_meas[lg.valid.all(axis=1)], None
        if last:
            rows = np.vstack([rows.reshape(-1, len(last[0])), last[0][None]])
    verdict = judge_trajectory(scene, rows, bases) if len(rows) else None
    summary.update({"reached": bool(verdict and verdict["reached"]),
                    "final_error_m": verdict["final_error_m"] if verdict else None,
                    "goal_verdict": verdict})
    return verdict


def _print_deploy(summary: dict[str, Any], verdict: dict[str, Any] | None, ticks: int,
                  what: str, to_goal: bool) -> None:
    keys = ["reason", "message", "ticks", "period_mean_s", "period_std_s", "overruns",
            "torque_off_failed", "clamped_to_limits", "step_limited"] + (
        ["reached", "final_error_m"] if to_goal else [])
    print(json.dumps({k: summary[k] for k in keys}))
    if verdict is not None:
        word = "reached" if verdict["reached"] else "NOT reached"
        print(f"deploy: goal {word}, final error {verdict['final_error_m'] * 100:.1f} cm, "
              f"min clearance {verdict['min_clearance_m'] * 100:.1f} cm, "
              f"{verdict['obstacle_contact_ticks']} obstacle-contact ticks "
              f"(from the measured joints, {ticks} ticks, {what})")
