"""How the runtime talks to the robots: a transport-neutral interface and a UDP transport.

:class:`Transport` is all the deployment loop needs: send one
:class:`~irmarl.deploy.messages.TwistCommand` per robot, and poll for
:class:`~irmarl.deploy.messages.PoseReport` messages. :class:`UdpTransport`
implements it with the JSON datagrams of :mod:`irmarl.deploy.messages` and
needs no ROS; a ROS 2 node implements it with a ``cmd_vel`` publisher and a
pose subscription per robot (see :mod:`irmarl.deploy`).
"""

from __future__ import annotations

import selectors
import socket
import time
from abc import ABC, abstractmethod
from typing import Sequence

from irmarl.deploy.messages import MAX_DATAGRAM, Control, MessageError, PoseReport, TwistCommand, decode
from irmarl.validation import ConfigError

Address = tuple[str, int]


class Transport(ABC):
    """Commands out, poses in. Implementations must not block longer than ``timeout``."""

    @abstractmethod
    def send(self, commands: Sequence[TwistCommand]) -> None:
        """Send each robot its command (best effort: the loop resends on the next tick)."""

    @abstractmethod
    def poll(self, timeout: float) -> list[PoseReport]:
        """Pose reports that arrived, waiting at most ``timeout`` seconds for the first one."""

    def hello(self) -> None:
        """Announce the runtime to the robots (transports whose robots must learn where to send)."""

    def stop(self) -> None:
        """Tell the robots the session is over (they brake)."""

    def close(self) -> None:
        """Release the transport's resources."""

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class UdpTransport(Transport):
    """JSON datagrams over UDP. ``robots`` is one address for every robot (a simulator or a
    gateway that serves the whole team) or one address per robot.

    Datagrams that are not valid messages are counted in ``rejected`` and skipped.
    """

    def __init__(self, robots: Address | Sequence[Address], num_robots: int, bind: Address = ("127.0.0.1", 0)):
        if isinstance(robots, tuple) and len(robots) == 2 and isinstance(robots[0], str):
            robots = [robots] * num_robots
        robots = [(str(h), int(p)) for h, p in robots]
        if len(robots) != num_robots:
            raise ConfigError("robots", f"expected {num_robots} addresses, got {len(robots)}")
        self.addresses = robots
        self.num_robots = num_robots
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(bind)
        self.sock.setblocking(False)
        self._selector = selectors.DefaultSelector()
        self._selector.register(self.sock, selectors.EVENT_READ)
        self.rejected = 0
        self.sent = 0
        self.received = 0

    def _to_all(self, payload: bytes) -> None:
        for address in dict.fromkeys(self.addresses):  # each distinct address once
            self.sock.sendto(payload, address)

    def send(self, commands: Sequence[TwistCommand]) -> None:
        for command in commands:
            self.sock.sendto(command.encode(), self.addresses[command.robot])
            self.sent += 1

    def poll(self, timeout: float) -> list[PoseReport]:
        reports: list[PoseReport] = []
        deadline = time.monotonic() + max(timeout, 0.0)
        while True:
            try:
                datagram = self.sock.recv(MAX_DATAGRAM)
            except BlockingIOError:
                if reports:
                    return reports
                left = deadline - time.monotonic()
                if left <= 0 or not self._selector.select(left):
                    return reports
                continue
            try:
                message = decode(datagram)
            except MessageError:
                self.rejected += 1
                continue
            if isinstance(message, PoseReport) and message.robot < self.num_robots:
                reports.append(message)
                self.received += 1
            else:
                self.rejected += 1

    def hello(self) -> None:
        self._to_all(Control("hello").encode())

    def stop(self) -> None:
        self._to_all(Control("stop").encode())

    def close(self) -> None:
        self._selector.close()
        self.sock.close()
