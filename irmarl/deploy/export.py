"""Export the robots' actors to TorchScript and ONNX for robot computers without irmarl's trainer.

The exported model maps observations ``obs`` (N, D) float32, row i robot i's
observation (:mod:`irmarl.obs`), to actor logits (N, 5); the action is their
argmax (or a sample of their softmax). Both files carry the game and env config
(TorchScript: the ``extra/irmarl.json`` extra file; ONNX: ``metadata_props``
key ``irmarl``), so a runtime can rebuild the observation layout from the file
alone. :func:`check_parity` compares an export with the torch policy on
recorded observations.

    irmarl export runs/ssg_irppo/seed1/checkpoint.pt --out exported/   # policy.pt, policy.onnx
    python -c "from irmarl.deploy.export import OnnxPolicy; p = OnnxPolicy('exported/policy.onnx')"

ONNX needs the ``export`` extra (``onnx``, ``onnxruntime``); the legacy TorchScript-based
exporter is used, so ``onnxscript`` is not needed.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import warnings
from pathlib import Path

import numpy as np
import torch
import torch.nn as nn

from irmarl.games import seeding
from irmarl.games.config import WorldConfig, make_config
from irmarl.games.constants import ACTION_NAMES, NUM_ACTIONS
from irmarl.training.checkpoint import CheckpointError
from irmarl.validation import check_choice

EXTRA_FILE = "extra/irmarl.json"
ONNX_OPSET = 17
FORMATS = ("torchscript", "onnx")


class ActorExport(nn.Module):
    """obs (N, D) -> logits (N, NUM_ACTIONS) with the stacked per-robot actor of RobotAgents."""

    def __init__(self, agents):
        super().__init__()
        self.actor = agents.actor
        self.share = bool(agents.share)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        n, d = obs.shape[0], obs.shape[1]
        if self.share:
            return self.actor(obs.reshape(1, n, d)).reshape(n, NUM_ACTIONS)
        return self.actor(obs.reshape(n, 1, d)).reshape(n, NUM_ACTIONS)


def metadata(policy) -> dict:
    return {"format": 1, "game": policy.args.game, "env_config": dataclasses.asdict(policy.env_config),
            "num_robots": policy.env_config.num_robots, "obs_dim": policy.agents.obs_dim,
            "actions": list(ACTION_NAMES), "share_parameters": bool(policy.agents.share),
            "input": "obs float32 (N, obs_dim)", "output": "logits float32 (N, 5)"}


def _example(policy) -> torch.Tensor:
    return torch.zeros(policy.env_config.num_robots, policy.agents.obs_dim)


def export_torchscript(policy, path: str | Path) -> Path:
    """Trace the actor of a :class:`irmarl.training.evaluate.TrainedPolicy` and save it as TorchScript."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    module = ActorExport(policy.agents).eval()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # torch.jit is deprecated in favour of torch.export
        traced = torch.jit.trace(module, _example(policy))
        torch.jit.save(traced, str(path), _extra_files={EXTRA_FILE: json.dumps(metadata(policy))})
    return path


def export_onnx(policy, path: str | Path) -> Path:
    """Export the actor to ONNX (opset 17), with the metadata in ``metadata_props``."""
    import onnx

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    module = ActorExport(policy.agents).eval()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(module, (_example(policy),), str(path), input_names=["obs"], output_names=["logits"],
                          opset_version=ONNX_OPSET, dynamo=False)
    model = onnx.load(str(path))
    entry = model.metadata_props.add()
    entry.key, entry.value = "irmarl", json.dumps(metadata(policy))
    onnx.checker.check_model(model)
    onnx.save(model, str(path))
    return path


