"""A character's runtime settings chosen on validation timelines, and kept in its model file.

How much of the network's own predicted pose is fed back each frame (``joint_smooth``, the
demo's 0.5; the rest is the last pose carried on by the predicted velocities) decides whether
a character stays stable: on the shared dog at 0.5 the whole body rises off the floor within a
second (its predicted positions climb while its velocities point down), at 0.1 it walks on the
floor; the human follows speed about as well at any share. :func:`tune_runtime` runs the
character over seeded random command timelines for each candidate and keeps the one with the
fewest diverged runs, then the lowest median speed error; :func:`with_runtime` writes it into
the model (``train_config["character"]["runtime"]``), where
:func:`robopfnn.motion.character_spec.character_spec` reads it as the character's default.
"""

from __future__ import annotations

import copy
from dataclasses import replace
from typing import Any

import numpy as np

from robopfnn.command.sources import random_timeline
from robopfnn.motion.character import Character, CharacterConfig
from robopfnn.motion.character_run import judge_run, run_character
from robopfnn.motion.character_spec import character_spec
from robopfnn.pfnn.modelfile import PFNNModel

JOINT_SMOOTH_CHOICES = (0.1, 0.2, 0.3, 0.5)
"""The shares of the predicted pose :func:`tune_runtime` tries."""


def tune_runtime(
    model: PFNNModel, seeds: range, seconds: float = 20.0,
    choices: tuple[float, ...] = JOINT_SMOOTH_CHOICES,
) -> tuple[dict[str, float], list[dict[str, Any]]]:  # fmt: skip
    """The best ``{"joint_smooth": share}`` over ``seeds`` (random timelines of ``seconds``)
    and a row per candidate (share, diverged runs, median speed and turn-rate error)."""
    spec = character_spec(model)
    rows = []
    for share in choices:
        cfg = replace(CharacterConfig(), joint_smooth=share)
        runs = []
        for s in seeds:
            src = random_timeline(spec.ranges, np.random.default_rng(s), seconds)
            run = run_character(Character(model, cfg, spec), src, seconds)
            runs.append(judge_run(run, spec))
        speed = _values(runs, "speed_error_median_mps")
        turn = _values(runs, "yaw_rate_error_median_radps")
        rows.append({
            "joint_smooth": share,
            "diverged": sum(bool(r["diverged"]) for r in runs),
            "speed_error_median_mps": float(np.median(speed)) if speed else float("inf"),
            "yaw_rate_error_median_radps": float(np.median(turn)) if turn else float("inf"),
        })  # fmt: skip
    best = min(rows, key=lambda r: (r["diverged"], r["speed_error_median_mps"]))
    return {"joint_smooth": float(best["joint_smooth"])}, rows


def _values(runs: list[dict[str, Any]], key: str) -> list[float]:
    return [float(r[key]) for r in runs if r[key] is not None]


def with_runtime(model: PFNNModel, runtime: dict[str, float], note: str = "") -> PFNNModel:
    """``model`` with ``runtime`` as its character's default settings (and how they were
    chosen, ``note``)."""
    config = copy.deepcopy(dict(model.train_config))
    character = dict(config.get("character", {}))
    character["runtime"] = dict(runtime)
    if note:
        character["runtime_chosen"] = note
    config["character"] = character
    return replace(model, train_config=config)
