"""Measure what the PhysicsWorld wrapper costs over bare ``mj_step`` calls."""

from __future__ import annotations

import time
from typing import Sequence
from unittest import mock

import mujoco
import numpy as np

from irmarl.games.config import WorldConfig
from irmarl.games.constants import ACTION_DELTAS
from irmarl.physics.world import PhysicsWorld


def _start_cells(config: WorldConfig, count: int, rng: np.random.Generator) -> np.ndarray:
    flat = rng.choice(config.height * config.width, size=count, replace=False)
    return np.stack([flat // config.width, flat % config.width], axis=1)


def _random_targets(config: WorldConfig, n_steps: int, rng: np.random.Generator) -> np.ndarray:
    """Per step, a move of every robot to a random neighbour (or its own cell)."""
    return ACTION_DELTAS[rng.integers(0, len(ACTION_DELTAS), size=(n_steps, config.num_robots))]


def time_drive_vs_bare(config: WorldConfig, item_kinds: Sequence[str], n_steps: int,
                       seed: int = 0, repeats: int = 3) -> dict[str, float]:
    """Seconds per grid step of ``PhysicsWorld.drive`` (random moves to neighbour cells)
    against bare ``mj_step(nstep=control_substeps)`` calls replaying the very same wheel
    commands on the same model, so both integrate the same trajectory and the solver does
    the same work; ``ratio`` = drive / bare is the wrapper overhead. Best of ``repeats``."""
    rng = np.random.default_rng(seed)
    world = PhysicsWorld(config, item_kinds)
    cells = _start_cells(config, config.num_robots + len(item_kinds), rng)
    robot_cells, item_cells = cells[:config.num_robots], cells[config.num_robots:]
    moves = _random_targets(config, n_steps, rng)
    limits = np.array([config.height - 1, config.width - 1])
    model, data, nstep = world.model, world.data, config.control_substeps

    def run_drive() -> None:
        current = robot_cells
        for step in range(n_steps):
            current = world.drive(np.clip(current + moves[step], 0, limits))

    controls: list[np.ndarray] = []
    real_step = mujoco.mj_step

    def recording_step(m: mujoco.MjModel, d: mujoco.MjData, nstep: int = 1) -> None:
        controls.append(d.ctrl.copy())
        real_step(m, d, nstep=nstep)

    world.reset(robot_cells, item_cells)
    with mock.patch.object(mujoco, "mj_step", recording_step):
        run_drive()

    drive_times, bare_times = [], []
    for _ in range(repeats):
        world.reset(robot_cells, item_cells)
        start = time.perf_counter()
        run_drive()
        drive_times.append(time.perf_counter() - start)

        world.reset(robot_cells, item_cells)
        ctrl = data.ctrl
        start = time.perf_counter()
        for tick_ctrl in controls:
            ctrl[:] = tick_ctrl
            mujoco.mj_step(model, data, nstep=nstep)
        bare_times.append(time.perf_counter() - start)

    drive_seconds, bare_seconds = min(drive_times) / n_steps, min(bare_times) / n_steps
    substeps = len(controls) * nstep / n_steps
    return {
        "drive_s_per_step": drive_seconds,
        "bare_s_per_step": bare_seconds,
        "ratio": drive_seconds / bare_seconds,
        "mj_step_us": bare_seconds / substeps * 1e6,
        "substeps_per_step": substeps,
    }
