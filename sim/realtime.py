"""Holding a live run to real time: sleep off each step's spare time, count the late ones.

A viewer loop computes a control step in a fraction of its period (``bench/bench_play.py``);
:class:`RealTimeClock` sleeps until the wall clock catches up with the simulation, and counts
the steps that came more than ``late_s`` behind (a loaded machine, a slow renderer).
"""

from __future__ import annotations

import time

LATE_S = 0.05
"""How far behind the wall clock a step counts as late [s]."""


class RealTimeClock:
    """Paces simulated time ``t`` [s] to the wall clock from the first :meth:`start`."""

    def __init__(self, late_s: float = LATE_S) -> None:
        self.late_s = late_s
        self.late_steps = 0
        self._t0 = 0.0
        self._sim0 = 0.0

    def start(self, sim_time: float) -> None:
        """Real time begins now, at ``sim_time`` [s]."""
        self._t0, self._sim0 = time.perf_counter(), float(sim_time)

    def pace(self, sim_time: float) -> None:
        """Wait until the wall clock reaches ``sim_time`` [s]; a time before the start (a
        reset) starts the clock again."""
        if sim_time < self._sim0:
            self.start(sim_time)
        ahead = (sim_time - self._sim0) - (time.perf_counter() - self._t0)
        if ahead > 0:
            time.sleep(ahead)
        elif ahead < -self.late_s:
            self.late_steps += 1
