"""irmarl: indirect reciprocity for multi-robot reinforcement learning."""

from irmarl.games.config import ConfigError, SnowdriftConfig, StagHuntConfig, make_config

__all__ = ["ConfigError", "SnowdriftConfig", "StagHuntConfig", "make_config", "make_env"]
__version__ = "0.1.0"


def make_env(game: str, backend: str = "grid", render_mode: str | None = None, randomization=None, **config):
    """Create a PettingZoo ``ParallelEnv`` of ``game`` ("snowdrift"/"ssg" or "staghunt"/"ssh")
    on ``backend`` ("grid" or "physics"); ``config`` fields go to the game's config dataclass.
    ``randomization``: an optional physics RandomizationConfig (off by default)."""
    from irmarl.envs.parallel_env import IRMarlEnv

    return IRMarlEnv(make_config(game, **config), backend=backend, render_mode=render_mode,
                     randomization=randomization)