class _ExportedPolicy:
    """``policy(obs (N, D), rng, greedy) -> actions (N,)``, like TrainedPolicy."""

    meta: dict

    def logits(self, obs: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    @property
    def env_config(self) -> WorldConfig:
        return make_config(self.meta["game"], **self.meta["env_config"])

    def __call__(self, obs: np.ndarray, rng: np.random.Generator | None = None, greedy: bool = True) -> np.ndarray:
        logits = np.asarray(self.logits(obs), np.float64)
        if greedy or rng is None:
            return logits.argmax(-1)
        probs = np.exp(logits - logits.max(-1, keepdims=True))
        return np.array([rng.choice(NUM_ACTIONS, p=p / p.sum()) for p in probs])

    def _check(self, obs) -> np.ndarray:
        obs = np.ascontiguousarray(obs, dtype=np.float32)
        expected = (self.meta["num_robots"], self.meta["obs_dim"])
        if obs.shape != expected:
            raise ValueError(f"obs: expected shape {expected}, got {obs.shape}")
        return obs


def _open_export(path: str | Path, load):
    """``load(path)`` of an exported policy file; a missing file or one its runtime cannot read (or
    that lacks irmarl's metadata) fails with one clear error naming the file."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"policy: no such file {path}")
    try:
        return load(str(path))
    except Exception as err:  # torch and onnxruntime each raise their own types for unreadable files
        detail = (str(err).strip().splitlines() or [""])[0]
        raise CheckpointError(f"policy: {path} is not an exported irmarl policy ({type(err).__name__}: "
                              f"{detail})") from err


class TorchScriptPolicy(_ExportedPolicy):
    def __init__(self, path: str | Path):
        def load(file: str):
            extra = {EXTRA_FILE: ""}
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                module = torch.jit.load(file, _extra_files=extra)
            return module, json.loads(extra[EXTRA_FILE])

        self.module, self.meta = _open_export(path, load)

    def logits(self, obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return self.module(torch.from_numpy(self._check(obs))).numpy()


class OnnxPolicy(_ExportedPolicy):
    def __init__(self, path: str | Path):
        import onnxruntime

        options = onnxruntime.SessionOptions()
        options.intra_op_num_threads = 1

        def load(file: str):
            session = onnxruntime.InferenceSession(file, options, providers=["CPUExecutionProvider"])
            return session, json.loads(session.get_modelmeta().custom_metadata_map["irmarl"])

        self.session, self.meta = _open_export(path, load)

    def logits(self, obs: np.ndarray) -> np.ndarray:
        return self.session.run(["logits"], {"obs": self._check(obs)})[0]


def record_observations(policy, episodes: int = 3, seed: int = 0) -> np.ndarray:
    """Observations (T, N, D) met by ``policy`` (sampling) on the grid backend."""
    import irmarl

    env = irmarl.make_env(policy.args.game, **dataclasses.asdict(policy.env_config))
    rng = np.random.default_rng(seed)
    recorded = []
    for episode in range(episodes):
        obs, _ = env.reset(seed=seeding.parity_episode_seed(seed, episode))
        while env.agents:
            stacked = np.stack([obs[a] for a in env.possible_agents])
            recorded.append(stacked)
            actions = policy(stacked, rng, False)
            obs, *_ = env.step({a: int(actions[i]) for i, a in enumerate(env.possible_agents)})
    return np.stack(recorded).astype(np.float32)


def check_parity(policy, exported, observations: np.ndarray) -> dict:
    """Actions (argmax of logits) and logits of ``exported`` vs the torch ``policy`` on each of
    ``observations`` (T, N, D)."""
    same, worst = 0, 0.0
    for obs in observations:
        ref = policy.logits(obs).numpy()
        out = exported.logits(obs)
        same += int((ref.argmax(-1) == out.argmax(-1)).sum())
        worst = max(worst, float(np.abs(ref - out).max()))
    total = observations.shape[0] * observations.shape[1]
    return {"decisions": total, "action_agreement": same / total, "max_logit_diff": worst}


def export_checkpoint(checkpoint: str | Path, out_dir: str | Path, formats=FORMATS,
                      episodes: int = 3, seed: int = 0) -> dict:
    """Export a checkpoint's actors and verify each export on recorded observations."""
    from irmarl.training.evaluate import TrainedPolicy

    for fmt in formats:  # before any work: a typo should not cost an export
        check_choice("format", fmt, FORMATS)
    policy = TrainedPolicy.load(checkpoint)
    out_dir = Path(out_dir)
    observations = record_observations(policy, episodes, seed)
    report = {"checkpoint": str(checkpoint), "observations": int(observations.shape[0])}
    for fmt in formats:
        if fmt == "torchscript":
            path = export_torchscript(policy, out_dir / "policy.pt")
            report["torchscript"] = {"path": str(path), **check_parity(policy, TorchScriptPolicy(path), observations)}
        elif fmt == "onnx":
            path = export_onnx(policy, out_dir / "policy.onnx")
            report["onnx"] = {"path": str(path), **check_parity(policy, OnnxPolicy(path), observations)}
    (out_dir / "export.json").write_text(json.dumps(report, indent=2))
    return report


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="irmarl export", description="Export a checkpoint's policy to "
                                     "TorchScript and ONNX and check both against the torch policy.")
    parser.add_argument("checkpoint")
    parser.add_argument("--out", default="exported")
    parser.add_argument("--format", default="torchscript,onnx", help="comma-separated: torchscript, onnx")
    parser.add_argument("--episodes", type=int, default=3, help="grid episodes of observations for the check")
    parser.add_argument("--seed", type=int, default=0)
    a = parser.parse_args(argv)
    formats = [f.strip() for f in a.format.split(",") if f.strip()]
    report = export_checkpoint(a.checkpoint, a.out, formats, a.episodes, a.seed)
    print(json.dumps(report, indent=2))
    worst = min(report[f]["action_agreement"] for f in formats)
    return 0 if worst == 1.0 else 1
