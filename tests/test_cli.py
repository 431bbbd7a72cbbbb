"""The command line: help, export-scene, and refusing bad input (configs, checkpoints) in one line."""

import mujoco
import pytest

from irmarl.cli import main
from irmarl.games.config import SnowdriftConfig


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


@pytest.fixture(scope="module")
def checkpoints(tmp_path_factory):
    """A real checkpoint, a truncated and a corrupted copy, a foreign file, an ONNX file that is
    not a model, and a path where nothing is."""
    from irmarl.training import checkpoint
    from irmarl.training.ippo import Args, Trainer

    root = tmp_path_factory.mktemp("checkpoints")
    args = Args(num_envs=2, num_steps=5, num_minibatches=1, total_steps=10, quiet=True)
    good = root / "checkpoint.pt"
    checkpoint.save(Trainer(args, SnowdriftConfig(height=4, width=4, num_piles=2)).state_dict(), good)
    raw = good.read_bytes()
    (root / "truncated.pt").write_bytes(raw[:-100])
    flipped = bytearray(raw)
    flipped[-50] ^= 0xFF
    (root / "corrupted.pt").write_bytes(bytes(flipped))
    (root / "foreign.pt").write_text("not a checkpoint\n")
    (root / "broken.onnx").write_bytes(b"\x08\x07garbage")
    return {"good": good, "truncated": root / "truncated.pt", "corrupted": root / "corrupted.pt",
            "foreign": root / "foreign.pt", "missing": root / "missing.pt", "onnx": root / "broken.onnx",
            "out": root / "out"}


COMMANDS = {"eval": ["--episodes", "1"], "record": ["--out", "{out}/e.rrd"], "export": ["--out", "{out}"],
            "deploy-sim": []}
REASONS = {"truncated": "truncated", "corrupted": "checksum", "foreign": "not an irmarl checkpoint",
           "missing": "no such file"}


@pytest.mark.parametrize("command", sorted(COMMANDS))
@pytest.mark.parametrize("kind", sorted(REASONS))
def test_an_unreadable_checkpoint_is_one_line_not_a_traceback(checkpoints, capsys, command, kind):
    if command == "record":
        pytest.importorskip("rerun")
    if command == "export":
        pytest.importorskip("onnx")
    path = checkpoints[kind]
    extra = [a.format(out=checkpoints["out"]) for a in COMMANDS[command]]
    assert main([command, str(path), *extra]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert err.startswith(f"irmarl {command}: ") and str(path) in err and REASONS[kind] in err, err


def test_an_unreadable_onnx_policy_is_one_line(checkpoints, capsys):
    pytest.importorskip("onnxruntime")
    for path, reason in ((checkpoints["onnx"], "not an exported irmarl policy"),
                         (checkpoints["out"] / "missing.onnx", "no such file")):
        assert main(["deploy-sim", str(path)]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and str(path) in err and reason in err, err


def test_a_good_checkpoint_still_evaluates(checkpoints, capsys):
    assert main(["eval", str(checkpoints["good"]), "--episodes", "1"]) == 0
    assert '"return"' in capsys.readouterr().out
