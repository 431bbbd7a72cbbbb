"""The one grid step every backend runs: actions -> target cells -> realised cells -> score -> observe.

The rules (:func:`irmarl.games.rules.move_robots`) say where each robot should go; a
backend *realises* those targets: the grid takes them as the new cells, the physics
backend drives the robots there and reads the cells back from their poses. The game
scores the cells the backend reports, never the targets, so a robot that misses its cell
is scored where it really is. :class:`StepPipeline` is shared by the PettingZoo env, the
batched grid and physics envs and the deployment runtime; only the :class:`Realiser`
differs. The deployed robots realise targets over many control ticks, so the runtime calls
the two halves, :meth:`StepPipeline.targets` and :meth:`StepPipeline.score`, itself.

Pure numpy, like the rest of :mod:`irmarl.games`: deploy uses it without importing envs.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from irmarl.games.config import WorldConfig
from irmarl.games.obs import ObservationBuilder
from irmarl.games.rules import GameState, StepOutcome, check_actions, make_game, move_robots


class Realiser(Protocol):
    """How a backend carries out a step's moves."""

    def realise(self, targets: np.ndarray) -> np.ndarray:
        """Move the robots toward ``targets`` (B, N, 2); return the cells (B, N, 2) they ended in."""

    def remove_items(self, taken: np.ndarray) -> None:
        """Take the items flagged in ``taken`` (B, M) out of the backend's world (e.g. hide them)."""


class GridMoves:
    """The grid backend: robots are exactly where the rules send them, items are only flags."""

    def realise(self, targets: np.ndarray) -> np.ndarray:
        return targets

    def remove_items(self, taken: np.ndarray) -> None:
        pass


GRID = GridMoves()


class StepPipeline:
    """Moves, scores and observes B worlds of one game; the state arrays belong to the caller."""

    def __init__(self, config: WorldConfig):
        self.config = config
        self.game = make_game(config)
        self.observe_fn = ObservationBuilder(config, self.game.item_kinds)

    @property
    def obs_size(self) -> int:
        return self.observe_fn.size

    def targets(self, state: GameState, actions: np.ndarray) -> np.ndarray:
        """Validated grid actions (B, N) -> the cells (B, N, 2) the rules send the robots to."""
        actions = check_actions(actions, state.robot_cells.shape[:2])
        return move_robots(state.robot_cells, actions, self.config.height, self.config.width)

    def score(self, state: GameState, cells: np.ndarray) -> StepOutcome:
        """The robots ended in ``cells`` (B, N, 2): apply the rules, updating ``state`` in place."""
        return self.game.resolve(state, cells)

    def step(self, state: GameState, actions: np.ndarray, backend: Realiser = GRID) -> StepOutcome:
        """One grid step of every world: targets, realised by ``backend``, scored; taken items removed."""
        outcome = self.score(state, backend.realise(self.targets(state, actions)))
        if outcome.items_taken.any():
            backend.remove_items(outcome.items_taken)
        return outcome

    def observe(self, state: GameState, reputations: np.ndarray | None) -> np.ndarray:
        """(B, N, D) observations; ``reputations`` (B, N) show only when the config observes them."""
        return self.observe_fn(state.robot_cells, state.item_cells, state.item_alive, state.steps, reputations,
                               state.catches)
