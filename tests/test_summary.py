"""irmarl.viz.summary: the README's replay figure, drawn from a real recording read back."""

import matplotlib.image
import numpy as np
import pytest

pytest.importorskip("rerun")
pytest.importorskip("datafusion")  # the reader needs rerun-sdk[catalog]

from irmarl.cli import main as cli  # noqa: E402
from irmarl.games.config import make_config  # noqa: E402
from irmarl.control.constants import ROBOT_COLOURS  # noqa: E402
from irmarl.training.evaluate import RandomPolicy, run_episodes  # noqa: E402
from irmarl.training.config import Args  # noqa: E402
from irmarl.viz.summary import main as summary_main  # noqa: E402
from irmarl.viz.summary import read_recording  # noqa: E402

ENV = {"num_robots": 2, "num_piles": 2, "height": 4, "width": 4, "max_steps": 5}


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    path = tmp_path_factory.mktemp("rec") / "episode.rrd"
    assert cli(["record", "--random", "--backend", "physics", "--episodes", "2", "--seed", "3", "--out", str(path),
                *[arg for k, v in ENV.items() for arg in ("--env", f"{k}={v}")]]) == 0
    # the same seeded episodes, run again without recording (recording does not change them)
    traces = run_episodes(RandomPolicy(2), make_config("ssg", **ENV), Args(game="snowdrift"), backend="physics",
                          episodes=2, seed=3)
    return path, traces


def pixels_of(image: np.ndarray, rgb) -> int:
    return int((np.abs(image[:, :, :3] - np.asarray(rgb)) < 2 / 255).all(-1).sum())


def test_the_summary_reads_the_episodes_back(recording):
    path, traces = recording
    df = read_recording(path)
    first = df[df["episode"] == 0]
    xyz = np.stack([np.asarray(v)[0] for v in first["/world/robots/robot_1:Transform3D:translation"]])
    np.testing.assert_allclose(xyz[:, :2], traces[0].poses[:, 1, :2], atol=1e-6)


def test_the_summary_png_draws_each_robot_of_the_chosen_episode(recording, tmp_path, capsys):
    path, _ = recording
    images = []
    for episode in (0, 1):
        out = tmp_path / f"summary{episode}.png"
        assert summary_main([str(path), "--out", str(out), "--episode", str(episode)]) == 0
        assert f"wrote {out}" in capsys.readouterr().out
        images.append(matplotlib.image.imread(out))
    assert images[0].shape == (850, 1500, 4)  # 15 x 8.5 in at 100 dpi
    for robot in (0, 1):  # trails, final poses and series in the robots' own colours
        assert pixels_of(images[0], ROBOT_COLOURS[robot]) > 200, robot
    assert pixels_of(images[0], ROBOT_COLOURS[2]) == 0  # a third robot's colour: nothing invented
    trails = (slice(80, 530), slice(70, 540))  # inside the arena panel, below its title
    assert not np.array_equal(images[0][trails], images[1][trails])  # another episode, other trails


def test_the_stored_recording_of_the_best_reciprocity_condition_names_its_scripted_robots():
    """docs/reciprocity_trained.rrd (`irmarl record` of the screen's d = 2, b/c = 10 seed-1 checkpoint on the
    physics backend) read back: one 50-step episode of 8 robots, the last two marked as discriminators."""
    df = read_recording("docs/reciprocity_trained.rrd")
    roles = [next(v[0] for v in df[f"/world/robots/robot_{i}:role"] if v is not None and len(v)) for i in range(8)]
    assert roles == ["learner"] * 6 + ["discriminator"] * 2
    assert df["step"].max() == 50
