"""Independent PPO with indirect reciprocity (IR-PPO), CleanRL style.

One actor-critic per robot (no parameter sharing unless asked), no
centralised critic. Plain IPPO and IR-PPO are this same trainer with a
different reward transform (irmarl.ir): the transform rescales every
step's rewards inside the rollout using the reputations in force for that
episode (or batch), and a norm turns each finished episode's (or batch's)
cooperative acts into the next reputations.

The robots' networks are stacked: each layer holds one weight matrix per
robot and runs all robots in one batched matmul, so N independent policies
cost about as much as one. Gradient clipping is per robot, so no robot's
update depends on another's gradients.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field

import numpy as np
import torch
import torch.nn as nn
from torch.distributions import Categorical

from irmarl.games.config import WorldConfig
from irmarl.games.constants import NUM_ACTIONS
from irmarl.envs.grid import BatchedGridEnv
from irmarl.ir.llm.config import LLMConfig
from irmarl.ir import (INITIAL, NORMS, TRANSFORMS, Interactions, Norm, initial_reputations, make_norm,
                       rescale_rewards)

LLM_METRICS = ("calls", "cache_hits", "retries", "fallbacks", "fallback_rate", "latency_mean_s", "latency_p95_s")


@dataclass
class Args:
    name: str = "ssg_irppo"
    """Run name: results go to <runs_dir>/<name>/seed<seed>/."""
    game: str = "snowdrift"
    """Game: snowdrift (ssg) or staghunt (ssh); its fields come from the config's [env] table."""
    seed: int = 1
    """Seeds the environments, the reputations and torch."""
    runs_dir: str = "runs"
    """Folder that holds all runs."""
    total_steps: int = 2_000_000
    """Environment steps to train for (grid steps x parallel worlds)."""
    num_envs: int = 64
    """Parallel worlds in the batched grid backend."""
    num_steps: int = 50
    """Rollout length per world per iteration."""
    transform: str = "reputation"
    """Reward transform: selfish (plain IPPO), willis or reputation (IR-PPO)."""
    selfishness: float = 1.0
    """s, the baseline selfishness of the willis and reputation transforms."""
    norm: str = "threshold"
    """Reputation norm: threshold, image_scoring, stern_judging, simple_standing, continuous, llm."""
    norm_threshold: float = 1.0
    """The norm's parameter: cooperative acts per episode to be good (image_scoring: fraction of the mean)."""
    norm_period: str = "episode"
    """When reputations are re-evaluated: after each episode of each world, or after each batch."""
    initial_reputation: str = "good"
    """Reputations before the first evaluation: good, bad or random."""
    learning_rate: float = 2.5e-4
    """Adam learning rate."""
    anneal_lr: bool = True
    """Anneal the learning rate linearly to zero."""
    gamma: float = 0.99
    """Discount factor."""
    gae_lambda: float = 0.95
    """GAE lambda."""
    num_minibatches: int = 4
    """Minibatches per epoch."""
    update_epochs: int = 4
    """PPO epochs per iteration."""
    norm_adv: bool = True
    """Normalise advantages per robot and minibatch."""
    clip_coef: float = 0.2
    """PPO surrogate clipping."""
    clip_vloss: bool = True
    """Clip the value loss as in CleanRL."""
    ent_coef: float = 0.01
    """Entropy bonus."""
    vf_coef: float = 0.5
    """Value loss weight."""
    max_grad_norm: float = 0.5
    """Gradient norm limit, per robot."""
    hidden_size: int = 64
    """Width of the two hidden layers of actor and critic."""
    share_parameters: bool = False
    """One network for all robots (the default is one per robot)."""
    checkpoint_every: int = 1
    """Iterations between checkpoints (atomic, always one on the last iteration)."""
    quiet: bool = False
    """No progress bar (CI)."""
    torch_threads: int = 1
    """torch intra-op threads; 1 lets seeds run in parallel processes."""
    rerun: str = "off"
    """Stream training to rerun: off, save (an .rrd in the run directory), spawn (a viewer) or connect."""
    rerun_eval_every: int = 50
    """With rerun on: record one evaluation episode every this many iterations."""
    llm: LLMConfig = field(default_factory=LLMConfig)
    """The LLM evaluator's settings (norm = "llm"), the [llm] table of a config; see irmarl.ir.llm.config."""

    def __post_init__(self) -> None:
        if isinstance(self.llm, dict):  # loaded back from a checkpoint or a TOML table
            self.llm = LLMConfig(**self.llm)

    def validate(self) -> None:
        from irmarl.games.config import ConfigError

        checks = {
            "transform": self.transform in TRANSFORMS,
            "norm": self.norm in NORMS or self.norm == "llm",
            "norm_period": self.norm_period in ("episode", "batch"),
            "initial_reputation": self.initial_reputation in INITIAL,
            "rerun": self.rerun in ("off", "save", "spawn", "connect"),
        }
        for key, ok in checks.items():
            if not ok:
                raise ConfigError(key, f"unknown value {getattr(self, key)!r}")
        positive_ints = ("total_steps", "num_envs", "num_steps", "num_minibatches", "update_epochs",
                         "hidden_size", "checkpoint_every", "torch_threads", "rerun_eval_every")
        for key in positive_ints:
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ConfigError(key, f"must be an integer >= 1, got {value!r}")
        if self.num_envs * self.num_steps % self.num_minibatches:
            raise ConfigError("num_minibatches", f"must divide num_envs * num_steps = "
                              f"{self.num_envs * self.num_steps}")
        for key, low, high in (("learning_rate", 0, 1), ("gamma", 0, 1), ("gae_lambda", 0, 1),
                               ("clip_coef", 0, 10), ("ent_coef", 0, 10), ("vf_coef", 0, 100),
                               ("max_grad_norm", 0, 1e6), ("selfishness", 0, 1e6),
                               ("norm_threshold", 0, 1e6)):
            value = getattr(self, key)
            if not isinstance(value, (int, float)) or isinstance(value, bool) or not low < value <= high:
                raise ConfigError(key, f"must be in ({low}, {high}], got {value!r}")


