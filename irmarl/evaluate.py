"""Run trained (or random) policies on either backend through the PettingZoo env.

Reputations evolve between evaluation episodes by the run's own norm, the
same way as in training, so a policy that reads the others' reputations sees
what it was trained on.

On the physics backend :func:`evaluate` also reports how well the low-level
controller realised the grid actions: ``tracking_error_*`` (distance [m] of a
robot from its target cell centre at the end of each control period) and
``miss_rate`` (fraction of robot actions that did not end in their target
cell; ``move_miss_rate`` counts moves only). :func:`evaluate_randomized` runs
the same episodes with and without domain randomization, side by side.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import torch

import irmarl
from irmarl.config import WorldConfig, make_config
from irmarl.constants import NUM_ACTIONS
from irmarl.ippo import Args, RobotAgents
from irmarl.reputation import Interactions, initial_reputations, make_norm


class TrainedPolicy:
    """The robots' actors from a checkpoint; ``policy(obs (N, D)) -> actions (N,)``."""

    def __init__(self, state: dict):
        self.args = Args(**state["args"])
        env_fields = dict(state["env_config"])
        self.env_config: WorldConfig = make_config(self.args.game, **env_fields)
        probe = irmarl.make_env(self.args.game, **env_fields)
        obs_dim = probe.observation_space(probe.possible_agents[0]).shape[0]
        self.agents = RobotAgents(self.env_config.num_robots, obs_dim, self.args.hidden_size,
                                  self.args.share_parameters)
        self.agents.load_state_dict(state["agents"])
        self.agents.eval()

    @classmethod
    def load(cls, path: str | Path) -> "TrainedPolicy":
        from irmarl.runs import load_checkpoint

        return cls(load_checkpoint(path))

    def logits(self, obs: np.ndarray) -> torch.Tensor:
        """Actor logits (N, NUM_ACTIONS) of observations (N, D), robot i's network on row i."""
        with torch.no_grad():
            x = torch.as_tensor(np.asarray(obs, np.float32))[:, None, :]  # (N, 1, D)
            return self.agents._run(self.agents.actor, x)[:, 0]

    def __call__(self, obs: np.ndarray, rng: np.random.Generator, greedy: bool = False) -> np.ndarray:
        logits = self.logits(obs)
        if greedy:
            return logits.argmax(-1).numpy()
        probs = torch.softmax(logits.double(), -1).numpy()
        return np.array([rng.choice(NUM_ACTIONS, p=p / p.sum()) for p in probs])


class RandomPolicy:
    def __init__(self, num_robots: int):
        self.num_robots = num_robots

    def __call__(self, obs: np.ndarray, rng: np.random.Generator, greedy: bool = False) -> np.ndarray:
        return rng.integers(0, NUM_ACTIONS, self.num_robots)


def evaluate(policy, env_config: WorldConfig, args: Args, backend: str = "grid", episodes: int = 10,
             seed: int = 0, greedy: bool = False, randomization=None) -> dict[str, float]:
    """Mean per-robot return, items taken, cooperation and reputation over ``episodes``
    (physics: also the controller's tracking error and miss rate; ``randomization`` an
    optional :class:`irmarl.physics.randomize.RandomizationConfig`)."""
    game = irmarl.config.game_name(args.game)
    env = irmarl.make_env(game, backend=backend, randomization=randomization, **dataclasses.asdict(env_config))
    physics = backend == "physics"
    errors, misses, move_misses, moves = [], 0, 0, 0
    norm = make_norm(args.norm if args.norm != "llm" else "threshold", args.norm_threshold)
    rng = np.random.default_rng(seed)
    n = env_config.num_robots
    reps = initial_reputations(args.initial_reputation, (n,), rng)
    returns, taken, coop, rep_log, lengths = [], [], [], [], []
    coop_key = env.game.coop_event
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed * 100_003 + episode)
        env.set_reputations(reps)
        ret, acts, events, steps = np.zeros(n), np.zeros(n), {}, 0
        while env.agents:
            stacked = np.stack([obs[a] for a in env.possible_agents])
            actions = policy(stacked, rng, greedy)
            start = env.state.robot_cells[0].copy()
            obs, rew, _, _, infos = env.step({a: int(actions[i]) for i, a in enumerate(env.possible_agents)})
            if physics:
                world = env.world
                errors.append(world.last_tracking_error.copy())
                missed = (world.last_target_cells != env.state.robot_cells[0]).any(-1)
                moved = (world.last_target_cells != start).any(-1)
                misses += int(missed.sum())
                move_misses += int((missed & moved).sum())
                moves += int(moved.sum())
            ret += [rew[a] for a in env.possible_agents]
            acts += [infos[a][coop_key] for a in env.possible_agents]
            for key in env.game.event_names:
                events[key] = events.get(key, 0) + sum(infos[a][key] for a in env.possible_agents)
            steps += 1
        returns.append(ret)
        coop.append(acts.sum())
        taken.append(int((~env.state.item_alive[0]).sum()) / len(env.game.item_kinds))
        rep_log.append(reps.mean())
        lengths.append(steps)
        data = Interactions(game, acts[None], {coop_key: acts[None]}, ret[None], np.ones(1), reps[None])
        reps = np.asarray(norm(data), np.float32)[0]
    env.close()
    returns = np.array(returns)
    result = {"episodes": episodes, "backend": backend, "return": float(returns.mean()),
              "return_std": float(returns.mean(1).std()), "taken_fraction": float(np.mean(taken)),
              "coop_per_episode": float(np.mean(coop)), "reputation": float(np.mean(rep_log)),
              "episode_length": float(np.mean(lengths))}
    if physics:
        err = np.concatenate(errors) if errors else np.zeros(1)
        actions_taken = err.size
        result.update({"randomized": randomization is not None,
                       "tracking_error_mean": float(err.mean()), "tracking_error_p95": float(np.quantile(err, 0.95)),
                       "tracking_error_max": float(err.max()), "miss_rate": misses / max(actions_taken, 1),
                       "move_miss_rate": move_misses / max(moves, 1), "robot_actions": actions_taken,
                       "moves": moves})
    return result


def evaluate_randomized(policy, env_config: WorldConfig, args: Args, episodes: int = 10, seed: int = 0,
                        greedy: bool = False, randomization=None) -> dict[str, dict[str, float]]:
    """The same episodes (layouts, reputations, policy samples) on the physics backend with the
    nominal robot and with domain randomization: ``{"nominal": ..., "randomized": ...}``."""
    from irmarl.physics.randomize import RandomizationConfig

    randomization = randomization if randomization is not None else RandomizationConfig()
    return {"nominal": evaluate(policy, env_config, args, "physics", episodes, seed, greedy),
            "randomized": evaluate(policy, env_config, args, "physics", episodes, seed, greedy, randomization),
            "randomization": dataclasses.asdict(randomization)}
