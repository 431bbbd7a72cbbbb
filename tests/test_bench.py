"""Smoke tests of the benchmark and backend-agreement tools (tiny sizes, no timing assertions)."""

from __future__ import annotations

import math

from irmarl.tools import bench as bench
from irmarl.tools.agreement import Mismatch, agreement, report


def test_agreement_returns_fractions() -> None:
    result = agreement("ssg", episodes=2, max_steps=10)
    for key in ("identical_episodes", "cell_agreement", "step_agreement", "reward_agreement"):
        assert 0.0 <= result[key] <= 1.0, key
    assert 0 < result["steps"] <= 2 * 10
    assert result["first_mismatch"] is None or isinstance(result["first_mismatch"], Mismatch)
    assert "identical episodes" in report(result)


def test_agreement_reports_a_forced_mismatch() -> None:
    # A control period far too short to cross a cell: the robots lag behind the grid.
    result = agreement("ssh", episodes=1, max_steps=3, control_period=0.2)
    assert result["cell_agreement"] < 1.0 and result["identical_episodes"] == 0.0
    mismatch = result["first_mismatch"]
    assert mismatch.kind == "cell" and mismatch.grid_cell != mismatch.physics_cell
    assert f"robot_{mismatch.robot}" in str(mismatch)


def test_grid_bench_returns_positive_rates() -> None:
    result = bench.bench_grid(num_robots=2, batch_sizes=(1, 4), target_seconds=0.005, repeats=1)
    assert result.pettingzoo_steps_per_s > 0 and result.pettingzoo_agent_steps_per_s > 0
    assert all(rate > 0 for rate in result.batched_agent_steps_per_s.values())
    assert result.speedup(4) > 0
    assert "BatchedGridEnv" in bench.grid_table(result)


def test_physics_bench_replays_the_env_exactly() -> None:
    result = bench.bench_physics(num_robots=2, n_steps=2, repeats=1, height=4, width=4, num_piles=2)
    assert result.replay_exact
    assert result.env_s_per_step > 0 and result.bare_s_per_step > 0 and result.drive_s_per_step > 0
    assert math.isfinite(result.ratio) and result.ratio > 0
    assert result.substeps_per_step > 0
    grid = bench.bench_grid(num_robots=2, batch_sizes=(bench.SCALING_BATCH,), target_seconds=0.005, repeats=1)
    assert "| 2 |" in bench.scaling_table([grid], [result])
    assert "yes" in bench.physics_table([result])


def test_worker_and_trainer_benchmarks_return_rates():
    from irmarl.tools.bench import bench_physics_workers, bench_trainer

    rates = bench_physics_workers(num_envs=2, n_steps=1, repeats=1)
    assert set(rates) == {1, 2} and min(rates.values()) > 0
    assert bench_trainer(iterations=1) > 0
