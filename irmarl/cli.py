"""``irmarl`` command line: train, eval, reproduce, export-scene, bench.

    irmarl train train/ssg_irppo.toml --seed 2 --env.cost 2 [--resume]
    irmarl eval runs/ssg_irppo/seed1/checkpoint.pt --backend physics --episodes 5
    irmarl reproduce fig2            # also: phase, ssh
    irmarl export-scene scene_out/ --game ssg
"""

from __future__ import annotations

import argparse
import json
import sys

from irmarl.config import ConfigError


def _train(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="irmarl train", description="Train IPPO / IR-PPO from a TOML config; "
                                     "any config key can be overridden with --key value (env fields: --env.key).")
    parser.add_argument("config", help="a TOML file, or the name of one in train/ (e.g. ssg_irppo)")
    parser.add_argument("--resume", action="store_true", help="continue from the run's last checkpoint")
    known, rest = parser.parse_known_args(argv)
    from irmarl.resources import train_config
    from irmarl.run_config import load_run_config
    from irmarl.runs import train

    try:
        path = train_config(known.config)
    except FileNotFoundError as err:
        raise ConfigError("config", str(err)) from None
    args, env = load_run_config(path, rest)
    out = train(args, env, resume=known.resume)
    print(f"run written to {out}")
    return 0


def _eval(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="irmarl eval", description="Evaluate a checkpoint on either backend.")
    parser.add_argument("checkpoint")
    parser.add_argument("--backend", choices=("grid", "physics"), default="grid")
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--greedy", action="store_true", help="argmax actions instead of sampling")
    parser.add_argument("--random", action="store_true", help="also evaluate a uniform random policy")
    a = parser.parse_args(argv)
    from irmarl.evaluate import RandomPolicy, TrainedPolicy, evaluate

    policy = TrainedPolicy.load(a.checkpoint)
    rows = {"policy": evaluate(policy, policy.env_config, policy.args, a.backend, a.episodes, a.seed, a.greedy)}
    if a.random:
        rows["random"] = evaluate(RandomPolicy(policy.env_config.num_robots), policy.env_config, policy.args,
                                  a.backend, a.episodes, a.seed)
    print(json.dumps(rows, indent=2))
    return 0


def _reproduce(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="irmarl reproduce", description="Run one of the paper's experiments.")
    parser.add_argument("experiment", choices=("fig2", "phase", "ssh"))
    parser.add_argument("--out", default=None, help="output folder (default runs/<experiment>)")
    parser.add_argument("--seeds", type=int, default=None)
    parser.add_argument("--workers", type=int, default=2, help="parallel training processes")
    parser.add_argument("--total_steps", type=int, default=None)
    a = parser.parse_args(argv)
    from irmarl import reproduce

    out = a.out or f"runs/{a.experiment}"
    if a.experiment == "phase":
        summary = reproduce.phase(out, seeds=a.seeds or 2, workers=a.workers,
                                  total_steps=a.total_steps or 1_000_000)
    else:
        extra = ["--total_steps", str(a.total_steps)] if a.total_steps else []
        fn = reproduce.fig2 if a.experiment == "fig2" else reproduce.ssh
        summary = fn(out, seeds=a.seeds or 5, workers=a.workers, overrides=extra)
    print(json.dumps(summary, indent=2))
    return 0


def _export(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="irmarl export-scene",
                                     description="Write an assembled scene to standalone MJCF (for mujoco.viewer).")
    parser.add_argument("out_dir")
    parser.add_argument("--game", default="ssg")
    parser.add_argument("--num_robots", type=int, default=None)
    a = parser.parse_args(argv)
    from irmarl.config import make_config
    from irmarl.physics.scene import export_scene
    from irmarl.rules import make_game

    fields = {} if a.num_robots is None else {"num_robots": a.num_robots}
    config = make_config(a.game, **fields)
    path = export_scene(config, make_game(config).item_kinds, a.out_dir)
    print(f"wrote {path}\nview it with: python -m mujoco.viewer --mjcf={path}")
    return 0


def _bench(argv: list[str]) -> int:
    from irmarl import bench

    return bench.main(argv) or 0


COMMANDS = {"train": _train, "eval": _eval, "reproduce": _reproduce, "export-scene": _export, "bench": _bench}


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if not argv or argv[0] in ("-h", "--help") or argv[0] not in COMMANDS:
        print(__doc__.strip())
        print(f"\ncommands: {', '.join(COMMANDS)}")
        return 0 if not argv or argv[0] in ("-h", "--help") else 2
    try:
        return COMMANDS[argv[0]](argv[1:])
    except ConfigError as err:
        print(f"irmarl: config error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
