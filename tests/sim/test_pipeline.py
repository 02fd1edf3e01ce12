"""End to end on a tiny budget: datagen -> train -> rollout / deploy / CLI, and CLI errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from robopfnn.cli import main
from robopfnn.dataset import Dataset
from robopfnn.errors import ConfigError
from sim.arm.goals import default_scene, parse_goal, scene_for_goal
from sim.datagen import DatagenConfig, EpisodeOutcome, generate, resolve

KEYS = ("reached", "time_s", "final_error_m", "min_clearance_m", "collisions", "seed")


@pytest.fixture(scope="module")
def tiny_model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from robopfnn.pfnn.modelfile import save_model
    from robopfnn.pfnn.training import TrainConfig, train

    out = tmp_path_factory.mktemp("pipeline")
    ds, outcomes = generate(DatagenConfig(episodes=3, seed=10, workers=1), out / "data")
    assert len(outcomes) == 3
    log = [json.loads(line) for line in (out / "data" / "episodes.jsonl").read_text().splitlines()]
    assert sorted(r["seed"] for r in log) == [10, 11, 12]
    back = Dataset.load(out / "data" / "dataset.npz")
    assert back.n == ds.n > 0
    assert set(np.unique(back.episode)) == {r["seed"] for r in log if r["ok"]}
    assert back.meta["robot"] == "arm" and back.meta["control_period_s"] == 0.04
    # the phase rises from 0 towards 2 pi within every episode, by the recorded increment
    for s in np.unique(back.episode):
        p = back.P[back.episode == s]
        assert p[0] == 0.0 and np.all(np.diff(p) > 0) and p[-1] < 2 * np.pi
        dp = back.Y[back.episode == s][:, back.output_layout.slice("phase_delta")]
        # steps are one increment each, or a whole number of them where a stuck window was cut
        steps = np.diff(p) / dp[:-1, 0]
        np.testing.assert_allclose(steps, np.round(steps), atol=1e-3)
        assert np.all(np.round(steps) >= 1) and np.median(np.round(steps)) == 1
    cfg = TrainConfig(hidden=16, epochs=1, batch_size=64, lr=1e-3, val_fraction=0.0, device="cpu")
    model = train(back, cfg, out / "run")
    path = out / "tiny.npz"
    save_model(model, path)
    return path


def test_rollout_with_a_trained_model(tiny_model: Path, tmp_path: Path) -> None:
    out = tmp_path / "r.json"
    rc = main(["rollout", "--model", str(tiny_model), "--max-time", "0.4", "--json", str(out)])
    assert rc in (0, 1)
    summary = json.loads(out.read_text())
    for k in KEYS:
        assert k in summary
    assert summary["steps"] == 10 or summary["reached"]
    assert isinstance(summary["reached"], bool) and summary["controller"] == "pfnn"


def test_deploy_target_source(tiny_model: Path) -> None:
    from sim.deploy import make_target_source
    from sim.robot import load_model

    src = make_target_source("arm", np.array([0.15, 0.1, 0.2]), tiny_model, obstacles=2, seed=4)
    m = load_model("arm")
    q = m.key_qpos[0][m.jnt_qposadr[m.actuator_trnid[:, 0]]]
    out = src(q, np.zeros_like(q))
    assert out is not None and out.shape == q.shape and np.all(np.isfinite(out))
    assert np.max(np.abs(out - q)) <= 0.25 + 1e-9


def test_expert_rollout_writes_a_video(tmp_path: Path) -> None:
    pytest.importorskip("imageio_ffmpeg")
    vid = tmp_path / "v.mp4"
    js = tmp_path / "v.json"
    try:
        rc = main(
            ["rollout", "--expert", "--max-time", "0.3", "--video", str(vid), "--json", str(js)]
        )
    except Exception as exc:  # no GL on this machine
        pytest.skip(f"offscreen rendering unavailable: {exc}")
    assert rc in (0, 1)
    assert vid.stat().st_size > 1000
    assert json.loads(js.read_text())["video"] == str(vid)


def test_video_overlay_draws_the_route_in_blue() -> None:
    import mujoco

    from sim.arm.guide import GuideField
    from sim.render import VideoRecorder
    from sim.scene import compile_scene

    model = compile_scene(default_scene())
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    guide = GuideField(model)
    ee = data.site_xpos[model.site("ee").id].copy()
    plain, drawn = VideoRecorder(), VideoRecorder(overlay=lambda d: guide.world_route(ee))
    try:
        plain(model, data)
        drawn(model, data)
    except Exception as exc:  # no GL on this machine
        pytest.skip(f"offscreen rendering unavailable: {exc}")
    a, b = plain.frames[0].astype(int), drawn.frames[0].astype(int)
    changed = np.any(a != b, axis=2)
    assert changed.sum() > 200  # a visible line
    rgb = b[changed].mean(axis=0)
    assert rgb[2] > rgb[0] + 40  # and it is blue
    plain.close()
    drawn.close()


@pytest.mark.parametrize(
    ("goal", "message"),
    [
        ("1,2", "malformed goal '1,2'"),
        ("a,b,c", "malformed goal 'a,b,c'"),
        ("0.1,0.1,nan", "malformed goal"),
        ("1.0,0,0.2", "unreachable goal"),
        ("0.1,0,-0.1", "below the floor"),
    ],
)
def test_cli_rejects_bad_goals(goal: str, message: str, capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["rollout", "--expert", "--goal", goal])
    assert rc == 2
    assert message in capsys.readouterr().err


def test_goal_inside_an_obstacle_is_refused(capsys: pytest.CaptureFixture[str]) -> None:
    ob = default_scene().obstacles[0]
    with pytest.raises(ConfigError, match=r"is inside obstacle 0"):
        scene_for_goal("arm", np.asarray(ob.pos))
    rc = main(["rollout", "--expert", "--goal=" + ",".join(str(x) for x in ob.pos)])
    assert rc == 2 and "inside obstacle 0" in capsys.readouterr().err


def test_goal_parsing_and_random_obstacles_keep_goal_free() -> None:
    np.testing.assert_array_equal(parse_goal(" 0.1, 0.2 ,0.3"), [0.1, 0.2, 0.3])
    s = scene_for_goal("arm", parse_goal("0.15,-0.1,0.2"), obstacles=5, seed=9)
    assert len(s.obstacles) == 5
    assert min(o.distance_to_point(np.asarray(s.goal)) for o in s.obstacles) > 0.03
    with pytest.raises(ConfigError, match="--obstacles"):
        scene_for_goal("arm", None, obstacles=-1)


def test_shipped_default_model_drives_the_default_scene(tmp_path: Path) -> None:
    from robopfnn.models import default_model_path

    path = default_model_path("arm")
    assert path.stat().st_size < 10 * 2**20
    out = tmp_path / "d.json"
    rc = main(["rollout", "--max-time", "0.8", "--json", str(out)])
    summary = json.loads(out.read_text())
    assert summary["model"] == str(path) and summary["controller"] == "pfnn"
    assert rc in (0, 1) and summary["steps"] == 20
    assert summary["collisions"] == 0
    # the end effector moved toward the goal
    assert summary["final_error_m"] < float(
        np.linalg.norm(np.subtract(summary["goal"], [0.213, 0.0, 0.1175]))
    )


def test_a_goal_posture_model_gets_the_scenes_witness_or_an_ik_posture(tmp_path: Path) -> None:
    import mujoco

    from robopfnn.controller import ArmFeatureConfig
    from robopfnn.pfnn.modelfile import save_model
    from robopfnn.pfnn.training import TrainConfig, train

    feats = ArmFeatureConfig(guide="field", goal_posture=True)
    ds, _ = generate(DatagenConfig(episodes=2, seed=20, workers=1, features=feats), tmp_path / "d")
    assert "goal_posture" in ds.input_layout.names
    cfg = TrainConfig(hidden=8, epochs=1, batch_size=64, val_fraction=0.0, device="cpu")
    tiny_model = tmp_path / "gp.npz"
    save_model(train(ds, cfg, tmp_path / "run"), tiny_model)

    from sim.arm.features import arm_feature_spec
    from sim.arm.policy import goal_witness, load_arm_controller
    from sim.arm.task import observe_data
    from sim.robot import EE_SITE, GOAL_SITE, reset_home
    from sim.scene import compile_scene

    scene = scene_for_goal("arm", np.array([0.15, 0.1, 0.2]), obstacles=2, seed=4)
    model = compile_scene(scene)
    data = mujoco.MjData(model)
    reset_home(model, data)
    adr = model.jnt_qposadr[model.actuator_trnid[:, 0]]
    dof = model.jnt_dofadr[model.actuator_trnid[:, 0]]
    obs = observe_data(model, data, arm_feature_spec(model), adr, dof)

    def posture(ctrl: object) -> np.ndarray:
        b = ctrl.builder  # type: ignore[attr-defined]
        return np.asarray(b.build(obs)[b.layout.slices()["goal_posture"]] + obs.q)

    given = load_arm_controller(model, tiny_model, goal_posture=np.asarray(scene.q_goal))
    np.testing.assert_allclose(posture(given), scene.q_goal, atol=1e-9)
    own = posture(load_arm_controller(model, tiny_model))
    np.testing.assert_allclose(own, goal_witness(model))
    data.qpos[adr] = own
    mujoco.mj_kinematics(model, data)
    ee = data.site(EE_SITE).xpos
    assert np.linalg.norm(ee - data.site(GOAL_SITE).xpos) < 0.006


def _aggregated(
    tiny_model: Path, out: Path, aggregation: str
) -> tuple[DatagenConfig, Dataset, list[EpisodeOutcome]]:
    """Two episodes of seeds 30.. driven by the tiny model; every one is data."""
    cfg = resolve(
        DatagenConfig(
            episodes=2, seed=30, workers=1, handover_model=str(tiny_model), aggregation=aggregation
        )
    )
    ds, outcomes = generate(cfg, out)
    assert all(o.ok for o in outcomes)
    assert ds.n == sum(o.summary["relabelled_rows"] + o.summary["recovery_rows"] for o in outcomes)
    return cfg, ds, outcomes


def test_relabel_round_keeps_every_pfnn_run_with_the_experts_labels(
    tiny_model: Path, tmp_path: Path
) -> None:
    _, ds, outcomes = _aggregated(tiny_model, tmp_path / "rl", "relabel")
    # a relabelled run is data whether or not the PFNN got there (the tiny one does not)
    assert "relabel" in ds.meta["source"]
    assert all(o.summary["switch_step"] is None for o in outcomes)
    for o in outcomes:
        steps, rows = o.summary["steps"], o.summary["relabelled_rows"]
        assert rows == steps or (o.summary["collisions"] and rows < steps)
    # the phase is the PFNN's own: starts at 0, stays in [0, 2 pi), advances by the increment
    for s in np.unique(ds.episode):
        p = ds.P[ds.episode == s]
        dp = ds.Y[ds.episode == s][:, -1]
        assert p[0] == 0.0 and np.all((p >= 0) & (p < 2 * np.pi))
        np.testing.assert_allclose(np.diff(p) % (2 * np.pi), dp[:-1] % (2 * np.pi), atol=1e-5)


def test_recover_round_records_the_experts_way_out_of_a_pfnn_stall(
    tiny_model: Path, tmp_path: Path
) -> None:
    cfg, ds, outcomes = _aggregated(tiny_model, tmp_path / "rc", "recover")
    window = round(cfg.expert.stuck_window_s / cfg.control_period_s)
    switched = [o for o in outcomes if o.summary["switch_step"] is not None]
    assert switched  # the tiny model stalls
    for o in switched:
        s = o.summary["switch_step"]
        # the PFNN's rows before the handover are data, less its stalled window where the
        # expert was stuck from there too
        rows = o.summary["relabelled_rows"]
        assert rows in (s, s - window) or (o.summary["collisions"] and rows < s)
        if not o.summary["recovered"]:
            assert o.summary["recovery_rows"] == 0
            continue
        assert o.summary["reached"] and 0 < o.summary["recovery_rows"] <= o.summary["steps"] - s
        p = ds.P[ds.episode == o.seed][rows:]
        dp = ds.Y[ds.episode == o.seed][rows:, -1]
        # the expert's part runs on from the PFNN's phase towards 2 pi, one increment a row
        assert np.all(np.diff(p) > 0) and p[-1] < 2 * np.pi
        np.testing.assert_allclose(p[-1] + dp[-1], 2 * np.pi, atol=1e-4)
    assert any(o.summary["recovered"] for o in switched)


def test_the_relabelling_expert_reproduces_its_own_commands() -> None:
    """Restarted every step from the arm's state, the expert gives the targets it gives when
    it drives itself (direct mode: the restart keeps what its next step depends on)."""
    from sim.aggregation.relabel import RelabelPolicy
    from sim.arm.task import ArmExpertPolicy, ArmReachTask
    from sim.rollout import RolloutConfig, run_episode

    class Driver:  # the expert as the "PFNN" that drives
        def __init__(self, policy: ArmExpertPolicy) -> None:
            self.policy, self.expert, self.phase = policy, policy.expert, 0.0

        def reset(self, obs: object) -> None:
            self.policy.reset(obs)  # type: ignore[arg-type]

        def act(self, obs: object) -> np.ndarray:
            return self.policy.act(obs)  # type: ignore[arg-type]

    rc = RolloutConfig()
    task = ArmReachTask()
    scene = task.scene(5000, start_noise_rad=0.1)
    stage = task.stage(scene)
    drv, shadow = stage.expert(rc.settings()), stage.expert(rc.settings())
    pol = RelabelPolicy(Driver(drv), shadow)
    res = run_episode(scene, pol, rc, stage=stage, record=True)
    assert res.reached and drv.expert.fallbacks == 0
    gap = np.abs(np.array(pol.labels) - np.array(res.targets)).max(axis=1)
    assert np.median(gap) < 5e-4 and gap.max() < 2e-3  # vs ~0.05 rad moved per step
