"""The flat-ground walk of a legged expert that bench_quadruped_expert.py and
bench_biped_expert.py share: one commanded walk from ``home`` and its figures, the fall rule
and foot contacts from the compiled model, the cases and the summary.

Per run (:func:`walk`): ``fell`` and ``t_fall_s`` (the robot's fall rule, :class:`FallCheck`);
``speed``: mean forward speed along the base's heading after a 2 s start [m/s] and its error
against the command in %; ``yaw_rate``: mean yaw rate after the start [rad/s];
``heading_err``: base yaw minus the expert's reference heading (the start heading plus the
integral of the rate-limited yaw rate command): mean, RMS and largest [rad];
``lateral_per_20s``: sideways drift off the commanded path per 20 s [m] (straight runs);
``contact_match``: fraction of (control step, foot) pairs where the gait clock's scheduled
contact equals the simulated foot-floor contact.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Iterable
from typing import Any, TypeVar

import mujoco
import numpy as np

from robopfnn.geometry import quat_to_rpy, wrap_angle
from sim.env import Env, EnvConfig
from sim.legged.quadruped_expert import StateReader
from sim.robot import load_model, reset_home, total_mass

WARMUP_S = 2.0
C = TypeVar("C")


class FallCheck:
    """A legged robot's fall rule: base up-axis z below ``up_min``, base below 40 % of its
    standing height, or one of the ``bad`` geoms on the floor."""

    def __init__(self, model: mujoco.MjModel, base: str, bad: set[int], up_min: float,
                 standing_height: float) -> None:
        self.base = model.body(base).id
        self.floor = model.geom("floor").id
        self.bad = bad
        self.up_min = up_min
        self.min_height = 0.4 * standing_height

    def __call__(self, data: mujoco.MjData) -> bool:
        if data.xmat[self.base][8] < self.up_min or data.xpos[self.base][2] < self.min_height:
            return True
        for c in data.contact[: data.ncon]:
            pair = {int(c.geom1), int(c.geom2)}
            if self.floor in pair and pair & self.bad:
                return True
        return False


def foot_contacts(data: mujoco.MjData, floor: int, ids: list[int]) -> np.ndarray:
    """Which of the foot geoms ``ids`` touch the ``floor`` geom now, ``(F,)`` bool."""
    out = np.zeros(len(ids), dtype=bool)
    for c in data.contact[: data.ncon]:
        pair = {int(c.geom1), int(c.geom2)}
        for i, f in enumerate(ids):
            out[i] |= pair == {f, floor}
    return out


def walk(robot: str, base: str, make_expert: Callable[[mujoco.MjModel], Any],
         fall_check: Callable[[mujoco.MjModel, float], FallCheck], feet: list[str],
         vx: float, wz: float, seconds: float, period: float,
         push: tuple[float, np.ndarray] | None = None) -> dict[str, Any]:
    """One walk of ``robot``'s expert on flat ground from ``home`` at command ``(vx, wz)``
    for ``seconds``; ``push`` = (time [s], impulse (2,) [N s]) on the whole robot."""
    model = load_model(robot)
    env = Env(model, EnvConfig(control_period_s=period))
    env.reset()
    data = env.data
    reset_home(model, data)
    fall = fall_check(model, float(data.body(base).xpos[2]))
    mass = total_mass(model)
    read = StateReader(model, base)
    floor, foot_ids = model.geom("floor").id, [model.geom(f).id for f in feet]
    expert = make_expert(model)
    expert.reset(env.state().q)
    expert.command(vx, wz)
    cmd_vx, cmd_wz = expert.commanded
    speeds, yaw_rates, herr, lateral = [], [], [], []
    match = 0.0
    fell_at = None
    t_wall = time.perf_counter()
    k = 0
    for k in range(round(seconds / period)):  # noqa: B007 (k counts the steps done)
        if push is not None and abs(data.time - push[0]) < 0.5 * period:
            data.qvel[:2] += push[1] / mass  # an impulse on the whole robot's momentum
        env.step(expert.step(read(data)))
        _, _, yaw = quat_to_rpy(data.qpos[3:7])
        yaw_cmd = float(expert.heading_ref)
        match += float(np.mean(foot_contacts(data, floor, foot_ids) == expert.contacts))
        if data.time >= WARMUP_S:
            speeds.append(float(data.qvel[:2] @ [math.cos(yaw), math.sin(yaw)]))
            # the free joint's angular velocity is in the base frame: take its world z
            yaw_rates.append(float(data.xmat[fall.base].reshape(3, 3)[2] @ data.qvel[3:6]))
            herr.append(wrap_angle(yaw - yaw_cmd))
            lateral.append(float(data.qvel[:2] @ [-math.sin(yaw_cmd), math.cos(yaw_cmd)]))
        if fall(data):
            fell_at = float(data.time)
            break
    wall = time.perf_counter() - t_wall
    speed = float(np.mean(speeds)) if speeds else float("nan")
    herr_a = np.asarray(herr) if herr else np.full(1, np.nan)
    return {
        "vx_cmd": cmd_vx,
        "wz_cmd": cmd_wz,
        "fell": fell_at is not None,
        "t_fall_s": fell_at,
        "speed": round(speed, 4),
        "speed_err_pct": round(100.0 * (speed - cmd_vx) / cmd_vx, 1) if cmd_vx else None,
        "yaw_rate": round(float(np.mean(yaw_rates)), 4) if yaw_rates else None,
        "heading_err_mean": round(float(np.mean(herr_a)), 4),
        "heading_err_rms": round(float(np.sqrt(np.mean(herr_a**2))), 4),
        "heading_err_max": round(float(np.max(np.abs(herr_a))), 4),
        "lateral_per_20s": round(float(np.sum(lateral)) * period * 20.0
                                 / max(len(lateral) * period, 1e-9), 4) if cmd_wz == 0 else None,
        "contact_match": round(match / (k + 1), 3),
        "sim_s": round(float(data.time), 2),
        "realtime_x": round(float(data.time) / wall, 1),
    }


def cases(text: str, speeds: Iterable[float], turns: Iterable[tuple[float, float]]
          ) -> list[tuple[float, float]]:
    """``(vx, wz)`` commands of ``--cases``: 'all', 'speeds', 'turns' or 'vx,wz;vx,wz'."""
    if text in ("all", "speeds", "turns"):
        out = [(v, 0.0) for v in speeds] if text != "turns" else []
        return out + (list(turns) if text != "speeds" else [])
    return [(float(vx), float(wz)) for vx, wz in (c.split(",") for c in text.split(";"))]


def summary(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """Falls, runs and the worst speed, heading and contact figures of ``runs``."""
    return {
        "falls": sum(bool(r["fell"]) for r in runs),
        "runs": len(runs),
        "worst_speed_err_pct": max((abs(float(r["speed_err_pct"])) for r in runs
                                    if r["speed_err_pct"] is not None), default=None),
        "worst_heading_err_rms": max(float(r["heading_err_rms"]) for r in runs),
        "min_contact_match": min(float(r["contact_match"]) for r in runs),
    }


def override(cfg: C, items: list[str]) -> C:
    """``cfg`` (an expert's config dataclass) with ``NAME=VALUE`` fields replaced (a string
    field takes the text, any other a float)."""
    kw: dict[str, object] = {}
    fields = {f.name for f in dataclasses.fields(cfg)}  # type: ignore[arg-type]
    for item in items:
        name, _, value = item.partition("=")
        if name not in fields:
            raise SystemExit(f"unknown {type(cfg).__name__} field {name!r}")
        kw[name] = value if isinstance(getattr(cfg, name), str) else float(value)
    return dataclasses.replace(cfg, **kw)  # type: ignore[type-var]
