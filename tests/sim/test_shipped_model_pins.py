"""The shipped models' outcomes on a few held-out scenes, pinned.

The figures are those ``robopfnn evaluate`` reports for these seeds (for the arm two successes
and a failure), so a refactoring of the rollout, the task seam or the controller that changes any
episode shows here, not only in a full evaluation. A closed loop is chaotic: a new MuJoCo or numpy
release moves an episode by a few steps, and so does another CPU generation, so each outcome is
held exactly only under the versions and on the CPU it was taken with (``tests/pins.json``) and
within the bands below under any other.
"""

from __future__ import annotations

from typing import Any

import pytest

from sim.registry import task_for
from sim.rollout import run_episode

SEEDS = {
    "arm": (1_000_000, 1_000_003, 1_000_006),
    "quadruped": (1_000_003, 1_000_017),
    "biped": (1_000_004,),
}

BAND = {"final_error_m": 0.03}
REL_BAND = {"steps": 0.1}
"""Under other versions: success, fall and contacts as pinned; the final error within 3 cm and
the control steps within 10 % (MuJoCo 4.0.1 to 4.2.0 moved the quadruped's 1,057-step walk on
scene 1,000,017 by 43 steps, 4 %)."""


@pytest.mark.parametrize(
    ("robot", "seed"), [(robot, seed) for robot, seeds in SEEDS.items() for seed in seeds]
)
def test_shipped_model_outcome_is_pinned(robot: str, seed: int, pins: Any) -> None:
    task = task_for(robot)
    scene = task.scene(seed)
    stage = task.stage(scene)
    s = run_episode(scene, stage.pfnn(), task.rollout_config(), stage=stage).summary()
    outcome = {k: s[k] for k in ("success", "steps", "final_error_m", "collisions")}
    if "fell" in s:
        outcome["fell"] = s["fell"]
    pins.check(f"shipped-{robot}-{seed}", outcome, BAND, REL_BAND)
