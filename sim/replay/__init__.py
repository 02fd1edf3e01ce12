"""Mocap replay on the robots: retarget a BVH clip by IK and play it in sim and on the rig.

One concept per module: :mod:`~sim.replay.maps` (which mocap joints drive which robot frames,
as data files), :mod:`~sim.replay.robot_frames` (the robot's geometry at home),
:mod:`~sim.replay.targets` (per-frame targets: heading, scales, ground, stance locks),
:mod:`~sim.replay.retarget` (two-stage mink IK with self-collision and velocity limits),
:mod:`~sim.replay.timing` (time stretching at the servos' speeds), :mod:`~sim.replay.pipeline`
(all of it for one clip), :mod:`~sim.replay.metrics`, :mod:`~sim.replay.playback` (sampled,
dynamic), :mod:`~sim.replay.support` (support polygon, centres of mass and pressure),
:mod:`~sim.replay.trace` (what happens step by step in physics), :mod:`~sim.replay.balance`
(tilt and gyro feedback on the stance legs), :mod:`~sim.replay.video` and
:mod:`~sim.replay.export` (back to the clip format).
"""
