"""Batched pure-grid backend: B worlds stepped together in numpy arrays.

This is the training default. It runs the same rules and builds the same
observations as the PettingZoo env (irmarl.envs.parallel_env), without a Python loop over
worlds or robots, and resets finished worlds automatically.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from irmarl.games.config import WorldConfig
from irmarl.games.obs import ObservationBuilder
from irmarl.games.rules import StepOutcome, check_actions, make_game, move_robots


@dataclass
class BatchStep:
    """Result of :meth:`BatchedGridEnv.step`; ``obs`` of finished worlds is their reset obs."""

    obs: np.ndarray  # (B, N, D)
    outcome: StepOutcome  # rewards, terms, events of the step that just happened
    done: np.ndarray  # (B,) terminated | truncated


class BatchedGridEnv:
    """``num_envs`` copies of one game on the grid, with auto-reset."""

    def __init__(self, config: WorldConfig, num_envs: int, seed: int = 0):
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs: must be an integer >= 1, got {num_envs!r}")
        self.config = config
        self.game = make_game(config)
        self.num_envs = num_envs
        self.num_robots = config.num_robots
        self.observe_fn = ObservationBuilder(config, self.game.item_kinds)
        self.obs_dim = self.observe_fn.size
        self.rng = np.random.default_rng(seed)
        self.reputations = np.ones((num_envs, config.num_robots), dtype=np.float32)
        self.state = self.game.reset(self.rng, num_envs)

    def reset(self) -> np.ndarray:
        self.state = self.game.reset(self.rng, self.num_envs)
        return self.observe()

    def observe(self) -> np.ndarray:
        s = self.state
        return self.observe_fn(s.robot_cells, s.item_cells, s.item_alive, s.steps, self.reputations, s.catches)

    def set_reputations(self, reputations: np.ndarray) -> None:
        """Reputations shown in observations (when the config observes them), shape (B, N) or (N,)."""
        self.reputations[...] = reputations

    def step(self, actions: np.ndarray) -> BatchStep:
        actions = check_actions(actions, (self.num_envs, self.num_robots))
        cfg = self.config
        new_cells = move_robots(self.state.robot_cells, actions, cfg.height, cfg.width)
        outcome = self.game.resolve(self.state, new_cells)
        done = outcome.terminated | outcome.truncated
        self.game.reset_where(self.state, done, self.rng)
        return BatchStep(obs=self.observe(), outcome=outcome, done=done)
