"""The command line: help, export-scene, deploy-sim, replay, and refusing bad input by name."""

import json
import subprocess

import mujoco
import numpy as np
import pytest

from irmarl.cli import main


def test_help_and_unknown_command(capsys):
    assert main([]) == 0
    assert "train" in capsys.readouterr().out
    assert main(["fly"]) == 2


def test_export_scene_loads_standalone(tmp_path, capsys):
    assert main(["export-scene", str(tmp_path / "scene"), "--game", "ssh"]) == 0
    path = tmp_path / "scene" / "irmarl_staghunt.xml"
    model = mujoco.MjModel.from_xml_path(str(path))
    assert model.nu == 8  # 4 robots x 2 wheel actuators
    data = mujoco.MjData(model)
    mujoco.mj_step(model, data, nstep=200)
    assert not data.warning.number.any()
    assert main(["export-scene", str(tmp_path / "one.xml")]) == 0 and (tmp_path / "one.xml").is_file()


def test_config_errors_are_reported_not_raised(capsys):
    assert main(["train", "no_such_config"]) == 2
    assert "config" in capsys.readouterr().err


def test_deploy_sim_scripted_over_udp_matches_the_grid(capsys):
    """irmarl deploy-sim --scripted --process: robots in another process, commands over UDP on
    127.0.0.1; the report's returns are those of the same policy and seed on the grid backend."""
    import irmarl
    from irmarl.deploy.runtime import NearestItemPolicy
    from irmarl.games.config import make_config

    fields = {"num_robots": 2, "num_piles": 3, "height": 5, "width": 5, "max_steps": 12}
    assert main(["deploy-sim", "--scripted", "--config", json.dumps(fields), "--seed", "1", "--process"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["robot"] == "process" and report["transport"] == "udp 127.0.0.1"
    assert report["items_match"] and report["cells_match"] and report["actions_match"] and report["returns_match"]
    assert report["traffic"]["sent"] > 0 and report["traffic"]["received"] > 0

    env = irmarl.make_env("ssg", **fields)  # the grid backend: no physics, no network
    obs, _ = env.reset(seed=1)
    policy = NearestItemPolicy(make_config("ssg", **fields), fields["num_piles"])
    returns, steps = np.zeros(2), 0
    while env.agents:
        actions = policy(np.stack([obs[a] for a in env.possible_agents]))
        obs, rewards, _, _, _ = env.step({a: int(actions[i]) for i, a in enumerate(env.possible_agents)})
        returns += [rewards[a] for a in env.possible_agents]
        steps += 1
    deployed = report["deployed"]
    assert deployed["steps"] == steps and deployed["returns"] == returns.tolist()
    assert deployed["items_taken"] == np.flatnonzero(~env.state.item_alive[0]).tolist() != []


def test_replay_runs_rerun_on_the_file_without_a_window(tmp_path, monkeypatch):
    """irmarl replay hands the file to rerun's viewer, on loopback. The viewer would open a window,
    so the command is caught at subprocess, then its executable is run on the file headlessly."""
    pytest.importorskip("rerun")
    recording = tmp_path / "episode.rrd"
    assert main(["record", "--random", "--out", str(recording), "--env", "max_steps=2"]) == 0
    launched = []
    monkeypatch.setattr(subprocess, "call", lambda cmd: launched.append(cmd) or 3)
    monkeypatch.setattr(subprocess, "Popen", lambda cmd, **kw: launched.append((cmd, kw)))
    assert main(["replay", str(recording)]) == 3  # the viewer's exit status
    assert main(["replay", str(recording), "--detach"]) == 0
    monkeypatch.undo()
    viewer, (detached, options) = launched
    assert detached == viewer and options.get("start_new_session") is True  # outlives the CLI
    assert viewer[-1] == str(recording) and viewer[viewer.index("--bind") + 1] == "127.0.0.1"
    rerun = viewer[:viewer.index("--bind")]
    dump = subprocess.run([*rerun, "rrd", "print", "-v", str(recording)], capture_output=True, text=True, check=True)
    assert "/world/robots/robot_0" in dump.stdout
