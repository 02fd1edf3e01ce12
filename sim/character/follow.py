"""A robot following a mocap character: the character's run retargeted onto the robot with the
replay's IK and maps, every frame, kinematically.

The run becomes a clip of the character's skeleton (:func:`robopfnn.motion.character_clip.
run_clip`: positions as predicted, rotations estimated from them, contacts where predicted)
and goes through the same pipeline as a mocap clip (:func:`sim.replay.pipeline.retarget_clip`
with the skeleton's shipped map: stance feet pinned, servo ranges and speeds, balance of a
legged robot), so what the replay reports and draws (kinematic metrics, the side-by-side video
of skeleton and robot) holds for it too.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from robopfnn.motion.character_clip import run_clip
from robopfnn.motion.character_run import CharacterRun
from robopfnn.motion.character_spec import CharacterSpec
from robopfnn.motion.clip import Clip
from sim.replay.maps import load_map, replay_model
from sim.replay.pipeline import RetargetedClip, retarget_clip


def follow(
    run: CharacterRun,
    spec: CharacterSpec,
    robot: str,
    joint_speeds: Mapping[str, float],
    map_path: str | Path,
    progress: bool = False,
) -> tuple[RetargetedClip, Clip, Path]:
    """The robot's retargeted poses of ``run``, the clip they came from and the map used.

    Args:
        run: What the character did.
        spec: Its spec.
        robot: The robot to follow it.
        joint_speeds: The robot's highest joint speeds [rad/s] by joint name.
        map_path: The retarget map of the character's skeleton onto the robot.
        progress: Show the retargeting's progress bar.
    """
    clip = run_clip(run, spec)
    path = Path(map_path)
    rmap = load_map(path)
    model = replay_model(robot, rmap)
    rc = retarget_clip(clip, robot, model, rmap, joint_speeds, progress=progress)
    return rc, clip, path
