"""Datagen configuration, data aggregation and the PFNN->expert handover."""

from __future__ import annotations

import numpy as np
import pytest

from robopfnn.controller import ArmObservation, arm_input_layout, arm_output_layout
from robopfnn.dataset import Dataset
from robopfnn.errors import ConfigError
from sim.aggregation.handover import HandoverPolicy
from sim.aggregation.relabel import RelabelPolicy
from sim.arm.task import episode_rows
from sim.datagen import EVAL_SEED_BASE, DatagenConfig, merge, resolve


def _ds(n: int, robot: str = "arm", seed0: int = 0) -> Dataset:
    lay_in, lay_out = arm_input_layout(7, 9), arm_output_layout(7)
    rng = np.random.default_rng(n)
    return Dataset(
        X=rng.normal(size=(n, lay_in.size)).astype(np.float32),
        Y=rng.normal(size=(n, lay_out.size)).astype(np.float32),
        P=np.zeros(n, np.float32),
        input_layout=lay_in,
        output_layout=lay_out,
        meta={"robot": robot, "joint_names": ["j"] * 7, "control_period_s": 0.04},
        episode=np.arange(n, dtype=np.int64) // 2 + seed0,
    )


def test_training_seeds_stay_below_evaluation_seeds() -> None:
    DatagenConfig(episodes=10, seed=EVAL_SEED_BASE - 10)
    with pytest.raises(ConfigError, match="held out for evaluation"):
        DatagenConfig(episodes=10, seed=EVAL_SEED_BASE - 5)
    with pytest.raises(ConfigError, match="no task for robot 'hexapod'"):
        resolve(DatagenConfig(robot="hexapod"))
    with pytest.raises(ConfigError, match="supports aggregation relabel, not 'recover'"):
        resolve(DatagenConfig(robot="quadruped", handover_model="m.npz", aggregation="recover"))


def test_merge_keeps_rows_and_distinct_episodes() -> None:
    a, b = _ds(6), _ds(4)
    m = merge(a, b)
    np.testing.assert_array_equal(m.X, np.concatenate([a.X, b.X]))
    assert m.episode is not None
    assert len(np.unique(m.episode)) == len(np.unique(a.episode)) + len(np.unique(b.episode))
    with pytest.raises(ConfigError, match="robot differs"):
        merge(a, _ds(4, robot="biped"))


class _Cfg:
    max_speed = 0.15
    max_accel = 0.6
    stuck_window_s = 0.2
    stuck_progress_m = 0.01


class _Counter:
    """A stand-in policy (PFNN or restartable expert) answering a constant target."""

    dt = 0.04
    limits = _Cfg()
    stuck_window = 5  # 0.2 s at 0.04 s
    stuck_steps: tuple[int, ...] = ()
    fallbacks = 0

    def __init__(self, value: float) -> None:
        self.value = value
        self.calls = 0
        self.phase = 1.5
        self.reset_at: list[tuple[np.ndarray, np.ndarray | None, float]] = []

    def reset(self, obs: object) -> None:
        pass

    def restart(
        self, obs: _Obs, q_target: np.ndarray | None, speed: float, phase: float | None = None
    ) -> None:
        self.reset_at.append((obs.q, q_target, speed))

    def act(self, obs: object) -> np.ndarray:
        self.calls += 1
        return np.full(2, self.value)


class _Obs:
    """What a strategy reads of an observation (:class:`sim.aggregation.base.Tracked`)."""

    def __init__(self, q: np.ndarray, clearance: float = 0.2, error: float = 0.1) -> None:
        self.q = q
        self.point = np.array([0.002 * q[0] / 0.1, 0.0, 0.0])  # 2 mm per step
        self.clearance_m = clearance
        self.goal_error_m = error


