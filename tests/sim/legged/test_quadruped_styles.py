"""Quadruped styles (gait and speed class): the one-hot in the input, the style a stage walks
in, the style drawn per datagen episode, mirroring of styled rows and bad names."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from robopfnn.errors import ConfigError
from sim.config import DatagenConfig, EvalConfig
from sim.legged.styles import robot_styles, style_by_name, style_one_hot
from sim.legged.task import LeggedWalkTask
from sim.registry import task_for
from sim.task import draw_style

TASK = LeggedWalkTask("quadruped")
NAMES = [s.name for s in robot_styles("quadruped")]


def _observe(stage) -> np.ndarray:  # type: ignore[no-untyped-def]
    d = mujoco.MjData(stage.model)
    mujoco.mj_resetDataKeyframe(stage.model, d, 0)
    mujoco.mj_forward(stage.model, d)
    return stage.observe(d).x


def test_default_style_is_the_unstyled_trot() -> None:
    first = robot_styles("quadruped")[0]
    assert first.name == "trot-normal"
    w = TASK.walker
    assert (first.max_speed, first.max_yaw_rate) == (w.max_speed, w.max_yaw_rate)
    base = w.default_config()
    assert first.expert_config(base) == base


@pytest.mark.parametrize("name", NAMES)
def test_styled_input_holds_the_one_hot_on_every_sample(name: str) -> None:
    stage = TASK.stage(TASK.scene(3), style=name, styled=True)
    lay, _ = TASK.layouts(stage.features)
    x = _observe(stage)
    w = x[lay.slice("traj_style")].reshape(stage.features.n_samples, len(NAMES))
    expect = np.zeros(len(NAMES))
    expect[NAMES.index(name)] = 1.0
    np.testing.assert_array_equal(w, np.tile(expect, (stage.features.n_samples, 1)))
    np.testing.assert_array_equal(w, style_one_hot("quadruped", name, 12))


def test_unstyled_input_is_unchanged_by_the_default_style() -> None:
    plain = TASK.stage(TASK.scene(3))
    named = TASK.stage(TASK.scene(3), style="trot-normal")
    assert plain.features == named.features == TASK.features
    np.testing.assert_array_equal(_observe(plain), _observe(named))
    styled = TASK.stage(TASK.scene(3), style="trot-normal", styled=True)
    lay, _ = TASK.layouts(styled.features)
    x = _observe(styled)
    rest = np.delete(x, np.arange(lay.size)[lay.slice("traj_style")])
    np.testing.assert_array_equal(rest, _observe(plain))


def test_a_style_sets_gait_route_limits_and_future_speed() -> None:
    stage = TASK.stage(TASK.scene(3), style="walk-slow")
    st = style_by_name("quadruped", "walk-slow")
    ex = stage.expert(TASK.rollout_config().settings())
    assert ex.expert.gait == "walk"
    assert ex.expert.cfg.max_vx == st.max_speed
    assert stage.route.cfg.max_speed == st.max_speed
    assert stage.route.cfg.max_yaw_rate == st.max_yaw_rate
    assert stage.features.nominal_speed == st.max_speed
    assert stage.period_s() == pytest.approx(ex.expert.clock.spec.period_s)
    slow = TASK.stage(TASK.scene(3), style="trot-slow")
    fast = TASK.stage(TASK.scene(3))
    settings = TASK.rollout_config().settings()
    assert slow.time_limit_s(settings) > fast.time_limit_s(settings)


def test_style_per_episode_is_seeded_and_covers_the_set() -> None:
    drawn = [draw_style(NAMES, s) for s in range(60)]
    assert drawn == [draw_style(NAMES, s) for s in range(60)]
    assert set(drawn) == set(NAMES)
    assert {draw_style(["trot-slow"], s) for s in range(10)} == {"trot-slow"}


def test_datagen_config_with_styles_gets_the_style_input() -> None:
    cfg = TASK.resolve(DatagenConfig(robot="quadruped", styles="all"))
    assert TASK.style_names(cfg) == tuple(NAMES)
    assert cfg.features.n_styles == len(NAMES)
    assert TASK.resolve(DatagenConfig(robot="quadruped")).features.n_styles == 0
    two = DatagenConfig(robot="quadruped", styles="walk-slow, trot-slow")
    assert TASK.style_names(TASK.resolve(two)) == (
        "walk-slow",
        "trot-slow",
    )


def test_bad_style_names_say_what_is_known() -> None:
    with pytest.raises(ConfigError, match=r"unknown quadruped style 'gallop'; known styles: "
                       r"trot-normal, trot-slow, walk-slow"):  # fmt: skip
        style_by_name("quadruped", "gallop")
    with pytest.raises(ConfigError, match="unknown quadruped style 'trot'"):
        TASK.resolve(DatagenConfig(robot="quadruped", styles="trot-normal,trot"))
    with pytest.raises(ConfigError, match="names a style twice"):
        TASK.parse_styles("trot-slow,trot-slow")
    with pytest.raises(ConfigError, match="empty style set"):
        TASK.parse_styles(" , ")
    with pytest.raises(ConfigError, match="the biped's walk task has no styles"):
        task_for("biped").resolve(EvalConfig(robot="biped", style="trot-normal"))
    with pytest.raises(ConfigError, match="the arm's reach task has no styles"):
        task_for("arm").stage(task_for("arm").scene(1), style="trot-normal")
    with pytest.raises(ConfigError, match="unknown quadruped style 'gallop'"):
        TASK.stage(TASK.scene(3), style="gallop")
    with pytest.raises(ConfigError, match="unknown quadruped style 'fast'"):
        TASK.resolve(EvalConfig(robot="quadruped", style="fast"))
    with pytest.raises(ConfigError, match="unknown quadruped style"):
        TASK.stage(TASK.scene(0), style="walk")


def test_the_unstyled_shipped_model_refuses_another_style() -> None:
    stage = TASK.stage(TASK.scene(0), style="walk-slow")
    with pytest.raises(ConfigError, match="has no style input: it walks the trot-normal only"):
        stage.pfnn()
    TASK.stage(TASK.scene(0), style="trot-normal").pfnn()  # the default style is fine
