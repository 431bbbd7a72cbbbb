"""``irmarl`` command line: train, eval, reproduce, export-scene, bench, record, replay.

    irmarl train train/ssg_irppo.toml --seed 2 --env.cost 2 [--resume]
    irmarl eval runs/ssg_irppo/seed1/checkpoint.pt --backend physics --episodes 5
    irmarl reproduce fig2            # also: phase, ssh
    irmarl export-scene scene_out/ --game ssg
    irmarl record runs/ssg_irppo/seed1/checkpoint.pt --out episode.rrd --backend physics   # or --random
    irmarl replay episode.rrd        # the rerun viewer (record/replay need the rerun extra)
    irmarl eval CHECKPOINT --backend physics --randomize [--rand friction=0.4 ...]   # nominal vs randomized
    irmarl export CHECKPOINT --out exported/            # TorchScript + ONNX, checked against torch
    irmarl deploy-sim CHECKPOINT|policy.onnx|--scripted [--process] [--randomize]   # UDP deployment loop
    irmarl deploy-sim ... --transport dds [--domain_id 7] [--stamped]   # ROS 2 cmd_vel / odom over DDS
    irmarl record ... --format mcap --out episode_bag   # a ROS 2 bag (MCAP) instead of a rerun recording
"""

from __future__ import annotations

import argparse
import json
import sys

from irmarl.games.config import ConfigError


def _train(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="irmarl train", description="Train IPPO / IR-PPO from a TOML config; "
                                     "any config key can be overridden with --key value (env fields: --env.key).")
    parser.add_argument("config", help="a TOML file, or the name of one in train/ (e.g. ssg_irppo)")
    parser.add_argument("--resume", action="store_true", help="continue from the run's last checkpoint")
    known, rest = parser.parse_known_args(argv)
    from irmarl.resources import train_config
    from irmarl.training.run_config import load_run_config
    from irmarl.training.runs import train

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
    parser.add_argument("--randomize", action="store_true", help="physics: report the metrics without and with "
                        "domain randomization side by side")
    parser.add_argument("--rand", action="append", default=[], metavar="FIELD=VALUE",
                        help="a randomization range (irmarl.physics.randomize.RandomizationConfig), repeatable")
    a = parser.parse_args(argv)
    from irmarl.training.evaluate import RandomPolicy, TrainedPolicy, evaluate, evaluate_randomized

    if (a.randomize or a.rand) and a.backend != "physics":
        raise ConfigError("randomize", "needs --backend physics")
    policy = TrainedPolicy.load(a.checkpoint)
    policies = {"policy": (policy, a.greedy)}
    if a.random:
        policies["random"] = (RandomPolicy(policy.env_config.num_robots), False)
    rows = {}
    for name, (pol, greedy) in policies.items():
        if a.randomize or a.rand:
            from irmarl.physics.randomize import RandomizationConfig

            rows[name] = evaluate_randomized(pol, policy.env_config, policy.args, a.episodes, a.seed, greedy,
                                             RandomizationConfig.from_overrides(a.rand))
        else:
            rows[name] = evaluate(pol, policy.env_config, policy.args, a.backend, a.episodes, a.seed, greedy)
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
    from irmarl.experiments import reproduce as reproduce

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
    parser.add_argument("out", help="an .xml file, or a folder to write <folder>/irmarl_<game>.xml into")
    parser.add_argument("--game", default="ssg")
    parser.add_argument("--num_robots", type=int, default=None)
    a = parser.parse_args(argv)
    from irmarl.games.config import game_name as config_game_name
    from irmarl.games.config import make_config
    from irmarl.physics.scene import export_scene
    from irmarl.games.rules import make_game

    fields = {} if a.num_robots is None else {"num_robots": a.num_robots}
    config = make_config(a.game, **fields)
    from pathlib import Path

    out = Path(a.out) if a.out.endswith(".xml") else Path(a.out) / f"irmarl_{config_game_name(a.game)}.xml"
    path = export_scene(config, make_game(config).item_kinds, out)
    print(f"wrote {path}\nview it with: python -m mujoco.viewer --mjcf={path}")
    return 0


def _sweep(argv: list[str]) -> int:
    from irmarl.experiments import sweep as sweep

    return sweep.main(argv)


def _bench(argv: list[str]) -> int:
    from irmarl.tools import bench as bench

    return bench.main(argv) or 0


def _record(argv: list[str]) -> int:
    from irmarl.viz.record import record_main

    return record_main(argv)


def _replay(argv: list[str]) -> int:
    from irmarl.viz.record import replay_main

    return replay_main(argv)


def _export_policy(argv: list[str]) -> int:
    from irmarl.deploy.export import main as export_main

    return export_main(argv)


def _deploy_sim(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="irmarl deploy-sim", description="Run a policy through the "
                                     "deployment loop (UDP, or ROS 2 topics over DDS) against simulated robots "
                                     "on loopback and compare the episode with the same policy run directly "
                                     "in the physics env.")
    parser.add_argument("policy", nargs="?", help="a checkpoint, or an exported policy.onnx")
    parser.add_argument("--scripted", action="store_true", help="the nearest-item bring-up policy instead")
    parser.add_argument("--game", default="ssg", help="with --scripted")
    parser.add_argument("--config", default="{}", help="with --scripted: env config fields as JSON")
    parser.add_argument("--seed", type=int, default=0, help="episode layout seed")
    parser.add_argument("--greedy", action="store_true", help="argmax actions (default: sample, same seed)")
    parser.add_argument("--process", action="store_true", help="the robots in a separate process")
    parser.add_argument("--randomize", action="store_true", help="domain randomization on the robots")
    parser.add_argument("--rand", action="append", default=[], metavar="FIELD=VALUE")
    parser.add_argument("--transport", choices=("udp", "dds"), default="udp",
                        help="udp: JSON datagrams; dds: ROS 2 cmd_vel / odom topics (the ros2 extra)")
    from irmarl.deploy.dds_config import DdsSettings

    DdsSettings.add_arguments(parser)
    a = parser.parse_args(argv)
    from irmarl.games.config import make_config
    from irmarl.deploy.e2e import deploy_sim
    from irmarl.physics.randomize import RandomizationConfig

    if a.scripted:
        from irmarl.deploy.runtime import NearestItemPolicy
        from irmarl.games.rules import make_game

        config = make_config(a.game, **json.loads(a.config))
        policy = NearestItemPolicy(config, len(make_game(config).item_kinds))
    elif a.policy is None:
        raise ConfigError("policy", "give a checkpoint or policy.onnx, or --scripted")
    elif a.policy.endswith(".onnx"):
        from irmarl.deploy.export import OnnxPolicy

        policy = OnnxPolicy(a.policy)
        config = policy.env_config
    else:
        from irmarl.training.evaluate import TrainedPolicy

        policy = TrainedPolicy.load(a.policy)
        config = policy.env_config
    rand = RandomizationConfig.from_overrides(a.rand) if (a.randomize or a.rand) else None
    dds = DdsSettings.from_arguments(a) if a.transport == "dds" else None
    report = deploy_sim(policy, config, a.seed, a.greedy or a.scripted, randomization=rand, process=a.process,
                        transport=a.transport, dds=dds)
    print(json.dumps(report, indent=2))
    return 0 if report["items_match"] and report["cells_match"] else 1


COMMANDS = {"train": _train, "eval": _eval, "reproduce": _reproduce, "export-scene": _export, "bench": _bench,
            "record": _record, "replay": _replay, "sweep": _sweep}
COMMANDS.update({"export": _export_policy, "deploy-sim": _deploy_sim})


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
