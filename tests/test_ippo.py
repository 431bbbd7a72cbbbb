"""The IPPO / IR-PPO trainer: independence, transforms in the rollout, seeding, configs."""

import math

import numpy as np
import pytest
import torch

from irmarl.games.config import ConfigError, SnowdriftConfig, StagHuntConfig
from irmarl.training.ippo import Args, RobotAgents, Trainer, clip_grad_norm_per_robot, gini
from irmarl.training.run_config import build_run_config, load_run_config
from irmarl.resources import train_config

TINY = dict(total_steps=800, num_envs=8, num_steps=25, num_minibatches=2, update_epochs=2, quiet=True)


def test_robots_are_independent_networks():
    agents = RobotAgents(3, 10, hidden=16)
    x = torch.randn(3, 7, 10)
    _, logp, _, value = agents.act(x)
    (logp[0].sum() + value[0].sum()).backward()
    for p in agents.parameters():
        assert p.grad[1:].abs().sum() == 0  # only robot 0's slice moved
        assert p.grad[0].abs().sum() > 0 or p.shape[-1] == 1


def test_shared_parameters_option():
    agents = RobotAgents(3, 10, hidden=16, share=True)
    assert all(p.shape[0] == 1 for p in agents.parameters())
    assert agents.act(torch.randn(3, 4, 10))[0].shape == (3, 4)


def test_gradient_clipping_is_per_robot():
    layer = torch.nn.Parameter(torch.zeros(2, 3))
    layer.grad = torch.tensor([[30.0, 40.0, 0.0], [0.03, 0.04, 0.0]])
    clip_grad_norm_per_robot([layer], 0.5)
    assert torch.allclose(layer.grad[0].norm(), torch.tensor(0.5), atol=1e-4)
    assert torch.allclose(layer.grad[1], torch.tensor([0.03, 0.04, 0.0]))


@pytest.mark.parametrize("transform", ["selfish", "willis"])
def test_rescaled_return_matches_transform(transform):
    # selfish changes nothing; willis with s = 1 is equal sharing, which keeps the group mean
    t = Trainer(Args(transform=transform, **TINY), SnowdriftConfig(max_steps=25))
    m = t.iterate()
    assert m["episodes"] == 8
    assert m["scaled_return"] == pytest.approx(m["return"])
    if transform == "willis":
        assert m["return_robot_0"] != pytest.approx(m["return_robot_1"]) or m["return"] == 0


def test_reputation_transform_uses_reputations_in_force():
    t = Trainer(Args(transform="reputation", initial_reputation="bad", **TINY), SnowdriftConfig(max_steps=25))
    m = t.iterate()  # all bad for the first episodes: rescaled == raw
    assert m["scaled_return"] == pytest.approx(m["return"])
    assert m["reputation"] == 0.0
    assert t.reputations.max() == 1.0 or m["coop_per_episode"] < 1  # the norm ran at each episode end


def test_batch_period_norm():
    t = Trainer(Args(norm_period="batch", **TINY), SnowdriftConfig(max_steps=25))
    t.iterate()
    assert np.all(t.reputations == t.reputations[0])  # one verdict per robot for the whole batch


def test_same_seed_same_metrics():
    runs = []
    for _ in range(2):
        t = Trainer(Args(seed=5, **TINY), SnowdriftConfig(max_steps=25))
        runs.append([{k: v for k, v in t.iterate().items() if k != "sps"} for _ in range(2)])
    assert runs[0] == runs[1]


def test_staghunt_trains():
    t = Trainer(Args(game="staghunt", **TINY), StagHuntConfig(max_steps=25))
    m = t.iterate()
    assert "stag_hunters_per_episode" in m and not math.isnan(m["return"])


def test_gini():
    assert gini(np.array([1.0, 1.0, 1.0])) == 0
    assert gini(np.array([0.0, 0.0, 3.0])) == pytest.approx(2 / 3)


def test_shipped_configs_load():
    for name in ("ssg_ippo", "ssg_irppo", "ssh_ippo", "ssh_irppo"):
        args, env = load_run_config(train_config(name))
        assert args.name == name
    args, env = load_run_config(train_config("ssg_irppo"), ["--seed", "3", "--env.cost", "2", "--total_steps=1e5"])
    assert (args.seed, env.cost, args.total_steps) == (3, 2.0, 100000)


@pytest.mark.parametrize("data,overrides,key", [
    ({"learning_rat": 0.1}, {}, "learning_rat"),
    ({}, {"seed": "one"}, "seed"),
    ({}, {"transform": "altruism"}, "transform"),
    ({}, {"gamma": "1.5"}, "gamma"),
    ({}, {"num_envs": "0"}, "num_envs"),
    ({}, {"env.cost": "-1"}, "env.cost"),
    ({}, {"env.colour": "red"}, "env.colour"),
    ({"game": "chess"}, {}, "game"),
    ({}, {"num_minibatches": "7"}, "num_minibatches"),
])
def test_bad_config_names_the_key(data, overrides, key):
    with pytest.raises(ConfigError) as err:
        build_run_config(data, overrides)
    assert err.value.field == key
