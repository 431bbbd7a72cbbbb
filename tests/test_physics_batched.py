"""Physics worlds stepped in worker processes: same results as in-process, and as the grid."""

import numpy as np

from irmarl.games.config import SnowdriftConfig
from irmarl.envs.grid import BatchedGridEnv
from irmarl.envs.batched_physics import BatchedPhysicsEnv


def run(env, actions):
    cells, rewards = [], []
    for a in actions:
        step = env.step(a)
        cells.append(env.state.robot_cells.copy())
        rewards.append(step.outcome.rewards)
    return np.array(cells), np.array(rewards)


def test_threads_match_sequential_and_grid():
    cfg = SnowdriftConfig(max_steps=6)
    actions = np.random.default_rng(0).integers(0, 5, (8, 3, 4))  # crosses one auto-reset
    one = BatchedPhysicsEnv(cfg, 3, seed=4, workers=1)
    two = BatchedPhysicsEnv(cfg, 3, seed=4, workers=2)
    grid = BatchedGridEnv(cfg, 3, seed=4)
    a, b, g = run(one, actions), run(two, actions), run(grid, actions)
    two.close()
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    assert np.array_equal(a[0], g[0]) and np.allclose(a[1], g[1])
    assert np.array_equal(one.observe(), grid.observe())
    assert np.array_equal(one.world_cells(), one.state.robot_cells)  # the worlds hold the robots
    two = BatchedPhysicsEnv(cfg, 3, seed=4, workers=2)  # where the rules say, in every process
    run(two, actions)
    assert np.array_equal(two.world_cells(), two.state.robot_cells)
    two.close()
