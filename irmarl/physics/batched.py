"""B physics worlds stepped together, spread over worker threads.

The same interface as :class:`irmarl.grid.BatchedGridEnv` (so the trainer or an
evaluation can use either): rules and observations run vectorized over all
worlds on the calling thread; each world's control period runs on a worker
thread. ``mujoco.mj_step`` releases the GIL, so the threads overlap on
separate cores; every world keeps its own MjData, nothing is pickled.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np

from irmarl.config import WorldConfig
from irmarl.grid import BatchedGridEnv, BatchStep
from irmarl.physics.world import PhysicsWorld
from irmarl.rules import check_actions, move_robots


class BatchedPhysicsEnv(BatchedGridEnv):
    """``num_envs`` MuJoCo worlds with auto-reset, driven by ``workers`` threads."""

    def __init__(self, config: WorldConfig, num_envs: int, seed: int = 0, workers: int = 2):
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise ValueError(f"workers: must be an integer >= 1, got {workers!r}")
        super().__init__(config, num_envs, seed)
        self.workers = workers
        self.heading_rng = np.random.default_rng([seed, 1])
        self.worlds = [PhysicsWorld(config, self.game.item_kinds) for _ in range(num_envs)]
        self._pool = ThreadPoolExecutor(workers) if workers > 1 else None
        # Each worker drives a fixed, contiguous slice of worlds for a whole control period.
        self._slices = [s for s in np.array_split(np.arange(num_envs), workers) if len(s)]
        self._reset_worlds(np.arange(num_envs))

    def _reset_worlds(self, idx: np.ndarray) -> None:
        for i in idx:
            headings = self.heading_rng.uniform(-np.pi, np.pi, self.num_robots)
            self.worlds[i].reset(self.state.robot_cells[i], self.state.item_cells[i], headings)

    def reset(self) -> np.ndarray:
        obs = super().reset()
        self._reset_worlds(np.arange(self.num_envs))
        return obs

    def _drive(self, idx: np.ndarray, targets: np.ndarray, out: np.ndarray) -> None:
        for i in idx:
            out[i] = self.worlds[i].drive(targets[i])

    def step(self, actions: np.ndarray) -> BatchStep:
        actions = check_actions(actions, (self.num_envs, self.num_robots))
        cfg = self.config
        targets = move_robots(self.state.robot_cells, actions, cfg.height, cfg.width)
        reached = np.empty_like(targets)
        if self._pool is None:
            self._drive(np.arange(self.num_envs), targets, reached)
        else:
            for f in [self._pool.submit(self._drive, s, targets, reached) for s in self._slices]:
                f.result()  # re-raises a PhysicsError from any world
        outcome = self.game.resolve(self.state, reached)
        for b, k in zip(*np.nonzero(outcome.items_taken)):
            self.worlds[b].hide_item(int(k))
        done = outcome.terminated | outcome.truncated
        self.game.reset_where(self.state, done, self.rng)
        self._reset_worlds(np.flatnonzero(done))
        return BatchStep(obs=self.observe(), outcome=outcome, done=done)

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None