# ---------------------------------------------------------------------------
# Networks: N independent MLPs evaluated with batched matmuls
# ---------------------------------------------------------------------------
class RobotLinear(nn.Module):
    """``copies`` independent linear layers; input (copies, M, in) -> (copies, M, out)."""

    def __init__(self, copies: int, fan_in: int, fan_out: int, std: float = math.sqrt(2)):
        super().__init__()
        weight = torch.empty(copies, fan_out, fan_in)
        for w in weight:
            nn.init.orthogonal_(w, std)
        self.weight = nn.Parameter(weight.transpose(1, 2).contiguous())
        self.bias = nn.Parameter(torch.zeros(copies, 1, fan_out))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.baddbmm(self.bias, x, self.weight)


def mlp(copies: int, fan_in: int, hidden: int, fan_out: int, out_std: float) -> nn.Sequential:
    return nn.Sequential(RobotLinear(copies, fan_in, hidden), nn.Tanh(),
                         RobotLinear(copies, hidden, hidden), nn.Tanh(),
                         RobotLinear(copies, hidden, fan_out, std=out_std))


class RobotAgents(nn.Module):
    """Actor and critic of every robot. Inputs are robot-major: (N, M, obs_dim)."""

    def __init__(self, num_robots: int, obs_dim: int, hidden: int = 64, share: bool = False):
        super().__init__()
        self.num_robots, self.obs_dim, self.share = num_robots, obs_dim, share
        copies = 1 if share else num_robots
        self.critic = mlp(copies, obs_dim, hidden, 1, out_std=1.0)
        self.actor = mlp(copies, obs_dim, hidden, NUM_ACTIONS, out_std=0.01)

    def _run(self, net: nn.Module, x: torch.Tensor) -> torch.Tensor:
        if self.share:
            n, m, d = x.shape
            return net(x.reshape(1, n * m, d)).reshape(n, m, -1)
        return net(x)

    def value(self, x: torch.Tensor) -> torch.Tensor:
        return self._run(self.critic, x).squeeze(-1)

    def act(self, x: torch.Tensor, action: torch.Tensor | None = None):
        """(action, log_prob, entropy, value), each (N, M)."""
        dist = Categorical(logits=self._run(self.actor, x))
        if action is None:
            action = dist.sample()
        return action, dist.log_prob(action), dist.entropy(), self.value(x)


