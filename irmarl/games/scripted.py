"""Scripted robots: fixed policies that act on the game state, for controlled experiments.

``free_rider``  never enters a cell that holds a live item (a pile, a hare or a
                stag): it stays, or moves to a random cell without one. In SSG
                it never clears a pile, so it only ever collects the benefit of
                the others' clears. (In SSH it may still stand next to a stag
                and count as a hunter.)

A scripted policy maps the batched game state to actions of its robots; it is
pure numpy, so the trainer, ``irmarl eval``/``record`` and the deployment
runtime all run the same code.
"""

from __future__ import annotations

import numpy as np

from irmarl.games.constants import ACTION_DELTAS
from irmarl.games.rules import Game, GameState

SCRIPTED = ("free_rider",)


def free_rider_actions(state: GameState, game: Game, robots: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """(B, k) actions of ``robots``: uniform over the moves whose target cell holds no live item."""
    cfg = game.config
    cells = state.robot_cells[:, robots]  # (B, k, 2)
    targets = cells[:, :, None, :] + ACTION_DELTAS[None, None]  # (B, k, A, 2)
    inside = ((targets >= 0) & (targets < np.array([cfg.height, cfg.width]))).all(-1)
    on_item = (targets[:, :, :, None, :] == state.item_cells[:, None, None, :, :]).all(-1)  # (B, k, A, M)
    takes = inside & (on_item & state.item_alive[:, None, None, :]).any(-1)
    keys = np.where(takes, -1.0, rng.random(takes.shape))  # staying never takes, so one key is >= 0
    return keys.argmax(-1).astype(np.int64)


def scripted_actions(policy: str, state: GameState, game: Game, robots: np.ndarray,
                     rng: np.random.Generator) -> np.ndarray:
    """(B, len(robots)) actions of the scripted ``policy`` (one of :data:`SCRIPTED`)."""
    if policy == "free_rider":
        return free_rider_actions(state, game, np.asarray(robots, dtype=np.int64), rng)
    raise ValueError(f"scripted_policy: must be one of {SCRIPTED}, got {policy!r}")

