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


def _same(a, b) -> bool:
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, np.ndarray):
        return a.dtype == b.dtype and np.array_equal(a, b)
    return a == b


def test_randomized_worlds_do_not_depend_on_the_split_and_resume_exactly():
    from irmarl.physics.randomize import RandomizationConfig

    cfg = SnowdriftConfig(num_robots=2, num_piles=2, height=4, width=4, max_steps=3)
    rand = RandomizationConfig(latency_max=20)
    actions = np.random.default_rng(0).integers(0, 5, (7, 3, 2))  # crosses two auto-resets
    one = BatchedPhysicsEnv(cfg, 3, seed=5, workers=1, randomization=rand)
    two = BatchedPhysicsEnv(cfg, 3, seed=5, workers=2, randomization=rand)
    for a in actions[:4]:
        one.step(a)
        two.step(a)
    saved = one.state_dict()
    assert _same(saved, two.state_dict())  # the same draws whichever process simulates a world
    draws = [w["randomization"]["params"]["wheel_radius"] for w in saved["worlds"]]
    assert not np.array_equal(draws[0], draws[1])  # each world its own stream
    two.close()
    resumed = BatchedPhysicsEnv(cfg, 3, seed=99, workers=2, randomization=rand)  # seed: all comes from the state
    resumed.load_state_dict(saved)
    for a in actions[4:]:
        np.testing.assert_array_equal(one.step(a).obs, resumed.step(a).obs)
    assert _same(one.state_dict(), resumed.state_dict())
    resumed.close()
