"""Run trained (or random) policies on either backend through the PettingZoo env.

Reputations evolve between evaluation episodes by the run's own norm, the
same way as in training, so a policy that reads the others' reputations sees
what it was trained on.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import torch

import irmarl
from irmarl.config import WorldConfig, make_config
from irmarl.constants import NUM_ACTIONS
from irmarl.ippo import COOP_EVENT, Args, RobotAgents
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

    def __call__(self, obs: np.ndarray, rng: np.random.Generator, greedy: bool = False) -> np.ndarray:
        with torch.no_grad():
            x = torch.as_tensor(np.asarray(obs, np.float32))[:, None, :]  # (N, 1, D)
            logits = self.agents._run(self.agents.actor, x)[:, 0]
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
             seed: int = 0, greedy: bool = False) -> dict[str, float]:
    """Mean per-robot return, items taken, cooperation and reputation over ``episodes``."""
    game = irmarl.config.game_name(args.game)
    env = irmarl.make_env(game, backend=backend, **dataclasses.asdict(env_config))
    norm = make_norm(args.norm if args.norm != "llm" else "threshold", args.norm_threshold)
    rng = np.random.default_rng(seed)
    n = env_config.num_robots
    reps = initial_reputations(args.initial_reputation, (n,), rng)
    returns, taken, coop, rep_log, lengths = [], [], [], [], []
    coop_key = COOP_EVENT[game]
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed * 100_003 + episode)
        env.set_reputations(reps)
        ret, acts, events, steps = np.zeros(n), np.zeros(n), {}, 0
        while env.agents:
            stacked = np.stack([obs[a] for a in env.possible_agents])
            actions = policy(stacked, rng, greedy)
            obs, rew, _, _, infos = env.step({a: int(actions[i]) for i, a in enumerate(env.possible_agents)})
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
    return {"episodes": episodes, "backend": backend, "return": float(returns.mean()),
            "return_std": float(returns.mean(1).std()), "taken_fraction": float(np.mean(taken)),
            "coop_per_episode": float(np.mean(coop)), "reputation": float(np.mean(rep_log)),
            "episode_length": float(np.mean(lengths))}
