"""A tiny sweep through the CLI on a local Ray instance: every trial's metrics exist, failures are reported."""

import csv

import pytest

from irmarl.cli import main as cli
from irmarl.experiments.sweep import load_sweep
from irmarl.games.config import ConfigError
from irmarl.training.runs import read_metrics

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


def test_tiny_sweep_through_the_cli_on_local_ray(tmp_path, capsys):
    """irmarl sweep FILE: a real local Ray instance runs every trial; a failing one is reported."""
    pytest.importorskip("ray")
    spec = tmp_path / "sweep.toml"
    spec.write_text(TINY.format(runs=tmp_path / "runs"))
    assert len(load_sweep(spec).trials) == 4
    # a file where one trial's run directory should go makes that trial fail on every try
    blocker = tmp_path / "runs" / "tiny" / "ssg_irppo" / "seed2"
    blocker.parent.mkdir(parents=True)
    blocker.write_text("not a directory")
    assert cli(["sweep", str(spec), "--num_cpus", "2"]) == 1  # one trial failed
    printed = capsys.readouterr().out
    table = [line.split() for line in printed.splitlines() if " seed " in line and not line.startswith("[")]
    assert "3/4 trials ok" in printed and [row[3] for row in table].count("ok") == 3
    assert [row[3] for row in table].count("failed") == 1
    # the progress display of irmarl reproduce, fed by the Ray workers
    assert "[tiny] 4 runs, 0.0M environment steps" in printed and "[tiny] 3/4 runs ok" in printed
    assert "[tiny] done ssg_ippo seed 1: final return" in printed and "[tiny] FAILED ssg_irppo seed 2:" in printed
    summary = list(csv.DictReader(open(tmp_path / "runs" / "tiny" / "summary.csv")))
    assert [(r["config"], r["seed"], r["status"]) for r in summary] == [
        ("ssg_ippo", "1", "ok"), ("ssg_ippo", "2", "ok"), ("ssg_irppo", "1", "ok"), ("ssg_irppo", "2", "failed")]
    assert "seed2" in summary[3]["error"] or "Exists" in summary[3]["error"]
    for r in summary[:3]:
        rows = read_metrics(tmp_path / r["run_dir"] / "metrics.csv")
        assert len(rows) == 2 and float(r["env_steps"]) == rows[-1]["global_step"] == 400  # 200 per iteration
    assert (tmp_path / "runs" / "tiny" / "summary.png").stat().st_size > 0


def test_bad_sweeps_fail_before_running(tmp_path):
    spec = tmp_path / "s.toml"
    spec.write_text(TINY.format(runs=tmp_path) + '\n[grid]\n"env.cost" = [-1.0]\n')
    with pytest.raises(ConfigError, match="cost"):
        load_sweep(spec)
    spec.write_text('configs = ["ssg_ippo"]\nseedz = [1]\n')
    with pytest.raises(ConfigError, match="seedz"):
        load_sweep(spec)
