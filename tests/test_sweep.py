"""A tiny sweep on a local Ray instance: every trial's metrics exist, failures are reported."""

import csv

import pytest

from irmarl.games.config import ConfigError
from irmarl.training.runs import read_metrics
from irmarl.experiments.sweep import load_sweep, run_sweep

TINY = """
name = "tiny"
configs = ["ssg_ippo", "ssg_irppo"]
seeds = [1, 2]
runs_dir = "{runs}"
max_retries = 1
[overrides]
total_steps = 400
num_envs = 8
num_steps = 25
num_minibatches = 2
"env.max_steps" = 25
"""


def test_tiny_sweep_on_local_ray(tmp_path):
    ray = pytest.importorskip("ray")
    spec = tmp_path / "sweep.toml"
    spec.write_text(TINY.format(runs=tmp_path / "runs"))
    sweep = load_sweep(spec)
    assert len(sweep.trials) == 4
    # a file where one trial's run directory should go makes that trial fail on every try
    blocker = tmp_path / "runs" / "tiny" / "ssg_irppo" / "seed2"
    blocker.parent.mkdir(parents=True)
    blocker.write_text("not a directory")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        rows = run_sweep(sweep)
    finally:
        ray.shutdown()
    assert [r["status"] for r in rows] == ["ok", "ok", "ok", "failed"]
    assert "seed2" in rows[3]["error"] or "Exists" in rows[3]["error"]
    for r in rows[:3]:
        assert len(read_metrics(tmp_path / r["run_dir"] / "metrics.csv")) == 2
    summary = list(csv.DictReader(open(tmp_path / "runs" / "tiny" / "summary.csv")))
    assert [r["status"] for r in summary] == ["ok", "ok", "ok", "failed"]
    assert (tmp_path / "runs" / "tiny" / "summary.png").stat().st_size > 0


def test_bad_sweeps_fail_before_running(tmp_path):
    spec = tmp_path / "s.toml"
    spec.write_text(TINY.format(runs=tmp_path) + '\n[grid]\n"env.cost" = [-1.0]\n')
    with pytest.raises(ConfigError, match="cost"):
        load_sweep(spec)
    spec.write_text('configs = ["ssg_ippo"]\nseedz = [1]\n')
    with pytest.raises(ConfigError, match="seedz"):
        load_sweep(spec)
