"""The command line: help, export-scene, and refusing bad input by name."""

import mujoco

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
