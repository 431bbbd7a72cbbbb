"""The paper's experiments from one command: Figure 2, the c/b phase diagram, and SSH.

``irmarl reproduce fig2``   IPPO vs IR-PPO, 5 seeds each, on train/ssg_*.toml
``irmarl reproduce phase``  final cooperation of both over c/b (picks the payoffs)
``irmarl reproduce ssh``    the same comparison on the stag hunt

Seeds run in parallel processes (one torch thread each) to use every core.
"""

from __future__ import annotations

import json
import math
import multiprocessing as mp
import time
from pathlib import Path

import numpy as np

from irmarl.training.baselines import random_policy_metrics, theoretical_max_return
from irmarl.games.config import WorldConfig
from irmarl.resources import train_config
from irmarl.training.run_config import load_run_config
from irmarl.training.runs import METRICS, read_metrics, train_job

FINAL_WINDOW = 10  # iterations averaged for a run's "final" value


def _train_job(job: tuple[str, list[str]]) -> str:
    return str(train_job(*job))


def run_jobs(jobs: list[tuple[str, list[str]]], workers: int) -> list[Path]:
    """Train every (config, overrides) job, ``workers`` at a time; finished runs are resumed/skipped."""
    if workers <= 1:
        return [Path(_train_job(j)) for j in jobs]
    with mp.get_context("spawn").Pool(workers) as pool:
        return [Path(p) for p in pool.map(_train_job, jobs, chunksize=1)]


def final_value(out: Path, key: str = "return") -> float:
    rows = read_metrics(out / METRICS)
    values = [r[key] for r in rows[-FINAL_WINDOW:] if not math.isnan(r.get(key, math.nan))]
    return float(np.mean(values)) if values else math.nan