def test_handover_switches_once_and_restarts_the_expert_from_measurement() -> None:
    pfnn, expert = _Counter(1.0), _Counter(2.0)
    pol = HandoverPolicy(pfnn, expert, switch_step=3)
    pol.reset(_Obs(np.zeros(2)))
    outs = [pol.act(_Obs(np.full(2, 0.1 * k)))[0] for k in range(6)]
    assert outs == [1.0, 1.0, 1.0, 2.0, 2.0, 2.0]
    assert pfnn.calls == 3 and expert.calls == 3
    assert len(expert.reset_at) == 1
    q, q_target, speed = expert.reset_at[0]
    np.testing.assert_allclose(q, [0.3, 0.3])
    # the expert continues from the PFNN's last command and the measured speed
    np.testing.assert_allclose(q_target, [1.0, 1.0])
    assert speed == pytest.approx(0.002 / 0.04)
    assert pol.phase_at_switch == 1.5


def test_handover_comes_early_when_a_link_gets_close_but_not_before_min_step() -> None:
    # clearance drops below 2.5 cm at steps 1 (before min_step) and 4; the switch is at 4
    clear = [0.2, 0.01, 0.2, 0.2, 0.02, 0.2, 0.2, 0.2]
    pfnn, expert = _Counter(1.0), _Counter(2.0)
    pol = HandoverPolicy(pfnn, expert, switch_step=6, clearance_m=0.025, min_step=2)
    pol.reset(_Obs(np.zeros(2)))
    outs = [pol.act(_Obs(np.full(2, 0.1 * k), c))[0] for k, c in enumerate(clear)]
    assert outs == [1.0] * 4 + [2.0] * 4
    assert pol.switch_step == 4 and len(expert.reset_at) == 1
    # without the clearance rule the random step stands
    pol = HandoverPolicy(_Counter(1.0), _Counter(2.0), switch_step=6)
    pol.reset(_Obs(np.zeros(2)))
    outs = [pol.act(_Obs(np.full(2, 0.1 * k), c))[0] for k, c in enumerate(clear)]
    assert outs == [1.0] * 6 + [2.0] * 2
    with pytest.raises(ConfigError, match="handover_clearance_m"):
        DatagenConfig(handover_clearance_m=-0.01)


def _steps(n: int) -> list[ArmObservation]:
    """Observations of an arm moving 0.1 rad per joint and 1 cm up per step (7 joints, 9 links)."""
    return [
        ArmObservation(
            q=np.full(7, 0.1 * k),
            dq=np.zeros(7),
            ee_pos=np.array([0.2, 0.0, 0.1 + 0.01 * k]),
            goal_offset=np.array([0.0, 0.0, 0.05]),
            obst_dist=np.full(9, 0.2),
            obst_dir=np.zeros((9, 3)),
        )
        for k in range(n)
    ]


def test_episode_rows_label_targets_relative_to_measurement() -> None:
    obs = _steps(4)
    targets = [o.q + 0.05 for o in obs]
    from robopfnn.controller import ArmFeatureConfig

    X, Y, P = episode_rows(obs, targets, 0.04, 9, ArmFeatureConfig())
    np.testing.assert_allclose(Y[:, :7], 0.05, atol=1e-6)
    np.testing.assert_allclose(Y[:, 7], 2 * np.pi / 4, rtol=1e-6)
    np.testing.assert_allclose(P, 2 * np.pi * np.arange(4) / 4, rtol=1e-6)
    np.testing.assert_allclose(X[:, :7], np.stack([o.q for o in obs]), atol=1e-6)
    last = X[:, arm_input_layout(7, 9).slice("last_target")]
    np.testing.assert_allclose(last[0], 0.0)  # at rest: target == measured angle
    # row k sees target k-1 (q_{k-1} + 0.05) relative to q_k (q_{k-1} + 0.1)
    np.testing.assert_allclose(last[1:], -0.05, atol=1e-6)


def test_episode_rows_carry_the_scenes_goal_posture() -> None:
    from robopfnn.controller import ArmFeatureConfig
    from sim.arm.scenes import SceneConfig, scene_from_seed
    from sim.datagen import run_datagen_episode

    assert not resolve(DatagenConfig()).features.goal_posture
    cfg = DatagenConfig(
        episodes=1, seed=5, features=ArmFeatureConfig(guide="field", goal_posture=True)
    )
    out = run_datagen_episode(5, cfg)
    assert out.ok and out.X is not None
    scene = scene_from_seed("arm", 5, SceneConfig(start_noise_rad=cfg.start_noise_rad))
    from sim.arm.features import arm_feature_spec
    from sim.scene import compile_scene

    n_links = arm_feature_spec(compile_scene(scene)).n_links
    lay = arm_input_layout(7, n_links, cfg.features)
    assert lay.size == out.X.shape[1]
    sl = lay.slices()
    gap = out.X[:, sl["goal_posture"]] + out.X[:, sl["q"]]  # (q_goal - q) + q
    np.testing.assert_allclose(gap, np.tile(scene.q_goal, (len(gap), 1)), atol=1e-5)


