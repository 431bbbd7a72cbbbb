"""Per-robot observation vector, the same on both backends.

Layout for robot i (all entries in [-1, 1], float32), with N robots and M items:

| slice                | size      | content                                                  |
|----------------------|-----------|----------------------------------------------------------|
| own cell             | 2         | (row, col) scaled to [-1, 1]                             |
| others               | 2 (N - 1) | (d_row, d_col) / (H - 1, W - 1) of robots i+1, i+2, ... (mod N) |
| items                | 3 M       | (d_row, d_col) scaled as above and 1 while alive; zeros once taken |
| time left            | 1         | 1 - steps / max_steps                                    |
| others' reputations  | N - 1     | reputation of robots i+1, i+2, ... in [0, 1]; zeros unless observe_reputations |

Items are piles (SSG), or hares then stags (SSH), in a fixed order so a
policy knows an item's kind from its slot. Ordering the others relative to i
lets one policy architecture serve every robot.
"""

from __future__ import annotations

import numpy as np

from irmarl.config import WorldConfig


def obs_size(config: WorldConfig, num_items: int) -> int:
    n = config.num_robots
    return 2 + 2 * (n - 1) + 3 * num_items + 1 + (n - 1)


def reputation_slice(config: WorldConfig, num_items: int) -> slice:
    """Where the others' reputations sit in the observation."""
    size = obs_size(config, num_items)
    return slice(size - (config.num_robots - 1), size)


def others_index(num_robots: int) -> np.ndarray:
    """(N, N-1): row i lists robots i+1, i+2, ... modulo N."""
    i = np.arange(num_robots)[:, None]
    return (i + 1 + np.arange(num_robots - 1)[None, :]) % num_robots


def build_observations(config: WorldConfig, robot_cells: np.ndarray, item_cells: np.ndarray,
                       item_alive: np.ndarray, steps: np.ndarray,
                       reputations: np.ndarray | None = None) -> np.ndarray:
    """(B, N, D) float32 observations from batched cells (see the module table)."""
    b, n, _ = robot_cells.shape
    scale = np.array([max(config.height - 1, 1), max(config.width - 1, 1)], dtype=np.float32)
    own = robot_cells.astype(np.float32)
    own_scaled = 2.0 * own / scale - 1.0  # (B, N, 2)
    other = others_index(n)
    rel_others = (own[:, other, :] - own[:, :, None, :]) / scale  # (B, N, N-1, 2)
    rel_items = (item_cells[:, None, :, :].astype(np.float32) - own[:, :, None, :]) / scale
    alive = np.broadcast_to(item_alive[:, None, :, None], rel_items.shape[:-1] + (1,)).astype(np.float32)
    items = np.concatenate([rel_items * alive, alive], axis=-1)  # (B, N, M, 3)
    time_left = np.broadcast_to((1.0 - steps / config.max_steps).astype(np.float32)[:, None, None],
                                (b, n, 1))
    if reputations is None or not config.observe_reputations:
        reps = np.zeros((b, n, n - 1), dtype=np.float32)
    else:
        reps = np.asarray(reputations, dtype=np.float32).reshape(b, n)[:, other]
    return np.concatenate([own_scaled, rel_others.reshape(b, n, -1), items.reshape(b, n, -1),
                           time_left, reps], axis=-1).astype(np.float32)
