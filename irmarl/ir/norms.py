"""Reputation norms: who is good for the next episode or batch.

A norm maps a finished episode's (or batch's) :class:`Interactions` to each
robot's next reputation. "Cooperative acts" are piles cleared in SSG and stag
participations in SSH.
``threshold``      good iff acts >= threshold (the paper's rule).
``image_scoring``  good iff acts > 0 and acts >= fraction x the group's mean
                   (Nowak & Sigmund 1998, scored relative to the group).
``stern_judging``  second order: helping a mostly-good group or refusing a
                   mostly-bad one is good; the other two are bad (Pacheco,
                   Santos & Chalub 2006). The recipients of a public good are
                   all the others, so "mostly good" is the majority of the
                   others' reputations in force.
``simple_standing`` second order, more lenient: helping is always good,
                   refusing is good only towards a mostly-bad group.
``continuous``     reputation = min(1, acts / threshold) in [0, 1].
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Protocol

import numpy as np

NORMS = ("threshold", "image_scoring", "stern_judging", "simple_standing", "continuous")
INITIAL = ("good", "bad", "random")


@dataclass
class Interactions:
    """What a norm sees of E finished episodes (or batches) of N robots."""

    game: str  # "snowdrift" or "staghunt"
    coop: np.ndarray  # (E, N) cooperative acts per robot
    events: dict[str, np.ndarray]  # event name -> (E, N) counts
    returns: np.ndarray  # (E, N) raw returns
    episodes: np.ndarray  # (E,) episodes covered by each record (1 for an episode)
    previous: np.ndarray  # (E, N) reputations that were in force
    extra: dict = field(default_factory=dict)  # free-form context for richer norms (e.g. an LLM)


class Norm(Protocol):
    """Next reputations (E, N) in [0, 1] from finished interactions."""

    def __call__(self, data: Interactions) -> np.ndarray: ...


def _acts_per_episode(data: Interactions) -> np.ndarray:
    return data.coop / np.maximum(data.episodes, 1)[:, None]


def _others_mostly_good(previous: np.ndarray) -> np.ndarray:
    n = previous.shape[-1]
    others = (previous.sum(-1, keepdims=True) - previous) / max(n - 1, 1)
    return others >= 0.5


@dataclass
class ThresholdNorm:
    threshold: float = 1.0

    def __call__(self, data: Interactions) -> np.ndarray:
        return (_acts_per_episode(data) >= self.threshold).astype(np.float32)


@dataclass
class ImageScoringNorm:
    fraction: float = 1.0

    def __call__(self, data: Interactions) -> np.ndarray:
        acts = _acts_per_episode(data)
        mean = acts.mean(-1, keepdims=True)
        return ((acts > 0) & (acts >= self.fraction * mean)).astype(np.float32)


@dataclass
class SternJudgingNorm:
    threshold: float = 1.0

    def __call__(self, data: Interactions) -> np.ndarray:
        helped = _acts_per_episode(data) >= self.threshold
        return (helped == _others_mostly_good(data.previous)).astype(np.float32)


@dataclass
class SimpleStandingNorm:
    threshold: float = 1.0

    def __call__(self, data: Interactions) -> np.ndarray:
        helped = _acts_per_episode(data) >= self.threshold
        return (helped | ~_others_mostly_good(data.previous)).astype(np.float32)


@dataclass
class ContinuousNorm:
    threshold: float = 1.0

    def __call__(self, data: Interactions) -> np.ndarray:
        return np.clip(_acts_per_episode(data) / self.threshold, 0.0, 1.0).astype(np.float32)


_NORMS: dict[str, Callable[[float], Norm]] = {
    "threshold": ThresholdNorm,
    "image_scoring": ImageScoringNorm,
    "stern_judging": SternJudgingNorm,
    "simple_standing": SimpleStandingNorm,
    "continuous": ContinuousNorm,
}


def make_norm(name: str, threshold: float = 1.0) -> Norm:
    """A built-in norm by name; ``threshold`` is its parameter (acts, or fraction for image scoring)."""
    try:
        return _NORMS[name](threshold)
    except KeyError:
        raise ValueError(f"norm: must be one of {sorted(_NORMS)}, got {name!r}") from None


def initial_reputations(kind: str, shape: tuple[int, ...], rng: np.random.Generator) -> np.ndarray:
    """Reputations before any evaluation: all good, all bad, or fair coin flips."""
    if kind == "good":
        return np.ones(shape, np.float32)
    if kind == "bad":
        return np.zeros(shape, np.float32)
    if kind == "random":
        return (rng.random(shape) < 0.5).astype(np.float32)
    raise ValueError(f"initial_reputation: must be one of {INITIAL}, got {kind!r}")