def test_link_jacobian_rows_hold_the_distance_gradients() -> None:
    from robopfnn.controller import ArmFeatureConfig
    from sim.datagen import run_datagen_episode

    feats = ArmFeatureConfig(guide="field", link_jacobian=True)
    out = run_datagen_episode(3, DatagenConfig(episodes=1, seed=3, features=feats))
    assert out.ok and out.X is not None
    lay = arm_input_layout(7, 7, feats)
    assert lay.size == out.X.shape[1]
    jac = out.X[:, lay.slices()["obst_jac"]].reshape(len(out.X), 7, 7)
    dist = out.X[:, lay.slices()["obst_dist"]]
    # rows are zero exactly for links out of the feature range, and bounded by the arm's reach
    np.testing.assert_array_equal(np.abs(jac).sum(axis=2) == 0, dist >= 0.25)
    assert 0 < np.abs(jac).max() < 0.5


def test_the_experts_tuning_reaches_the_episodes() -> None:
    from sim.arm.expert import ExpertConfig
    from sim.datagen import run_datagen_episode

    # seed 3's scene has obstacles near the route: with and without the soft clearance task
    # the expert moves differently, and the default is the task switched on
    assert resolve(DatagenConfig()).expert.clearance_cost > 0
    on = run_datagen_episode(3, DatagenConfig(episodes=1, seed=3))
    off = run_datagen_episode(
        3, DatagenConfig(episodes=1, seed=3, expert=ExpertConfig(clearance_cost=0))
    )
    assert on.ok and off.ok and on.Y is not None and off.Y is not None
    n = min(len(on.Y), len(off.Y))
    assert not np.allclose(on.Y[:n], off.Y[:n])


class _Phased(_Counter):
    def act(self, obs: object) -> np.ndarray:
        self.phase = (self.phase + 0.5) % (2 * np.pi)
        return super().act(obs)


def test_relabel_executes_the_pfnn_and_labels_every_step_with_the_expert() -> None:

    pfnn, expert = _Phased(1.0), _Counter(2.0)
    pfnn.phase = 5.5
    pol = RelabelPolicy(pfnn, expert)
    pol.reset(_Obs(np.zeros(2)))
    outs = [pol.act(_Obs(np.full(2, 0.1 * k)))[0] for k in range(4)]
    assert outs == [1.0] * 4 and pfnn.calls == 4 and expert.calls == 4
    np.testing.assert_allclose(np.array(pol.labels), 2.0)
    # restarted every step from the measurement and the PFNN's previous command, at the
    # measured speed (0.05 m/s) or the expert's own ramp from rest (0.024 m/s per step)
    assert len(expert.reset_at) == 4
    assert expert.reset_at[0][1] is None and expert.reset_at[0][2] == 0.0
    for k, (q, q_target, speed) in enumerate(expert.reset_at[1:], start=1):
        np.testing.assert_allclose(q, np.full(2, 0.1 * k))
        np.testing.assert_allclose(q_target, [1.0, 1.0])
        assert speed == pytest.approx(max(0.002 / 0.04, k * 0.6 * 0.04))
    # the PFNN's own phase and increment, across the wrap at 2 pi
    np.testing.assert_allclose(pol.phases[:2], [5.5, 6.0])
    np.testing.assert_allclose(pol.phase_deltas, 0.5)
    # a stalled arm (no motion) is still relabelled at the speed the ramp has reached
    pol.reset(_Obs(np.zeros(2)))
    expert.reset_at.clear()
    for _ in range(10):
        pol.act(_Obs(np.zeros(2)))
    assert [s for _, _, s in expert.reset_at][-3:] == pytest.approx([0.15] * 3)
    with pytest.raises(ConfigError, match="needs a handover_model"):
        DatagenConfig(aggregation="relabel")
    with pytest.raises(ConfigError, match="aggregation='dagger', must be one of"):
        DatagenConfig(aggregation="dagger", handover_model="m.npz")