def clip_grad_norm_per_robot(params: list[nn.Parameter], max_norm: float) -> torch.Tensor:
    """Clip each robot's gradient (leading dimension) to ``max_norm``; returns the norms."""
    sq = sum(p.grad.reshape(p.shape[0], -1).pow(2).sum(1) for p in params if p.grad is not None)
    norms = sq.sqrt()
    scale = (max_norm / (norms + 1e-6)).clamp(max=1.0)
    for p in params:
        if p.grad is not None:
            p.grad.mul_(scale.view(-1, *([1] * (p.dim() - 1))))
    return norms


# ---------------------------------------------------------------------------
# Episode bookkeeping
# ---------------------------------------------------------------------------
@dataclass
class EpisodeTracker:
    """Running sums of every world's current episode, and the episodes finished this iteration."""

    num_envs: int
    num_robots: int
    event_names: tuple[str, ...]
    raw: np.ndarray = None
    scaled: np.ndarray = None
    events: dict = None
    length: np.ndarray = None
    finished: list = field(default_factory=list)

    def __post_init__(self):
        shape = (self.num_envs, self.num_robots)
        self.raw, self.scaled = np.zeros(shape), np.zeros(shape)
        self.events = {k: np.zeros(shape, np.int64) for k in self.event_names}
        self.length = np.zeros(self.num_envs, np.int64)

    def add(self, raw, scaled, events) -> None:
        self.raw += raw
        self.scaled += scaled
        for k, v in events.items():
            self.events[k] += v
        self.length += 1

    def finish(self, done: np.ndarray, reputations: np.ndarray) -> dict:
        """Close the episodes of worlds in ``done``; returns their records and clears them."""
        idx = np.flatnonzero(done)
        record = {"raw": self.raw[idx].copy(), "scaled": self.scaled[idx].copy(),
                  "events": {k: v[idx].copy() for k, v in self.events.items()},
                  "length": self.length[idx].copy(), "reputations": reputations[idx].copy()}
        if idx.size:
            self.finished.append(record)
        self.raw[idx] = self.scaled[idx] = 0.0
        for v in self.events.values():
            v[idx] = 0
        self.length[idx] = 0
        return record


def gini(values: np.ndarray) -> float:
    """Gini coefficient of non-negative-shifted values (0 = equal)."""
    v = np.sort(values - min(values.min(), 0.0))
    if v.sum() <= 0:
        return 0.0
    n = len(v)
    return float((2 * np.arange(1, n + 1) - n - 1) @ v / (n * v.sum()))


def summarize(records: list[dict], num_items: int, coop_event: str) -> dict[str, float]:
    """Metrics over the episodes finished in one iteration."""
    if not records:
        return {}  # the trainer fills the same keys with NaN
    raw = np.concatenate([r["raw"] for r in records])
    scaled = np.concatenate([r["scaled"] for r in records])
    events = {k: np.concatenate([r["events"][k] for r in records]) for k in records[0]["events"]}
    reps = np.concatenate([r["reputations"] for r in records])
    per_robot = raw.mean(0)
    out = {"episodes": float(len(raw)), "return": float(raw.mean()), "return_std": float(raw.mean(1).std()),
           "scaled_return": float(scaled.mean()),
           "taken_fraction": float(sum(v.sum() for k, v in events.items() if k != "stags")
                                   / (len(raw) * num_items)) if coop_event == "cleared" else 0.0,
           "coop_per_episode": float(events[coop_event].sum(1).mean()),
           "reputation": float(reps.mean()), "gini": gini(per_robot),
           "min_max_return": float(per_robot.min() / per_robot.max()) if per_robot.max() > 0 else 0.0,
           "episode_length": float(np.concatenate([r["length"] for r in records]).mean())}
    if coop_event == "stags":
        out["stag_hunters_per_episode"] = float(events["stags"].sum(1).mean())  # robots x stags caught
        out["hares_per_episode"] = float(events["hares"].sum(1).mean())
    for i, v in enumerate(events[coop_event].mean(0)):
        out[f"coop_robot_{i}"] = float(v)
    for i, v in enumerate(per_robot):
        out[f"return_robot_{i}"] = float(v)
    return out


