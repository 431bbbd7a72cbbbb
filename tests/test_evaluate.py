"""A grid-trained policy runs on physics unchanged: one checkpoint, the same seed, equal metrics."""

import json

import numpy as np
import pytest

from irmarl.cli import main as cli
from irmarl.resources import train_config
from irmarl.training.evaluate import TrainedPolicy, run_episodes
from irmarl.training.run_config import load_run_config
from irmarl.training.runs import train


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    runs = tmp_path_factory.mktemp("runs")
    cfg = load_run_config(train_config("ssg_irppo"), [
        "--runs_dir", str(runs), "--total_steps", "800", "--num_envs", "8", "--num_steps", "20",
        "--num_minibatches", "2", "--env.max_steps", "20", "--quiet", "true"])
    return train(cfg.args, cfg.env) / "checkpoint.pt"


def test_eval_gives_equal_metrics_on_grid_and_physics(checkpoint, capsys):
    rows = {}
    for backend in ("grid", "physics"):
        assert cli(["eval", str(checkpoint), "--backend", backend, "--episodes", "3", "--seed", "5"]) == 0
        rows[backend] = json.loads(capsys.readouterr().out)["policy"]
    grid, physics = rows["grid"], rows["physics"]
    assert grid["taken_fraction"] > 0, "the episodes should take piles, or there is little to compare"
    for key in ("return", "return_std", "taken_fraction", "coop_per_episode", "reputation", "episode_length"):
        assert physics[key] == grid[key], key
    assert physics["miss_rate"] == 0.0 and physics["moves"] > 0  # every move ended in its cell


def test_the_same_cells_step_by_step(checkpoint):
    policy = TrainedPolicy.load(checkpoint)
    grid, physics = (run_episodes(policy, policy.env_config, policy.args, backend=backend, episodes=2, seed=8)
                     for backend in ("grid", "physics"))
    for g, p in zip(grid, physics):
        np.testing.assert_array_equal(p.cells, g.cells)
        np.testing.assert_array_equal(p.actions, g.actions)
        np.testing.assert_array_equal(p.rewards, g.rewards)
        np.testing.assert_array_equal(p.taken_at, g.taken_at)
        np.testing.assert_array_equal(p.next_reputations, g.next_reputations)
        # and the robots really drove: some robot covered a cell (0.30 m) in one control period
        assert len(p.cells) > 1 and np.abs(np.diff(p.poses[:, :, :2], axis=0)).max() > 0.25
