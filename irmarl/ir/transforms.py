"""Reward transforms: how reputations rescale every step's rewards.

Reward transforms (applied to every step's rewards inside the rollout)
----------------------------------------------------------------------
``selfish``     R'_i = R_i (plain IPPO).
``willis``      R'_i = (s R_i + sum_{j!=i} R_j) / (s + N - 1), the constant
                reward exchange of Willis et al. (2025) in ratio form.
``reputation``  R'_i = (s R_i + sum_{j!=i} r_j R_j) / (s + sum_{j!=i} r_j).

Reading of the paper's eq. (1)-(2). The OCR gives
``R'_i(r) = s_hat_i(r) R_i + (1 - s_hat_i(r)) * (...) sum_{j!=i} r_j R_j`` with
a damaged normaliser, and ``s_hat_i(r) = 1 - (...) sum_{j!=i} r_j``. The only
reading that (a) is a convex combination of the agent's own reward and the
*good* others' rewards, (b) reduces to Willis et al. when every r_j = 1 (the
paper says so explicitly) and (c) leaves the agent selfish when nobody else
is good, is s_hat_i = s / (s + G_i) with G_i = sum_{j!=i} r_j, and the rest of
the weight on the mean reward of the good others:
    R'_i = s_hat_i R_i + (1 - s_hat_i) * sum_{j!=i} r_j R_j / G_i
         = (s R_i + sum_{j!=i} r_j R_j) / (s + G_i).
With s = 1 and everyone good this is equal sharing; binary or continuous r
both work.
"""

from __future__ import annotations

import numpy as np

from irmarl.validation import ConfigError

TRANSFORMS = ("selfish", "willis", "reputation")


def rescale_rewards(rewards: np.ndarray, reputations: np.ndarray, selfishness: float,
                    transform: str) -> np.ndarray:
    """Apply a reward transform to rewards of shape (..., N) with reputations (..., N)."""
    if transform == "selfish":
        return rewards.astype(np.float64, copy=True)
    if selfishness <= 0:
        raise ConfigError("selfishness", f"must be > 0, got {selfishness}")
    if transform == "willis":
        reputations = np.ones_like(rewards)
    elif transform != "reputation":
        raise ConfigError("transform", f"must be one of {TRANSFORMS}, got {transform!r}")
    weighted = reputations * rewards
    numerator = selfishness * rewards + weighted.sum(-1, keepdims=True) - weighted
    denominator = selfishness + reputations.sum(-1, keepdims=True) - reputations
    return numerator / denominator
