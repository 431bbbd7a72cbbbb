"""The physics backend playing the robots: a UDP server that takes Twists and sends poses back.

It lays out an episode exactly as ``IRMarlEnv(config, "physics").reset(seed)``
does, then serves :mod:`irmarl.deploy.messages` on 127.0.0.1: each Twist is
turned into wheel speeds with the diff-drive kinematics
(:func:`irmarl.physics.controller.wheel_speeds`, nominal constants, as a base's
firmware would) and MuJoCo steps one control tick (``control_substeps``
physics steps) per tick. Poses (true pose, or the noisy sensed pose when domain
randomization is on) are sent to whoever last spoke to the server.

Lockstep (default): the server steps as soon as it has the commands answering its
current pose set, so it runs as fast as the loop answers (far faster than real
time); it re-sends the current poses when nobody answers for ``resend`` seconds.
Real-time mode (``realtime=True``) steps on the wall clock with the newest command
of each robot, braking a robot whose commands are older than ``cmd_timeout``.

The server stops by itself: on a ``stop`` message, after ``max_ticks`` ticks, or
after ``idle_timeout`` seconds without a message. Run it as a separate process::

    python -m irmarl.deploy.sim_robot --game ssg --seed 0 --config '{"num_robots": 2}'
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import socket
import sys
import threading
import time

import numpy as np

from irmarl.games.config import WorldConfig, make_config
from irmarl.deploy.messages import MAX_DATAGRAM, Control, MessageError, Pose2D, PoseReport, TwistCommand, decode
from irmarl.physics import controller


class SimRobotServer:
    """N simulated TurtleBot3s behind one UDP socket."""

    def __init__(self, config: WorldConfig, seed: int, randomization=None, host: str = "127.0.0.1",
                 port: int = 0, realtime: bool = False, max_ticks: int = 100_000, idle_timeout: float = 5.0,
                 resend: float = 0.2, cmd_timeout: float = 0.5):
        from irmarl.envs.parallel_env import IRMarlEnv

        self.config = config
        self.env = IRMarlEnv(config, backend="physics", randomization=randomization)
        self.env.reset(seed=seed)
        self.world = self.env.world
        self.item_cells = self.env.state.item_cells[0].copy()
        self.start_cells = self.env.state.robot_cells[0].copy()
        self.realtime, self.max_ticks, self.idle_timeout = realtime, max_ticks, idle_timeout
        self.resend, self.cmd_timeout = resend, cmd_timeout
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((host, port))
        self.sock.settimeout(0.02)
        self.address = self.sock.getsockname()
        n = config.num_robots
        self.tick = 0
        self.commands = np.zeros((n, 2))  # (v, w) in force
        self.command_seq = np.full(n, -1, np.int64)
        self.command_time = np.zeros(n)
        self.peer = None
        self.stop_reason = ""
        self.rejected = 0
        self.tick_period = config.physics_timestep * config.control_substeps
        self._pose_payloads: list[bytes] = []
        self.true_poses: list[np.ndarray] = []
        """The true (x, y, yaw) of every robot after each tick (index = tick), for checks."""
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._capture_poses()

    # --- simulation ---------------------------------------------------------------
    def _capture_poses(self) -> None:
        self.true_poses.append(self.world.poses())
        poses = self.world.sensed_poses()  # drawn once per tick: a re-send repeats it
        stamp = self.tick * self.tick_period
        self._pose_payloads = [PoseReport(i, self.tick, stamp, Pose2D(*map(float, poses[i]))).encode()
                               for i in range(self.config.num_robots)]

    def _publish(self) -> None:
        if self.peer is not None:
            for payload in self._pose_payloads:
                self.sock.sendto(payload, self.peer)

    def _step(self) -> None:
        left, right = controller.wheel_speeds(self.commands[:, 0], self.commands[:, 1])
        self.world.step_tick(left, right)
        self.tick += 1
        self._capture_poses()
        self._publish()

    # --- serving --------------------------------------------------------------------
    def _handle(self, datagram: bytes, peer) -> None:
        try:
            message = decode(datagram)
        except MessageError:
            self.rejected += 1
            return
        if isinstance(message, Control):
            self.peer = peer
            if message.kind == "stop":
                self.stop_reason = "stop message"
                self._stop.set()
            elif message.kind == "hello":
                self._publish()
        elif isinstance(message, TwistCommand) and message.robot < self.config.num_robots:
            self.peer = peer
            i = message.robot
            if message.seq >= self.command_seq[i]:
                self.command_seq[i] = message.seq
                self.commands[i] = (message.twist.linear.x, message.twist.angular.z)
                self.command_time[i] = time.monotonic()
        else:
            self.rejected += 1

    def serve(self) -> str:
        """Serve until stopped; returns why it stopped."""
        last_message = last_publish = time.monotonic()
        next_tick = time.monotonic() + self.tick_period
        try:
            while not self._stop.is_set():
                now = time.monotonic()
                if now - last_message > self.idle_timeout:
                    self.stop_reason = f"idle for {self.idle_timeout} s"
                    break
                if self.tick >= self.max_ticks:
                    self.stop_reason = f"max_ticks {self.max_ticks}"
                    break
                if self.realtime:
                    self.sock.settimeout(max(next_tick - now, 0.0) or 1e-4)
                try:
                    datagram, peer = self.sock.recvfrom(MAX_DATAGRAM)
                    self._handle(datagram, peer)
                    last_message = time.monotonic()
                except (socket.timeout, BlockingIOError):
                    pass
                except ConnectionResetError:
                    continue
                if self.realtime:
                    if time.monotonic() >= next_tick:
                        stale = time.monotonic() - self.command_time > self.cmd_timeout
                        self.commands[stale] = 0.0  # cmd_vel watchdog: brake
                        self._step()
                        next_tick += self.tick_period
                elif (self.command_seq >= self.tick).all():
                    self._step()
                    last_publish = time.monotonic()
                elif time.monotonic() - last_publish > self.resend:
                    self._publish()
                    last_publish = time.monotonic()
        finally:
            self.sock.close()
        return self.stop_reason

    def start(self) -> "SimRobotServer":
        """Serve in a background thread (it stops by itself, see the module doc)."""
        self._thread = threading.Thread(target=self.serve, name="sim-robot", daemon=True)
        self._thread.start()
        return self

    def join(self, timeout: float | None = None) -> None:
        if self._thread is not None:
            self._thread.join(timeout)

    def shutdown(self) -> None:
        self._stop.set()
        self.join(5.0)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m irmarl.deploy.sim_robot",
                                     description="Serve simulated TurtleBot3s over UDP (127.0.0.1).")
    parser.add_argument("--game", default="ssg")
    parser.add_argument("--config", default="{}", help="env config fields as JSON")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--port", type=int, default=0)
    parser.add_argument("--realtime", action="store_true")
    parser.add_argument("--max_ticks", type=int, default=100_000)
    parser.add_argument("--idle_timeout", type=float, default=5.0)
    parser.add_argument("--randomize", action="store_true")
    parser.add_argument("--rand", action="append", default=[], metavar="FIELD=VALUE")
    a = parser.parse_args(argv)
    from irmarl.physics.randomize import RandomizationConfig

    config = make_config(a.game, **json.loads(a.config))
    rand = RandomizationConfig.from_overrides(a.rand) if (a.randomize or a.rand) else None
    server = SimRobotServer(config, a.seed, rand, port=a.port, realtime=a.realtime, max_ticks=a.max_ticks,
                            idle_timeout=a.idle_timeout)
    print(json.dumps({"host": server.address[0], "port": server.address[1],
                      "items": server.item_cells.tolist(), "robots": server.start_cells.tolist(),
                      "config": dataclasses.asdict(config)}), flush=True)
    reason = server.serve()
    print(json.dumps({"stopped": reason, "ticks": server.tick}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
