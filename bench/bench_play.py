"""Headroom of the live ``play`` loop: what one control step costs against its period.

Runs :func:`sim.steer.run_commands` as ``robopfnn play`` does in the viewer — the PFNN (or
``--expert``) steered by a keyboard source whose keys arrive through
:class:`sim.play.ViewerSession` (key queue, overlay text with the measured speed, the viewer's
``sync``) — against a stand-in for ``mujoco.viewer.launch_passive``'s handle, so that what is
timed is the loop's own work on its thread: poll, the command's trajectory blend, features,
PFNN, physics, judge and the overlay. (The real viewer renders on a thread of its own; under
``LIBGL_ALWAYS_SOFTWARE`` that rendering competes for cores, which is why the headroom on one
core is the figure.) Real-time pacing is off, so the loop runs as fast as it computes; a key
press every 2 s steps the command (up, left, right, space, ...). Headroom = control period /
mean wall time per step; the target is >= 3x on one core.

    OMP_NUM_THREADS=1 python bench/bench_play.py [--robot quadruped] [--seconds 60] [--expert]
        [--clock wall|cpu]
"""

from __future__ import annotations

import argparse
import json
import os
import time
from contextlib import nullcontext
from typing import Any

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np
from hil_harness import cpu_model  # beside this script

from robopfnn.command.sources import KEY_LEFT, KEY_RIGHT, KEY_SPACE, KEY_UP, KeyboardSource
from sim.play import ViewerSession
from sim.registry import task_for
from sim.steer import run_commands

KEYS = (KEY_UP, KEY_UP, KEY_LEFT, KEY_RIGHT, KEY_RIGHT, KEY_LEFT, KEY_SPACE, KEY_UP)


class _Handle:
    """The passive viewer's handle as the session uses it, drawing nothing."""

    def lock(self) -> Any:
        return nullcontext()

    def set_texts(self, texts: Any) -> None:
        self.texts = texts

    def sync(self) -> None:
        pass

    def is_running(self) -> bool:
        return True

    def close(self) -> None:
        pass


def run(robot: str, seconds: float, expert: bool, clock: str) -> dict[str, Any]:
    now = time.thread_time if clock == "cpu" else time.perf_counter
    task = task_for(robot)
    stage: Any = task.stage(task.command_scene(0))
    settings = task.rollout_config().settings()
    policy = stage.expert(settings) if expert else stage.pfnn()
    keys = KeyboardSource(stage.command_ranges())
    session = ViewerSession(keys, stage.spec.base_body, policy, realtime=False,
                            launch=lambda m, d, key_callback: _Handle())  # fmt: skip
    every = round(2.0 / settings.control_period_s)
    steps: list[float] = []
    last = [now()]

    def frame(model: Any, data: Any) -> None:
        t = now()
        steps.append(t - last[0])
        last[0] = t
        k = len(steps)
        if k % every == 0:
            session._keys.put(KEYS[(k // every) % len(KEYS)])
        session.frame(model, data)

    run_ = run_commands(stage, policy, keys, settings, seconds, on_frame=frame,
                        on_command=session.command, stop_on_fall=False)  # fmt: skip
    per = np.array(steps[2:])  # after reset and the first step
    dt = settings.control_period_s
    return {
        "robot": robot,
        "controller": "expert" if expert else "pfnn",
        "clock": clock,
        "control_period_s": dt,
        "steps": len(per),
        "sim_s": round(float(run_.t[-1]), 2),
        "ms_per_step_mean": round(1e3 * float(per.mean()), 3),
        "ms_per_step_p99": round(1e3 * float(np.percentile(per, 99)), 3),
        "headroom_mean": round(dt / float(per.mean()), 1),
        "headroom_p99": round(dt / float(np.percentile(per, 99)), 1),
        "fell": bool(run_.fell.any()),
    }



def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--robot", default="quadruped")
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--expert", action="store_true")
    ap.add_argument("--clock", choices=("wall", "cpu"), default="wall")
    args = ap.parse_args()
    import mujoco

    res = run(args.robot, args.seconds, args.expert, args.clock)
    res.update(cpu=cpu_model(), mujoco=mujoco.__version__, numpy=np.__version__,
               omp_threads=os.environ.get("OMP_NUM_THREADS"))  # fmt: skip
    print(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