def plot_comparison(groups: dict[str, list[Path]], env_config: WorldConfig, path: Path, title: str,
                    key: str = "return", random_return: float | None = None) -> Path:
    """Mean (line) and std across seeds (shaded) of ``key`` against environment steps."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for label, runs in groups.items():
        curves = [read_metrics(r / METRICS) for r in runs]
        length = min(len(c) for c in curves)
        steps = np.array([row["global_step"] for row in curves[0][:length]])
        values = np.array([[row[key] for row in c[:length]] for c in curves])
        mean, std = np.nanmean(values, 0), np.nanstd(values, 0)
        ax.plot(steps, mean, label=f"{label} ({len(runs)} seeds)")
        ax.fill_between(steps, mean - std, mean + std, alpha=0.25)
    ax.axhline(theoretical_max_return(env_config), color="green", ls="--", label="theoretical max")
    if random_return is not None:
        ax.axhline(random_return, color="gray", ls=":", label="random policy")
    ax.set_xlabel("environment steps")
    ax.set_ylabel("mean episodic reward per robot")
    ax.set_title(title)
    ax.legend(loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def describe(args, env: WorldConfig) -> str:
    """Plot title: the game and the numbers that define the experiment."""
    if args.game == "snowdrift":
        items = f"{env.num_piles} piles, b = {env.benefit:g}, c = {env.cost:g}"
    else:
        items = f"{env.num_hares} hares, {env.num_stags} stags"
    return (f"{args.game}: {env.num_robots} robots, {items}, {env.height}x{env.width}, s = {args.selfishness:g}, "
            f"{args.norm} norm")


def compare(name: str, configs: dict[str, str], out: Path, seeds: int, workers: int,
            overrides: list[str]) -> dict:
    """Train each labelled config for ``seeds`` seeds, plot, and summarise the final returns."""
    start = time.perf_counter()
    jobs, labels = [], []
    for label, config in configs.items():
        for seed in range(1, seeds + 1):
            jobs.append((config, ["--runs_dir", str(out), "--seed", str(seed), "--quiet", "true", *overrides]))
            labels.append(label)
    runs = run_jobs(jobs, workers)
    groups: dict[str, list[Path]] = {}
    for label, run in zip(labels, runs):
        groups.setdefault(label, []).append(run)
    cfg = load_run_config(next(iter(configs.values())), overrides)
    args, env = cfg.args, cfg.env
    rnd = random_policy_metrics(env, episodes=1024)
    best = theoretical_max_return(env)
    plot_comparison(groups, env, out / f"{name}.png", describe(args, env), random_return=rnd["return"])
    summary = {"random_return": rnd["return"], "theoretical_max": best,
               "wall_time_s": time.perf_counter() - start}
    for label, runs_of in groups.items():
        finals = [final_value(r) for r in runs_of]
        steps = read_metrics(runs_of[0] / METRICS)[-1]["global_step"]
        summary[label] = {"final_return": finals, "mean": float(np.mean(finals)),
                          "fraction_of_max": [f / best for f in finals],
                          "taken_fraction": [final_value(r, "taken_fraction") for r in runs_of],
                          "env_steps_per_run": steps}
    (out / f"{name}_summary.json").write_text(json.dumps(summary, indent=2))
    return summary


def fig2(out: str = "runs/fig2", seeds: int = 5, workers: int = 2, overrides: list[str] | None = None) -> dict:
    out_dir = Path(out)
    out_dir.mkdir(parents=True, exist_ok=True)
    summary = compare("fig2", {"IPPO": str(train_config("ssg_ippo")), "IR-PPO": str(train_config("ssg_irppo"))},
                      out_dir, seeds, workers, overrides or [])
    ir, ip = summary["IR-PPO"], summary["IPPO"]
    summary["acceptance"] = {
        "irppo_mean_at_least_90pct_of_max": ir["mean"] >= 0.9 * summary["theoretical_max"],
        "irppo_every_seed_above_80pct": min(ir["fraction_of_max"]) > 0.8,
        "ippo_below_random": ip["mean"] < summary["random_return"],
    }
    (out_dir / "fig2_summary.json").write_text(json.dumps(summary, indent=2))
    return summary


def ssh(out: str = "runs/ssh", seeds: int = 5, workers: int = 2, overrides: list[str] | None = None) -> dict:
    out_dir = Path(out)
    out_dir.mkdir(parents=True, exist_ok=True)
    return compare("ssh", {"IPPO": str(train_config("ssh_ippo")), "IR-PPO": str(train_config("ssh_irppo"))},
                   out_dir, seeds, workers, overrides or [])


def phase(out: str = "runs/phase", ratios: tuple[float, ...] = (0.5, 1.0, 1.25, 1.5, 2.0, 3.0),
          seeds: int = 2, workers: int = 2, total_steps: int = 1_000_000) -> dict:
    """Final fraction of piles cleared by IPPO and IR-PPO for each cost/benefit ratio (b = 1)."""
    out_dir = Path(out)
    out_dir.mkdir(parents=True, exist_ok=True)
    jobs, keys = [], []
    for ratio in ratios:
        for label, config in (("IPPO", "ssg_ippo"), ("IR-PPO", "ssg_irppo")):
            for seed in range(1, seeds + 1):
                jobs.append((str(train_config(config)),
                             ["--runs_dir", str(out_dir / f"cb{ratio:g}"), "--seed", str(seed), "--quiet", "true",
                              "--total_steps", str(total_steps), "--env.benefit", "1.0", "--env.cost", str(ratio)]))
                keys.append((ratio, label))
    runs = run_jobs(jobs, workers)
    table: dict[str, dict[str, list[float]]] = {}
    for (ratio, label), run in zip(keys, runs):
        table.setdefault(f"{ratio:g}", {}).setdefault(label, []).append(final_value(run, "taken_fraction"))
    env = load_run_config(train_config("ssg_ippo")).env
    rnd = random_policy_metrics(env, episodes=1024)["taken_fraction"]

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for label in ("IPPO", "IR-PPO"):
        means = [np.mean(table[f"{r:g}"][label]) for r in ratios]
        stds = [np.std(table[f"{r:g}"][label]) for r in ratios]
        ax.errorbar(ratios, means, yerr=stds, marker="o", capsize=3, label=label)
    ax.axhline(rnd, color="gray", ls=":", label="random policy")
    ax.axvline(1.0, color="k", lw=0.5)
    ax.set_xlabel("cost / benefit (c / b)")
    ax.set_ylabel("final fraction of piles cleared")
    ax.set_title(f"SSG phase diagram ({total_steps:.0e} steps, {seeds} seeds)")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out_dir / "phase.png", dpi=110)
    plt.close(fig)
    summary = {"random_taken_fraction": rnd, "total_steps": total_steps, "seeds": seeds, "table": table}
    (out_dir / "phase_summary.json").write_text(json.dumps(summary, indent=2))
    return summary
