"""Batched pure-grid backend: B worlds stepped together in numpy arrays.

This is the training default. It runs the same step pipeline (irmarl.games.step) as
the PettingZoo env (irmarl.envs.parallel_env), without a Python loop over worlds or
robots, and resets finished worlds automatically.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from irmarl.games import seeding
from irmarl.games.config import WorldConfig
from irmarl.games.rules import StepOutcome
from irmarl.games.step import StepPipeline
from irmarl.validation import check_int


@dataclass
class BatchStep:
    """Result of :meth:`BatchedGridEnv.step`; ``obs`` of finished worlds is their reset obs."""

    obs: np.ndarray  # (B, N, D)
    outcome: StepOutcome  # rewards, terms, events of the step that just happened
    done: np.ndarray  # (B,) terminated | truncated


class BatchedGridEnv:
    """``num_envs`` copies of one game on the grid, with auto-reset."""

    def __init__(self, config: WorldConfig, num_envs: int, seed: int = 0):
        check_int("num_envs", num_envs, 1)
        self.config = config
        self.pipeline = StepPipeline(config)
        self.game = self.pipeline.game
        self.num_envs = num_envs
        self.num_robots = config.num_robots
        self.obs_dim = self.pipeline.obs_size
        self.rng = seeding.layout_rng(seed)
        self.reputations = np.ones((num_envs, config.num_robots), dtype=np.float32)
        self.state = self.game.reset(self.rng, num_envs)

    def reset(self) -> np.ndarray:
        self.state = self.game.reset(self.rng, self.num_envs)
        self._reset_worlds(np.arange(self.num_envs))
        return self.observe()

    def observe(self) -> np.ndarray:
        return self.pipeline.observe(self.state, self.reputations)

    def set_reputations(self, reputations: np.ndarray) -> None:
        """Reputations shown in observations (when the config observes them), shape (B, N) or (N,)."""
        self.reputations[...] = reputations

    def step(self, actions: np.ndarray) -> BatchStep:
        outcome = self.pipeline.step(self.state, actions, backend=self)
        done = outcome.terminated | outcome.truncated
        self.game.reset_where(self.state, done, self.rng)
        self._reset_worlds(np.flatnonzero(done))
        return BatchStep(obs=self.observe(), outcome=outcome, done=done)

    # --- checkpointing: numpy arrays and plain data (the trainer turns arrays into tensors) ---------
    def state_dict(self) -> dict:
        """The layout stream and every world's game state: a grid run continues exactly from it."""
        return {"rng": self.rng.bit_generator.state,
                "game_state": {f.name: getattr(self.state, f.name).copy() for f in dataclasses.fields(self.state)}}

    def load_state_dict(self, state: dict) -> None:
        self.rng.bit_generator.state = state["rng"]
        for name, value in state["game_state"].items():
            setattr(self.state, name, np.array(value))

    # --- the pipeline's backend hooks (irmarl.games.step.Realiser) and the auto-reset's ---------
    def realise(self, targets: np.ndarray) -> np.ndarray:
        """On the grid the robots are where the rules send them."""
        return targets

    def remove_items(self, taken: np.ndarray) -> None:
        """Taken items are only flags in the state on the grid."""

    def _reset_worlds(self, idx: np.ndarray) -> None:
        """Worlds ``idx`` were just laid out anew in ``self.state`` (a simulating backend follows)."""
