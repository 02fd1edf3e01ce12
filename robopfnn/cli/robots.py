"""``robopfnn robots`` (list the shipped robots) and ``robopfnn stand`` (standing check).

``stand`` resets a robot to its ``home`` keyframe, holds the home joint targets under position
control for ``--seconds`` of simulated time and writes a PNG (base height over time with the
±10 % band, plus a rendered frame of the last state) and a JSON summary beside it. For the arm,
whose base is fixed, the tracked height is that of the end-effector site. It passes when the
height stays within the band and nothing but the feet touches the floor; the exit code says so.
"""

from __future__ import annotations

import argparse
import json
import logging
from collections import Counter
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from robopfnn.errors import ConfigError

log = logging.getLogger(__name__)

ROBOT_NAMES: tuple[str, ...] = ("arm", "biped", "quadruped")
HEIGHT_TOLERANCE = 0.10
"""Largest allowed relative change of the base height while standing [-]."""


@dataclass(frozen=True)
class StandConfig:
    """What ``robopfnn stand`` runs.

    Attributes:
        robot: Robot name.
        seconds: Simulated time to hold ``home`` [s].
        out: PNG path; the JSON summary goes beside it (same stem, ``.json``).
        width: Width of the rendered frame [px].
        height: Height of the rendered frame [px].
    """

    robot: str
    seconds: float = 5.0
    out: Path = Path("stand.png")
    width: int = 480
    height: int = 480

    def __post_init__(self) -> None:
        if self.robot not in ROBOT_NAMES:
            known = ", ".join(ROBOT_NAMES)
            raise ConfigError(f"--robot must be one of {known}, got {self.robot!r}")
        if not 0.0 < self.seconds <= 600.0:
            raise ConfigError(f"--seconds must be in (0, 600], got {self.seconds}")
        if self.out.suffix.lower() != ".png":
            raise ConfigError(f"-o must name a .png file, got {self.out}")


@dataclass(frozen=True)
class StandResult:
    """Outcome of a standing check.

    Attributes:
        robot: Robot name.
        tracked: What the height is of (``"base"`` body name or ``"ee"`` site).
        start_height_m: Tracked height at the home keyframe [m].
        min_height_m: Lowest tracked height during the hold [m].
        max_height_m: Highest tracked height during the hold [m].
        max_drift: Largest ``|h - h0| / h0`` [-].
        floor_contacts: Names of geoms other than the feet that touched the floor.
        warnings: Total MuJoCo warning count.
        passed: Whether drift <= 10 %, no foreign floor contact and no warning.
    """

    robot: str
    tracked: str
    start_height_m: float
    min_height_m: float
    max_height_m: float
    max_drift: float
    floor_contacts: tuple[str, ...]
    warnings: int
    passed: bool


def register(sub: Any) -> None:
    """Add the ``robots`` and ``stand`` subcommands."""
    p = sub.add_parser("robots", help="list the shipped robots: joints, servo models, masses")
    p.set_defaults(func=_cmd_robots)

    p = sub.add_parser("stand", help="simulate a robot holding its home pose; write a PNG")
    p.add_argument("--robot", required=True, choices=ROBOT_NAMES)
    p.add_argument("-o", "--out", type=Path, default=Path("stand.png"), help="PNG to write")
    p.add_argument("--seconds", type=float, default=5.0, help="simulated time [s] (default 5)")
    p.set_defaults(func=_cmd_stand)


def _cmd_robots(args: argparse.Namespace) -> int:
    from hardware.servo_map import load_servo_map
    from models_xml import servos_toml
    from sim.robot import load_model, total_mass

    rows = []
    for robot in ROBOT_NAMES:
        model = load_model(robot, scene=False)
        smap = load_servo_map(servos_toml(robot))
        counts = Counter(s.model for s in smap.servos)
        servos = ", ".join(f"{n}x {name}" for name, n in sorted(counts.items()))
        rows.append((robot, str(model.nu), f"{total_mass(model):.3f}", servos))
    head = ("robot", "joints", "mass [kg]", "servos")
    widths = [max(len(r[i]) for r in (head, *rows)) for i in range(3)]
    for r in (head, *rows):
        print("  ".join(c.ljust(w) for c, w in zip(r[:3], widths, strict=True)) + "  " + r[3])
    return 0


