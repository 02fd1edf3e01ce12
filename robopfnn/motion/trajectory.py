"""Root trajectories: facing directions, PFNN trajectory samples, the root frame. Pure numpy.

The PFNN sees a trajectory of 12 samples spanning about 1 s of past and 1 s of future (the
original takes every 10th frame at 60 fps: offsets -60, -50, ..., +50), each as a position and a
facing direction on the ground expressed in the *current* root frame. These functions are shared
by mocap features and by simulated demonstrations, so they take plain arrays:

- ground positions / directions as ``(F, 2)`` in a right-handed ground chart ``(u, v)`` whose up
  axis is ``u × v`` (for a Y-up clip, ``(z, x)``; for a Z-up MuJoCo world, ``(x, y)``);
- local coordinates are ``(forward, left)``: forward along the facing direction, left 90°
  counter-clockwise from it seen from above.
"""

from __future__ import annotations

import numpy as np

from robopfnn.geometry import wrap_angles


def sample_offsets(fps: float, n_samples: int = 12, window_s: float = 1.0) -> np.ndarray:
    """Frame offsets of the trajectory samples, ``(n_samples,)`` ints.

    Sample ``i`` sits at ``(i - n_samples // 2) * step`` frames with ``step`` the whole number
    of frames nearest to ``window_s * fps / (n_samples // 2)``: at 60 fps and 12 samples,
    ``-60, -50, ..., 0, ..., +50`` as in the original PFNN; at 30 fps ``-30, -25, ..., +25``.
    """
    half = n_samples // 2
    if n_samples < 2 or half < 1:
        raise ValueError(f"need at least 2 trajectory samples, got {n_samples}")
    step = max(1, round(window_s * fps / half))
    return (np.arange(n_samples) - half) * step


def left_of(direction: np.ndarray) -> np.ndarray:
    """Ground direction(s) ``(..., 2)`` rotated 90° counter-clockwise (to the left)."""
    return np.stack([-direction[..., 1], direction[..., 0]], axis=-1)


def normalize(v: np.ndarray, eps: float = 1e-12) -> np.ndarray:
    """``v / |v|`` along the last axis (zero vectors stay zero)."""
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.maximum(n, eps)


def to_local(vectors: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """Express ground vectors in the frame of ``direction``.

    Args:
        vectors: ``(..., 2)`` ground vectors (already relative to the frame origin).
        direction: Unit facing direction(s), broadcastable to ``vectors``.

    Returns:
        ``(..., 2)`` as ``(forward, left)`` components.
    """
    fwd = np.sum(vectors * direction, axis=-1)
    left = np.sum(vectors * left_of(direction), axis=-1)
    return np.stack([fwd, left], axis=-1)


def local_trajectory(
    positions: np.ndarray,
    directions: np.ndarray,
    frames: np.ndarray,
    offsets: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Trajectory samples around each frame in that frame's root frame.

    Args:
        positions: Root ground positions ``(F, 2)``.
        directions: Unit facing directions ``(F, 2)``.
        frames: Frames to build samples for, ``(N,)`` ints.
        offsets: Sample offsets in frames, ``(S,)`` (see :func:`sample_offsets`); sample indices
            outside the clip are clamped to its ends.

    Returns:
        Positions ``(N, S, 2)`` [units of ``positions``] and directions ``(N, S, 2)``, both
        ``(forward, left)``.
    """
    frames = np.asarray(frames, dtype=np.int64)
    idx = np.clip(frames[:, None] + offsets[None, :], 0, len(positions) - 1)  # (N, S)
    origin = positions[frames][:, None, :]
    d0 = directions[frames][:, None, :]
    pos = to_local(positions[idx] - origin, d0)
    dirs = to_local(directions[idx], d0)
    return pos, dirs


def yaw(direction: np.ndarray) -> np.ndarray:
    """Heading angle [rad] of ground directions ``(..., 2)``: ``atan2(v, u)``."""
    return np.arctan2(direction[..., 1], direction[..., 0])


def root_motion(positions: np.ndarray, directions: np.ndarray, frames: np.ndarray) -> np.ndarray:
    """Root displacement from each frame to the next, in the current root frame.

    Returns ``(N, 3)``: forward and left displacement [units of ``positions``] and the change of
    heading [rad], counter-clockwise positive.
    """
    frames = np.asarray(frames, dtype=np.int64)
    d0 = directions[frames]
    step = to_local(positions[frames + 1] - positions[frames], d0)
    dyaw = wrap_angles(yaw(directions[frames + 1]) - yaw(d0))
    return np.concatenate([step, dyaw[:, None]], axis=1)


def gaussian_smooth(x: np.ndarray, sigma: float, axis: int = 0) -> np.ndarray:
    """Gaussian filter along ``axis`` with standard deviation ``sigma`` [samples], edges held."""
    if sigma <= 0:
        return x.copy()
    radius = max(1, int(np.ceil(3 * sigma)))
    k = np.exp(-0.5 * (np.arange(-radius, radius + 1) / sigma) ** 2)
    k /= k.sum()
    xm = np.moveaxis(x, axis, 0)
    pad = np.concatenate([np.repeat(xm[:1], radius, 0), xm, np.repeat(xm[-1:], radius, 0)], 0)
    win = np.lib.stride_tricks.sliding_window_view(pad, len(k), axis=0)  # (F, ..., K)
    out = win @ k
    return np.moveaxis(out, 0, axis)


def facing_from_pairs(
    left: np.ndarray, right: np.ndarray, up: np.ndarray, smooth_frames: float = 0.0
) -> np.ndarray:
    """Facing direction of a body from left/right landmark pairs (hips, shoulders).

    ``across = mean(left - right)`` over the pairs, made horizontal; ``forward = across × up``
    (for a Y-up body facing +z, left is +x and ``x × y = z``).

    Args:
        left: ``(F, P, 3)`` positions of the left landmarks.
        right: ``(F, P, 3)`` positions of their right partners.
        up: Unit up vector ``(3,)``.
        smooth_frames: Gaussian smoothing of ``across`` over time, sigma in frames.

    Returns:
        Unit horizontal forward directions ``(F, 3)``.
    """
    across = np.mean(left - right, axis=1)
    across = across - np.outer(across @ up, up)
    across = gaussian_smooth(across, smooth_frames)
    return normalize(np.cross(across, up))


def to_root_frame(vectors: np.ndarray, forward: np.ndarray, up: np.ndarray) -> np.ndarray:
    """3-D vectors in the root frame ``(forward, left, up)`` (x forward, y left, z up).

    Args:
        vectors: ``(F, J, 3)`` world vectors (subtract the root position first for points).
        forward: ``(F, 3)`` unit horizontal facing.
        up: ``(3,)`` unit up vector.
    """
    left = np.cross(up, forward)  # (F, 3)
    return np.stack(
        [
            np.einsum("fjk,fk->fj", vectors, forward),
            np.einsum("fjk,fk->fj", vectors, left),
            vectors @ up,
        ],
        axis=-1,
    )