# ---------------------------------------------------------------------------
# The trainer
# ---------------------------------------------------------------------------
class Trainer:
    """IPPO / IR-PPO on the batched grid backend; state is fully checkpointable."""

    def __init__(self, args: Args, env_config: WorldConfig, norm: Norm | None = None):
        args.validate()
        self.args, self.env_config = args, env_config
        torch.set_num_threads(args.torch_threads)
        torch.manual_seed(args.seed)
        self.env = BatchedGridEnv(env_config, args.num_envs, seed=args.seed)
        self.game_name = self.env.game.name
        self.coop_event = self.env.game.coop_event
        self.num_items = len(self.env.game.item_kinds)
        self.norm = norm if norm is not None else make_norm(args.norm, args.norm_threshold)
        n = env_config.num_robots
        self.rep_rng = np.random.default_rng(args.seed + 10_000)
        self.reputations = initial_reputations(args.initial_reputation, (args.num_envs, n), self.rep_rng)
        self.agents = RobotAgents(n, self.env.obs_dim, args.hidden_size, args.share_parameters)
        self.optimizer = torch.optim.Adam(self.agents.parameters(), lr=args.learning_rate, eps=1e-5)
        self.tracker = EpisodeTracker(args.num_envs, n, self.env.game.event_names)
        self.batch_events = np.zeros((args.num_envs, n), np.int64)
        self.batch_episodes = 0
        self.iteration, self.global_step = 0, 0
        self.batch_size = args.num_envs * args.num_steps
        self.num_iterations = max(1, args.total_steps // self.batch_size)
        self.env.set_reputations(self.reputations)
        self.next_obs = self.env.reset()

    # --- reputations ------------------------------------------------------------
    def _evaluate_reputations(self, idx: np.ndarray, record: dict) -> None:
        data = Interactions(self.game_name, record["events"][self.coop_event], record["events"],
                            record["raw"], np.ones(len(idx)), self.reputations[idx].copy())
        self.reputations[idx] = np.asarray(self.norm(data), dtype=np.float32)

    def _evaluate_batch_reputations(self) -> None:
        coop = self.batch_events.sum(0, keepdims=True).astype(np.float64)
        episodes = max(self.batch_episodes, 1) / 1.0
        data = Interactions(self.game_name, coop, {self.coop_event: coop}, np.zeros_like(coop),
                            np.array([episodes]), self.reputations.mean(0, keepdims=True))
        self.reputations[:] = np.asarray(self.norm(data), dtype=np.float32)
        self.batch_events[:] = 0
        self.batch_episodes = 0

    # --- one iteration ------------------------------------------------------------
    def iterate(self) -> dict[str, float]:
        args, n, b, t_len = self.args, self.env_config.num_robots, self.args.num_envs, self.args.num_steps
        start = time.perf_counter()
        if args.anneal_lr:
            frac = 1.0 - self.iteration / self.num_iterations
            self.optimizer.param_groups[0]["lr"] = frac * args.learning_rate

        # ---- 1. Rollout: act, step the worlds, rescale rewards with the reputations in force
        obs_buf = torch.zeros((t_len, n, b, self.env.obs_dim))
        act_buf = torch.zeros((t_len, n, b), dtype=torch.long)
        logp_buf, val_buf = torch.zeros((t_len, n, b)), torch.zeros((t_len, n, b))
        rew_buf, done_buf = torch.zeros((t_len, n, b)), torch.zeros((t_len, b))
        raw_sum, reps_sum = 0.0, 0.0
        for step in range(t_len):
            obs = torch.from_numpy(self.next_obs).transpose(0, 1)  # (N, B, D)
            with torch.no_grad():
                action, logp, _, value = self.agents.act(obs)
            obs_buf[step], act_buf[step], logp_buf[step], val_buf[step] = obs, action, logp, value
            result = self.env.step(action.T.numpy())
            out = result.outcome
            scaled = rescale_rewards(out.rewards, self.reputations, args.selfishness, args.transform)
            rew_buf[step] = torch.from_numpy(scaled.T.astype(np.float32))
            done_buf[step] = torch.from_numpy(result.done.astype(np.float32))
            raw_sum += out.rewards.sum()
            reps_sum += self.reputations.mean()
            self.tracker.add(out.rewards, scaled, out.events)
            self.batch_events += out.events[self.coop_event]
            if result.done.any():
                idx = np.flatnonzero(result.done)
                record = self.tracker.finish(result.done, self.reputations)
                self.batch_episodes += idx.size
                if args.norm_period == "episode":
                    self._evaluate_reputations(idx, record)
            self.env.set_reputations(self.reputations)
            self.next_obs = self.env.observe()  # reputations may have changed
        self.global_step += self.batch_size
        if args.norm_period == "batch":
            self._evaluate_batch_reputations()
            self.env.set_reputations(self.reputations)
            self.next_obs = self.env.observe()

        # ---- 2. Advantages: GAE per robot; an episode end (termination or time limit) is terminal
        # because time-left is observed, so the value of the last step is zero either way.
        with torch.no_grad():
            next_value = self.agents.value(torch.from_numpy(self.next_obs).transpose(0, 1))
            adv = torch.zeros_like(rew_buf)
            last = torch.zeros((n, b))
            for step in reversed(range(t_len)):
                nonterminal = 1.0 - done_buf[step]
                nv = next_value if step == t_len - 1 else val_buf[step + 1]
                delta = rew_buf[step] + args.gamma * nv * nonterminal - val_buf[step]
                last = delta + args.gamma * args.gae_lambda * nonterminal * last
                adv[step] = last
            returns = adv + val_buf

        # ---- 3. PPO update: robot-major flat batches (N, T*B, ...)
        flat = lambda x: x.transpose(0, 1).reshape(n, self.batch_size, *x.shape[3:])  # noqa: E731
        b_obs, b_act, b_logp = flat(obs_buf), flat(act_buf), flat(logp_buf)
        b_adv, b_ret, b_val = flat(adv), flat(returns), flat(val_buf)
        mb_size = self.batch_size // args.num_minibatches
        params = list(self.agents.parameters())  # each with the robot (or copy) as its first dimension
        stats = {"pg_loss": 0.0, "v_loss": 0.0, "entropy": 0.0, "approx_kl": 0.0, "clipfrac": 0.0}
        for _ in range(args.update_epochs):
            perm = torch.randperm(self.batch_size)
            for lo in range(0, self.batch_size, mb_size):
                mb = perm[lo:lo + mb_size]
                _, new_logp, entropy, new_value = self.agents.act(b_obs[:, mb], b_act[:, mb])
                log_ratio = new_logp - b_logp[:, mb]
                ratio = log_ratio.exp()
                with torch.no_grad():
                    approx_kl = ((ratio - 1) - log_ratio).mean()
                    clipfrac = ((ratio - 1.0).abs() > args.clip_coef).float().mean()
                mb_adv = b_adv[:, mb]
                if args.norm_adv:
                    mb_adv = (mb_adv - mb_adv.mean(1, keepdim=True)) / (mb_adv.std(1, keepdim=True) + 1e-8)
                pg_loss = torch.max(-mb_adv * ratio,
                                    -mb_adv * ratio.clamp(1 - args.clip_coef, 1 + args.clip_coef)).mean(1)
                if args.clip_vloss:
                    v_clipped = b_val[:, mb] + (new_value - b_val[:, mb]).clamp(-args.clip_coef, args.clip_coef)
                    v_loss = 0.5 * torch.max((new_value - b_ret[:, mb]) ** 2,
                                             (v_clipped - b_ret[:, mb]) ** 2).mean(1)
                else:
                    v_loss = 0.5 * ((new_value - b_ret[:, mb]) ** 2).mean(1)
                ent = entropy.mean(1)
                # Summing per-robot losses keeps each robot's gradient its own.
                loss = (pg_loss - args.ent_coef * ent + args.vf_coef * v_loss).sum()
                self.optimizer.zero_grad()
                loss.backward()
                clip_grad_norm_per_robot(params, args.max_grad_norm)
                self.optimizer.step()
                for key, val in (("pg_loss", pg_loss), ("v_loss", v_loss), ("entropy", ent),
                                 ("approx_kl", approx_kl), ("clipfrac", clipfrac)):
                    stats[key] += float(val.detach().mean()) / (args.update_epochs * args.num_minibatches)

        # ---- 4. Metrics
        self.iteration += 1
        metrics = {"iteration": float(self.iteration), "global_step": float(self.global_step)}
        summary = summarize(self.tracker.finished, self.num_items, self.coop_event)
        if not summary:  # no episode ended this iteration (rollouts shorter than episodes)
            summary = dict.fromkeys(summarize(self._dummy_records(), self.num_items, self.coop_event), math.nan)
        metrics.update(summary)
        self.tracker.finished.clear()
        metrics["step_reward"] = raw_sum / (self.batch_size * n)
        metrics["reputation_in_force"] = reps_sum / t_len
        metrics.update(stats)
        metrics["lr"] = self.optimizer.param_groups[0]["lr"]
        if hasattr(self.norm, "stats"):  # the LLM norm: cost and reliability of the evaluator
            llm = self.norm.stats()
            for key in LLM_METRICS:
                metrics[f"llm_{key}"] = float(llm.get(key, 0.0))
        metrics["sps"] = self.batch_size / (time.perf_counter() - start)
        return metrics

    def _dummy_records(self) -> list[dict]:
        n = self.env_config.num_robots
        z = np.zeros((1, n))
        return [{"raw": z, "scaled": z, "events": {k: z for k in self.env.game.event_names},
                 "length": np.zeros(1), "reputations": z}]

    # --- checkpoints ---------------------------------------------------------------
    def state_dict(self) -> dict:
        s = self.env.state
        return {"args": asdict(self.args), "env_config": asdict(self.env_config),
                "agents": self.agents.state_dict(), "optimizer": self.optimizer.state_dict(),
                "iteration": self.iteration, "global_step": self.global_step,
                "torch_rng": torch.get_rng_state(), "env_rng": self.env.rng.bit_generator.state,
                "rep_rng": self.rep_rng.bit_generator.state,
                "game_state": {k: getattr(s, k).copy() for k in ("robot_cells", "item_cells", "item_alive", "steps")},
                "reputations": self.reputations.copy(), "next_obs": self.next_obs.copy(),
                "tracker": {"raw": self.tracker.raw, "scaled": self.tracker.scaled,
                            "events": self.tracker.events, "length": self.tracker.length},
                "batch_events": self.batch_events, "batch_episodes": self.batch_episodes}

    def load_state_dict(self, state: dict) -> None:
        self.agents.load_state_dict(state["agents"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.iteration, self.global_step = state["iteration"], state["global_step"]
        torch.set_rng_state(state["torch_rng"])
        self.env.rng.bit_generator.state = state["env_rng"]
        self.rep_rng.bit_generator.state = state["rep_rng"]
        for k, v in state["game_state"].items():
            setattr(self.env.state, k, v.copy())
        self.reputations = state["reputations"].copy()
        self.env.set_reputations(self.reputations)
        self.next_obs = state["next_obs"].copy()
        for k in ("raw", "scaled", "length"):
            setattr(self.tracker, k, state["tracker"][k].copy())
        self.tracker.events = {k: v.copy() for k, v in state["tracker"]["events"].items()}
        self.batch_events = state["batch_events"].copy()
        self.batch_episodes = state["batch_episodes"]
