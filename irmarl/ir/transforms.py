"""Reward transforms: how reputations rescale every step's rewards.

For rewards R (..., N) and reputations r (..., N) in [0, 1], with
G_i = sum_{j!=i} r_j the good others of robot i and s the baseline selfishness:

``selfish``            R'_i = R_i (plain IPPO).
``willis``             R'_i = (s R_i + sum_{j!=i} R_j) / (s + N - 1), the constant reward
                       exchange of Willis et al. (2025) in ratio form; ignores reputations.
``reputation``         R'_i = (s R_i + sum_{j!=i} r_j R_j) / (s + G_i)          (reading A)
``reputation_linear``  R'_i = (1 - G_i / (s + N - 1)) R_i
                              + sum_{j!=i} r_j R_j / (s + N - 1)              (reading B)

Two readings of the paper's eq. (1)-(2). The OCR gives
``R'_i(r) = s_hat_i(r) R_i + (1 - s_hat_i(r)) (...) sum_{j!=i} r_j R_j`` with a
damaged normaliser, and ``s_hat_i(r) = 1 - (...) sum_{j!=i} r_j``. Both readings
below are convex combinations of the robot's own reward and the good others'
rewards, reduce to Willis et al. when every r_j = 1 (the paper says so) and to
the selfish reward when no other robot is good; they differ in between.

- Reading A, ``reputation``: the own weight is s_hat_i = s / (s + G_i) and the
  rest goes to the mean reward of the good others,
  R'_i = s_hat_i R_i + (1 - s_hat_i) sum_{j!=i} r_j R_j / G_i. The weight on
  each good other is 1 / (s + G_i): fewer good others, more weight on each.
- Reading B, ``reputation_linear``: s_hat_i = 1 - G_i / (s + N - 1), linear in
  the good count as the OCR's ``1 - (...) sum_j r_j`` suggests, and each good
  other gets the fixed Willis weight 1 / (s + N - 1).

With s = 1, N = 4 and one good other the own weight is 1/2 under A and 3/4
under B; with all good both give equal sharing (1/4 each). Binary or
continuous r both work.
"""

from __future__ import annotations

import numpy as np

from irmarl.validation import ConfigError

TRANSFORMS = ("selfish", "willis", "reputation", "reputation_linear")


def rescale_rewards(rewards: np.ndarray, reputations: np.ndarray, selfishness: float,
                    transform: str) -> np.ndarray:
    """Apply a reward transform to rewards of shape (..., N) with reputations (..., N)."""
    if transform == "selfish":
        return rewards.astype(np.float64, copy=True)
    if selfishness <= 0:
        raise ConfigError("selfishness", f"must be > 0, got {selfishness}")
    if transform == "willis":
        reputations = np.ones_like(rewards)
    elif transform not in TRANSFORMS:
        raise ConfigError("transform", f"must be one of {TRANSFORMS}, got {transform!r}")
    weighted = reputations * rewards
    from_good_others = weighted.sum(-1, keepdims=True) - weighted  # sum_{j!=i} r_j R_j
    good_others = reputations.sum(-1, keepdims=True) - reputations  # G_i
    if transform == "reputation_linear":
        scale = selfishness + rewards.shape[-1] - 1
        return (1.0 - good_others / scale) * rewards + from_good_others / scale
    return (selfishness * rewards + from_good_others) / (selfishness + good_others)
