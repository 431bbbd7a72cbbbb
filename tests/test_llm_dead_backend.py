"""A training run whose LLM server is down: every verdict falls back to the threshold norm, counted
in metrics.csv, and training goes on to the end. No model needed: the OpenAI-compatible backend is
pointed at a closed port on 127.0.0.1."""

import json
import socket

from irmarl.resources import train_config
from irmarl.training.run_config import load_run_config
from irmarl.training.runs import read_metrics, train

TINY = ["--total_steps", "800", "--num_envs", "8", "--num_steps", "25", "--num_minibatches", "2",
        "--env.max_steps", "25", "--quiet", "true", "--seed", "2"]


def closed_port() -> int:
    with socket.socket() as s:  # bound, then released: nobody listens there
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_training_goes_on_against_a_dead_llm_backend(tmp_path):
    dead = ["--norm", "llm", "--llm.backend", "openai", "--llm.base_url", f"http://127.0.0.1:{closed_port()}/v1",
            "--llm.model", "m", "--llm.timeout_s", "1", "--llm.max_retries", "1", "--llm.backoff_s", "0"]
    def run(*argv):
        cfg = load_run_config(train_config("ssg_irppo"), [*TINY, "--runs_dir", str(tmp_path), *argv])
        return train(cfg.args, cfg.env, llm=cfg.llm)

    out = run("--name", "dead", *dead)
    reference = run("--name", "threshold")
    rows, ref_rows = read_metrics(out / "metrics.csv"), read_metrics(reference / "metrics.csv")
    assert [r["iteration"] for r in rows] == [1, 2, 3, 4] and (out / "checkpoint.pt").is_file()
    judged = 8 * 4  # episodes x iterations: one record per finished episode
    assert rows[-1]["llm_fallbacks"] == judged and rows[-1]["llm_fallback_rate"] == 1.0
    assert all(a["llm_fallbacks"] < b["llm_fallbacks"] for a, b in zip(rows, rows[1:]))  # every iteration
    assert 0 < rows[-1]["llm_calls"] < judged  # the breaker stops calling a dead server for every record
    # the fallback is the threshold norm, so the run is the threshold run
    assert [r["reputation_in_force"] for r in rows] == [r["reputation_in_force"] for r in ref_rows]
    assert [r["return"] for r in rows] == [r["return"] for r in ref_rows]
    reasons = [json.loads(line) for line in (out / "llm_reasons.jsonl").read_text().splitlines()]
    assert {r["source"] for r in reasons} <= {"fallback", "breaker"} and len(reasons) == 4
