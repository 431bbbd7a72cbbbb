"""One validation helper for every config: ConfigError naming the field, the allowed values in words."""

import math

import numpy as np
import pytest

import irmarl
from irmarl.envs.batched_physics import BatchedPhysicsEnv
from irmarl.envs.grid import BatchedGridEnv
from irmarl.games.config import SnowdriftConfig
from irmarl.deploy.transport import UdpTransport
from irmarl.games.rules import check_actions
from irmarl.ir import rescale_rewards
from irmarl.ir.llm.config import LLMConfig
from irmarl.physics.randomize import RandomizationConfig
from irmarl.tools.agreement import agreement
from irmarl.validation import ConfigError, check_bool, check_choice, check_int, check_number


def refused(call, *args, **kwargs) -> ConfigError:
    with pytest.raises(ConfigError) as err:
        call(*args, **kwargs)
    return err.value


def test_integers():
    assert check_int("n", 3, 1) == 3 and check_int("n", 10, 1, 10) == 10 and check_int("n", -5) == -5
    for bad in (True, 2.0, "2", None):
        assert "must be an integer" in str(refused(check_int, "n", bad, 1))
    err = refused(check_int, "num_envs", 0, 1)
    assert err.field == "num_envs" and str(err) == "num_envs: must be >= 1, got 0"
    assert str(refused(check_int, "k", 11, 0, 10)) == "k: must be in [0, 10], got 11"
    assert str(refused(check_int, "k", 11, None, 10)) == "k: must be <= 10, got 11"


def test_numbers_with_open_and_closed_ends():
    assert check_number("lr", 1, 0, 1, low_open=True) == 1 and check_number("x", 0.0, 0.0, 1.0) == 0.0
    assert str(refused(check_number, "lr", 0.0, 0, 1, low_open=True)) == "lr: must be in (0, 1], got 0.0"
    assert str(refused(check_number, "p", 1.0, 0, 1, high_open=True)) == "p: must be in [0, 1), got 1.0"
    assert str(refused(check_number, "s", 0, 0, low_open=True)) == "s: must be > 0, got 0"
    assert str(refused(check_number, "s", 2.5, high=2)) == "s: must be <= 2, got 2.5"
    for bad in (math.nan, math.inf, -math.inf, True, "1.0", None):
        assert "must be a finite number" in str(refused(check_number, "x", bad, 0.0))


def test_bools_and_choices():
    assert check_bool("quiet", False) is False
    for bad in (1, 0, "true", None):
        assert refused(check_bool, "quiet", bad).field == "quiet"
    assert check_choice("norm_period", "batch", ("episode", "batch")) == "batch"
    assert str(refused(check_choice, "rerun", "show", ("off", "save"))) == \
        "rerun: must be one of ('off', 'save'), got 'show'"


@pytest.mark.parametrize("build,field", [
    (lambda: SnowdriftConfig(observe_reputations=1), "observe_reputations"),
    (lambda: SnowdriftConfig(observation="egocentric"), "observation"),
    (lambda: SnowdriftConfig(cost=math.inf), "cost"),
    (lambda: RandomizationConfig(friction=True), "friction"),
    (lambda: RandomizationConfig(latency_max=2.5), "latency_max"),
    (lambda: LLMConfig(cache="yes"), "cache"),
    (lambda: LLMConfig(timeout_s=0.0), "timeout_s"),
    (lambda: LLMConfig(scoring="vote"), "scoring"),
    (lambda: BatchedGridEnv(SnowdriftConfig(), num_envs=0), "num_envs"),
    (lambda: BatchedGridEnv(SnowdriftConfig(), num_envs=True), "num_envs"),
    (lambda: BatchedPhysicsEnv(SnowdriftConfig(), 2, workers=0), "workers"),
    (lambda: irmarl.make_env("ssg", backend="unity"), "backend"),
    (lambda: irmarl.make_env("ssg", render_mode="human"), "render_mode"),
    (lambda: irmarl.make_env("ssg", randomization=RandomizationConfig()), "randomization"),
    (lambda: rescale_rewards(np.zeros((1, 2)), np.ones((1, 2)), 0.0, "willis"), "selfishness"),
    (lambda: rescale_rewards(np.zeros((1, 2)), np.ones((1, 2)), 1.0, "fair"), "transform"),
    (lambda: agreement("ssg", episodes=0), "episodes"),
    (lambda: UdpTransport([("127.0.0.1", 9)], num_robots=2), "robots"),
])
def test_every_config_and_setting_raises_a_config_error_naming_the_field(build, field):
    err = refused(build)
    assert err.field == field and str(err).startswith(f"{field}: ")


def test_bad_run_time_data_is_an_argument_error_not_a_config_error():
    """Actions are passed while running: a caller's bug, with a traceback, not a config to fix."""
    with pytest.raises(ValueError, match="actions") as err:
        check_actions([[0, 5]], (1, 2))
    assert not isinstance(err.value, ConfigError)