def test_a_mixture_executes_the_pfnn_moved_towards_the_expert() -> None:
    """DAgger's mixture: with beta 0.25 the executed target is a quarter of the way from the
    PFNN's (1.0) to the expert's label (2.0); the label stays the expert's and the expert
    restarts from what was executed."""
    pfnn, expert = _Phased(1.0), _Counter(2.0)
    pol = RelabelPolicy(pfnn, expert, beta=0.25)
    pol.reset(_Obs(np.zeros(2)))
    outs = [pol.act(_Obs(np.full(2, 0.1 * k))) for k in range(3)]
    np.testing.assert_allclose(outs, 1.25)
    np.testing.assert_allclose(np.array(pol.labels), 2.0)
    np.testing.assert_allclose(expert.reset_at[-1][1], [1.25, 1.25])
    np.testing.assert_allclose(pol.phase_deltas, 0.5)  # the PFNN's phase runs on its own
    for bad in (-0.1, 1.0):
        with pytest.raises(ConfigError, match="beta"):
            RelabelPolicy(pfnn, expert, beta=bad)
    with pytest.raises(ConfigError, match="mix_beta"):
        DatagenConfig(mix_beta=0.5)  # no PFNN to mix
    with pytest.raises(ConfigError, match="mix_beta"):
        DatagenConfig(mix_beta=0.5, handover_model="m.npz")  # the handover has no mixture
    assert DatagenConfig(mix_beta=0.5, handover_model="m.npz", aggregation="relabel").mix_beta


def test_relabelled_rows_hold_the_commanded_target_as_the_last_target() -> None:
    from robopfnn.controller import ArmFeatureConfig

    obs = _steps(3)
    labels = [o.q + 0.05 for o in obs]
    sent = [o.q + 0.02 for o in obs]
    X, Y, _ = episode_rows(obs, labels, 0.04, 9, ArmFeatureConfig(), commanded=sent)
    sl = arm_input_layout(7, 9).slices()["last_target"]
    np.testing.assert_allclose(Y[:, :7], 0.05, atol=1e-6)
    np.testing.assert_allclose(X[0, sl], 0.0)  # at rest before the first command
    # the next input holds what was sent (q_k + 0.02), relative to the next angle q_k + 0.1
    np.testing.assert_allclose(X[1:, sl], 0.02 - 0.1, atol=1e-6)


def test_recover_lets_the_expert_drive_on_from_where_the_pfnn_stalled() -> None:

    pfnn, expert = _Phased(1.0), _Counter(2.0)
    pol = RelabelPolicy(pfnn, expert, recover=True)
    assert pol.window == 5  # the expert's stuck window: 0.2 s at 0.04 s
    pol.reset(_Obs(np.zeros(2)))
    # 3 cm closer per step for 4 steps, then stalled at 10 cm
    errors = [0.22, 0.19, 0.16, 0.13] + [0.1] * 8
    outs = [pol.act(_Obs(np.full(2, 0.1 * k), error=e))[0] for k, e in enumerate(errors)]
    # no progress over the window for the first time at step 9 (0.1 - 0.1 < 1 cm): from
    # there the expert drives on from its restart at that step, no longer restarted
    assert pol.switch_step == 9
    assert outs == [1.0] * 9 + [2.0] * 3 and pfnn.calls == 9 and expert.calls == 12
    assert len(expert.reset_at) == 10
    np.testing.assert_allclose(expert.reset_at[-1][1], [1.0, 1.0])  # from the PFNN's command
    np.testing.assert_allclose(np.array(pol.labels), 2.0)
    assert len(pol.phases) == len(pol.phase_deltas) == 12 and pol.phase_deltas[9:] == [0.0] * 3
    # a stall nearer the goal than the success tolerance is no stall, nor is slow progress
    for errs in ([0.015] * 12, list(np.linspace(0.3, 0.1, 12))):
        pol = RelabelPolicy(_Phased(1.0), _Counter(2.0), recover=True)
        pol.reset(_Obs(np.zeros(2)))
        for k, e in enumerate(errs):
            pol.act(_Obs(np.full(2, 0.1 * k), error=e))
        assert pol.switch_step is None
    with pytest.raises(ConfigError, match="'recover' needs a handover_model"):
        DatagenConfig(aggregation="recover")


