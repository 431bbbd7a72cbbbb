"""Each invalid field gets its own error that names it."""

import pytest

import irmarl
from irmarl.games.config import ConfigError, SnowdriftConfig, StagHuntConfig, make_config


@pytest.mark.parametrize("game,fields,name", [
    ("ssg", {"num_robots": 0}, "num_robots"),
    ("ssg", {"num_robots": 2.5}, "num_robots"),
    ("ssg", {"height": 1}, "height"),
    ("ssg", {"width": 0}, "width"),
    ("ssg", {"num_piles": 0}, "num_piles"),
    ("ssg", {"num_piles": 61}, "num_piles"),  # 4 robots + 61 piles > 64 cells
    ("ssg", {"cost": -1.0}, "cost"),
    ("ssg", {"benefit": float("nan")}, "benefit"),
    ("ssg", {"max_steps": 0}, "max_steps"),
    ("ssg", {"control_period": 0.0}, "control_period"),
    ("ssg", {"control_period": 0.01}, "control_period"),  # shorter than one controller tick
    ("ssg", {"physics_timestep": -0.1}, "physics_timestep"),
    ("ssg", {"observe_reputations": 1}, "observe_reputations"),
    ("ssg", {"num_stags": 1}, "num_stags"),  # not a snowdrift field
    ("ssh", {"num_hares": -1}, "num_hares"),
    ("ssh", {"num_hares": 0, "num_stags": 0}, "num_stags"),
    ("ssh", {"stag_min_hunters": 5}, "stag_min_hunters"),
    ("ssh", {"stag_reward": -2.0}, "stag_reward"),
    ("ssh", {"stag_reach": 3}, "stag_reach"),
    ("ssh", {"stag_reach": 0}, "stag_reach"),  # with 2 hunters needed and one robot per cell: uncatchable
    ("ssh", {"num_piles": 3}, "num_piles"),
])
def test_invalid_field_is_named(game, fields, name):
    with pytest.raises(ConfigError) as err:
        make_config(game, **fields)
    assert err.value.field == name
    assert name in str(err.value)


def test_make_env_refuses_bad_fields_and_names():
    with pytest.raises(ConfigError, match="game"):
        irmarl.make_env("chess")
    with pytest.raises(ConfigError, match="cost"):
        irmarl.make_env("ssg", cost=-3)
    with pytest.raises(ValueError, match="backend"):
        irmarl.make_env("ssg", backend="unity")


def test_defaults_match_the_paper_and_lase():
    ssg, ssh = SnowdriftConfig(), StagHuntConfig()
    assert (ssg.num_robots, ssg.num_piles, ssg.height, ssg.width) == (4, 5, 8, 8)
    assert ssg.benefit > ssg.cost > 0  # snowdrift: clearing alone still pays
    assert (ssh.height, ssh.width, ssh.num_stags, ssh.num_hares, ssh.max_steps) == (5, 5, 2, 4, 30)
