"""The shipped models' outcomes on a few held-out scenes, pinned.

The figures are those ``robopfnn evaluate --robot arm --episodes 100`` reports for these seeds
(two successes, two failures), so a refactoring of the rollout, the task seam or the
controller that changes any episode shows here, not only in a full evaluation.
"""

from __future__ import annotations

import pytest

from sim.arm_task import ArmReachTask
from sim.rollout import RolloutConfig, run_episode

PINNED = {
    # seed: (success, control steps, final error [m], rounded as the report rounds it)
    1_000_000: (True, 95, 0.01879),
    1_000_003: (True, 50, 0.01989),
    1_000_006: (False, 250, 0.15659),
}


@pytest.mark.parametrize("seed", sorted(PINNED))
def test_shipped_model_outcome_is_pinned(seed: int) -> None:
    task = ArmReachTask()
    scene = task.scene(seed)
    stage = task.stage(scene)
    res = run_episode(scene, stage.pfnn(), RolloutConfig(), stage=stage)
    s = res.summary()
    assert (s["success"], s["steps"], s["final_error_m"]) == PINNED[seed]


QUADRUPED_PINNED = {
    # seed: (success, control steps, final error [m]) from the shipped quadruped model
    1_000_003: (True, 712, 0.14857),
    1_000_017: (True, 1057, 0.14713),
}


BIPED_PINNED = {
    # seed: (success, control steps, final error [m]) from the shipped biped model
    1_000_004: (True, 998, 0.14846),
}


@pytest.mark.parametrize(
    ("robot", "seed"),
    [("quadruped", s) for s in sorted(QUADRUPED_PINNED)]
    + [("biped", s) for s in sorted(BIPED_PINNED)],
)
def test_shipped_legged_outcome_is_pinned(robot: str, seed: int) -> None:
    from sim.task import task_for

    pinned = {"quadruped": QUADRUPED_PINNED, "biped": BIPED_PINNED}[robot]
    task = task_for(robot)
    scene = task.scene(seed)
    stage = task.stage(scene)
    res = run_episode(scene, stage.pfnn(), task.rollout_config(), stage=stage)
    s = res.summary()
    assert (s["success"], s["steps"], s["final_error_m"]) == pinned[seed]
    assert not s["fell"]