def stand_check(config: StandConfig) -> tuple[StandResult, Any, Any, Any]:
    """Run the standing check; returns the result, times (k,) [s], heights (k,) [m], frame.

    The frame is an (H, W, 3) uint8 rendering of the final state.
    """
    import mujoco
    import numpy as np

    from sim.robot import FLOOR_GEOM, load_model, reset_home, robot_info

    info = robot_info(config.robot)
    model = load_model(config.robot)
    data = mujoco.MjData(model)
    reset_home(model, data)
    floor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, FLOOR_GEOM)
    feet = {mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, g) for g in info.foot_geoms}
    if info.floating:
        tracked = info.base_body
        bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, tracked)

        def height() -> float:
            return float(data.xpos[bid, 2])
    else:
        tracked = info.ee_site or info.base_body
        sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, tracked)

        def height() -> float:
            return float(data.site_xpos[sid, 2])

    steps = max(1, round(config.seconds / model.opt.timestep))
    times = np.empty(steps + 1)
    heights = np.empty(steps + 1)
    times[0], heights[0] = 0.0, height()
    foreign: set[str] = set()
    for k in range(1, steps + 1):
        mujoco.mj_step(model, data)
        times[k], heights[k] = data.time, height()
        for c in data.contact[: data.ncon]:
            if floor in (c.geom1, c.geom2):
                other = c.geom2 if c.geom1 == floor else c.geom1
                if other not in feet:
                    foreign.add(
                        mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, other) or f"geom{other}"
                    )
    h0 = heights[0]
    drift = float(np.max(np.abs(heights - h0)) / h0)
    warnings = int(sum(w.number for w in data.warning))
    ok = bool(np.all(np.isfinite(heights))) and drift <= HEIGHT_TOLERANCE
    result = StandResult(
        robot=config.robot,
        tracked=tracked,
        start_height_m=float(h0),
        min_height_m=float(heights.min()),
        max_height_m=float(heights.max()),
        max_drift=drift,
        floor_contacts=tuple(sorted(foreign)),
        warnings=warnings,
        passed=ok and not foreign and warnings == 0,
    )
    frame = _render(model, data, config, tracked if info.floating else None)
    return result, times, heights, frame


def _render(model: Any, data: Any, config: StandConfig, body: str | None) -> Any:
    import mujoco

    cam = mujoco.MjvCamera()
    mujoco.mjv_defaultFreeCamera(model, cam)
    cam.azimuth, cam.elevation = 135.0, -15.0
    cam.distance = 1.5 * float(model.stat.extent)
    if body is not None:
        cam.lookat[:] = data.body(body).xpos
    with mujoco.Renderer(model, config.height, config.width) as renderer:
        renderer.update_scene(data, cam)
        return renderer.render()


def _cmd_stand(args: argparse.Namespace) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    config = StandConfig(robot=args.robot, seconds=args.seconds, out=args.out)
    result, times, heights, frame = stand_check(config)
    config.out.parent.mkdir(parents=True, exist_ok=True)
    fig, (ax, ax_img) = plt.subplots(1, 2, figsize=(10, 4.5))
    h0 = result.start_height_m
    ax.axhspan(h0 * (1 - HEIGHT_TOLERANCE), h0 * (1 + HEIGHT_TOLERANCE), color="g", alpha=0.12,
               label="±10 % band")
    ax.plot(times, heights, lw=1.5, label=f"{result.tracked} height")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("height [m]")
    verdict = "PASS" if result.passed else "FAIL"
    ax.set_title(f"{config.robot}: hold home, drift {100 * result.max_drift:.2f} % ({verdict})")
    ax.legend(loc="lower left")
    ax.grid(alpha=0.3)
    ax_img.imshow(frame)
    ax_img.set_axis_off()
    ax_img.set_title(f"t = {times[-1]:.1f} s")
    fig.tight_layout()
    fig.savefig(config.out, dpi=100)
    plt.close(fig)
    summary: dict[str, Any] = {
        "config": {**asdict(config), "out": str(config.out)},
        "result": asdict(result),
    }
    json_path = config.out.with_suffix(".json")
    json_path.write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    print(
        f"{config.robot}: {result.tracked} height {h0:.4f} m -> "
        f"[{result.min_height_m:.4f}, {result.max_height_m:.4f}] m, drift "
        f"{100 * result.max_drift:.2f} %, other floor contacts: "
        f"{', '.join(result.floor_contacts) or 'none'}, warnings {result.warnings}: {verdict}"
    )
    print(f"wrote {config.out} and {json_path}")
    return 0 if result.passed else 1
