"""The physics-settings study: its agreement is the agreement tool's, its stepping variants
simulate the same robots, and its verdict follows the 100% / 5 mm rule."""

from __future__ import annotations

import numpy as np
import pytest

from irmarl.games.config import make_config
from irmarl.tools.agreement import agreement
from irmarl.tools.physics_settings import (EpisodeRunner, Setting, SettingResult, cheapest_qualifying, study,
                                           table)

SSH = make_config("staghunt", max_steps=4)


def run(setting: Setting, config=SSH, episodes: int = 3) -> EpisodeRunner:
    runner = EpisodeRunner(setting, config, episodes, seed=0, group=2)
    while not runner.done:
        runner.step()
    return runner


@pytest.mark.parametrize("control_period", [2.4, 1.0])
def test_identical_episodes_are_those_of_the_agreement_tool(control_period):
    config = SSH.replace(control_period=control_period)  # 1.0 s: some moves are not finished in time
    runner = run(Setting("today"), config)
    tool = agreement("ssh", episodes=3, max_steps=4, control_period=control_period)
    assert runner.episodes == 3 and runner.identical == round(tool["identical_episodes"] * 3)
    assert (runner.identical == 3) == (control_period == 2.4)


def test_lockstep_and_rollout_drive_the_robots_as_each_world_alone():
    world = run(Setting("today"))
    for stepping in ("lockstep", "rollout"):
        other = run(Setting(stepping, stepping=stepping))
        assert other.identical == world.identical and other.world_steps == world.world_steps
        np.testing.assert_allclose(np.concatenate(other.errors), np.concatenate(world.errors), atol=1e-6)


def test_the_verdict_needs_every_episode_and_the_5_mm_limit():
    results = study([Setting("today"), Setting("20 ms", 0.02, 2)], episodes=1,
                    worlds={"SSH": SSH.replace(max_steps=3)})
    today, coarse = results
    assert today.qualifies and today.errors_mm.max() < 5
    assert not coarse.qualifies and coarse.errors_mm.max() > 5  # 20 ms steps leave robots centimetres off
    assert cheapest_qualifying(results) is None
    text = table(results)
    assert f"| {today.ms_per_step:.2f} | 1.00x |" in text and "| no |" in text
    close = SettingResult(Setting("a", 0.01, 5), today.ms_per_step * 0.5, np.array([4.0]), {"SSH": (1, 1)})
    missed = SettingResult(Setting("b", 0.01, 5), today.ms_per_step * 0.4, np.array([4.0]), {"SSH": (0, 1)})
    assert cheapest_qualifying([today, close, missed]) is close