def test_a_styled_legged_episode_walks_and_records_its_drawn_style() -> None:
    from sim.datagen import run_datagen_episode
    from sim.legged.styles import robot_styles
    from sim.registry import task_for
    from sim.task import draw_style

    names = ("trot-slow", "walk-slow")
    cfg = resolve(DatagenConfig(robot="quadruped", episodes=1, styles=",".join(names)))
    seed = next(s for s in range(20) if draw_style(names, s) == "walk-slow")
    oc = run_datagen_episode(seed, cfg)
    assert oc.ok, oc.reason
    assert oc.summary["style"] == "walk-slow"
    lay_in, lay_out = task_for("quadruped").layouts(cfg.features)
    assert oc.X is not None
    w = oc.X[:, lay_in.slice("traj_style")].reshape(len(oc.X), cfg.features.n_samples, -1)
    col = [s.name for s in robot_styles("quadruped")].index("walk-slow")
    assert np.all(w[:, :, col] == 1.0) and np.all(w.sum(axis=2) == 1.0)
    # the walk's phase step: one 1.2 s cycle at 50 Hz is 60 steps
    dp = oc.Y[:, lay_out.slice("phase_delta")]
    assert np.median(dp) == pytest.approx(2 * np.pi * 0.02 / 1.2, rel=1e-5)


def test_a_user_goal_share_runs_that_share_of_the_episodes_on_users_goals() -> None:
    """--user-goal-share: the episodes it draws run on Task.user_goal_scene (the goal spread
    over the workspace, not the task's own draw), the others on the seed's own scene."""
    from sim.datagen import episode_scene, is_user_goal_episode
    from sim.registry import task_for

    task = task_for("arm")
    cfg = resolve(DatagenConfig(episodes=1, user_goal_share=0.5))
    drawn = [s for s in range(200) if is_user_goal_episode(cfg, s)]
    assert 70 < len(drawn) < 130
    seed, own = drawn[0], next(s for s in range(200) if s not in drawn)
    assert episode_scene(task, cfg, seed) == task.user_goal_scene(seed)
    assert episode_scene(task, cfg, own) == task.scene(own, start_noise_rad=cfg.start_noise_rad)
    assert task.user_goal_scene(seed) != task.scene(seed)
    with pytest.raises(ConfigError, match="--user-goal-share"):
        resolve(DatagenConfig(user_goal_share=0.5, scene="course.toml"))


def test_user_goals_cover_the_goal_region_and_reproduce_from_their_seed() -> None:
    """The arm's user goals fill its workspace shell by area and all round the base, a legged
    robot's lie 1.5-4 m from the start among 3-5 obstacles; a seed gives its scene back."""
    from sim.registry import task_for

    arm = task_for("arm")
    goals = np.array([arm.user_goal_scene(s).goal for s in range(60)])
    r = np.hypot(goals[:, 0], goals[:, 1])
    assert r.min() >= 0.12 - 1e-4 and r.max() <= 0.32 + 1e-4
    assert goals[:, 2].min() >= 0.06 - 1e-4 and goals[:, 2].max() <= 0.35 + 1e-4
    # uniform by area: the median radius is sqrt((0.12^2 + 0.32^2) / 2) = 0.242 m
    assert abs(np.median(r) - 0.242) < 0.03
    assert (np.arctan2(goals[:, 1], goals[:, 0]) < -np.pi / 2).any()  # behind the base too
    assert arm.user_goal_scene(7) == arm.user_goal_scene(7)
    quad = task_for("quadruped")
    for s in range(3):
        sc = quad.user_goal_scene(s)
        d = np.hypot(sc.goal[0] - sc.start[0], sc.goal[1] - sc.start[1])
        assert 1.5 - 1e-3 <= d <= 4.0 + 1e-3 and 3 <= len(sc.obstacles) <= 5
