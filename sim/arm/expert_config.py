"""The arm expert's tuning: plain settings, importable without the simulator (the CLI
declares its flags from them)."""

from __future__ import annotations

from dataclasses import dataclass

from robopfnn.params import param


@dataclass(frozen=True)
class ExpertConfig:
    """Expert tuning.

    Attributes:
        max_speed: End-effector cruise speed [m/s].
        max_accel: End-effector acceleration bound of the carrot [m/s^2].
        approach_gain: Speed per metre of remaining error near the goal [1/s].
        joint_speed: Joint speed limit [rad/s].
        min_distance: Closest allowed link-obstacle distance [m].
        detection_distance: Distance at which collision constraints switch on [m].
        posture_cost: Weight of the home-posture regulariser.
        damping: Levenberg-Marquardt damping of the QP.
        leash_rad: Largest allowed gap between reference and measured joint angles [rad].
        stuck_window_s: Window over which progress is judged [s].
        stuck_progress_m: Progress below which the expert counts as stuck [m].
        via_clearance_m: Height of via points above the highest obstacle [m].
        max_via_height: Highest via point [m].
        clearance_distance: Link-obstacle distance below which the soft clearance task
            (:class:`sim.arm.clearance.ClearanceTask`) pushes a link away [m].
        clearance_cost: Weight of that task per link (0: off, the hard limit alone). With it
            the expert spends 12 % of its steps within 3.5 cm of an obstacle instead of 31 %
            (100 held-out scenes, same success and fallbacks), and the PFNNs trained on its
            demonstrations succeed more often (``docs/training.md``).
        clearance_gain: Fraction of the clearance shortfall it makes up per step.
        witness_first: Fallback order. False: planner, via points, witness posture. True:
            the first time direct reaching stalls, a joint-space posture task toward the
            witness (a motion that a policy given the witness can imitate), then the planner,
            then via points. Same expert success on 100 held-out scenes (99), but PFNNs
            trained on its data (with ``goal_posture`` inputs) did not do better
            (``docs/training.md``), so it is off by default.
    """

    max_speed: float = 0.15
    max_accel: float = 0.6
    approach_gain: float = 3.0
    joint_speed: float = 2.0
    min_distance: float = 0.03
    detection_distance: float = 0.10
    posture_cost: float = 1e-3
    damping: float = 1e-3
    leash_rad: float = 0.15
    stuck_window_s: float = 1.0
    stuck_progress_m: float = 0.01
    via_clearance_m: float = 0.06
    max_via_height: float = 0.35
    clearance_distance: float = 0.06
    clearance_cost: float = param(
        0.5,
        "weight of the expert's soft clearance task, which keeps links off the hard 3 cm limit "
        "(0 = hard limit only)",
        ge=0,
        le=100,
        flag="--expert-clearance",
    )
    clearance_gain: float = 0.3
    witness_first: bool = param(
        False,
        "when the expert stalls, first move in joint space toward the goal posture, then plan, "
        "then via points (default: plan, via points, goal posture)",
        flag="--expert-witness-first",
    )


def stuck_window(cfg: ExpertConfig, dt: float) -> int:
    """Control steps over which the expert judges progress (``cfg.stuck_window_s``, >= 2)."""
    return max(2, round(cfg.stuck_window_s / dt))
