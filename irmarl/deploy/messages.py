"""ROS-shaped messages of the deployment loop and their JSON wire format (protocol version 1).

The dataclasses mirror ``geometry_msgs/Vector3``, ``geometry_msgs/Twist`` and
``geometry_msgs/Pose2D`` field for field, so a ROS 2 node copies them one to
one. On the wire every message is one UTF-8 JSON object per UDP datagram:

Runtime -> robot, one per robot per control tick (``cmd_vel``)::

    {"v": 1, "type": "twist", "robot": 0, "seq": 42, "stamp": 2.1,
     "linear": {"x": 0.12, "y": 0.0, "z": 0.0}, "angular": {"x": 0.0, "y": 0.0, "z": -0.4}}

Robot -> runtime, one per robot per pose update (``odom`` / pose topic, reduced to 2-D)::

    {"v": 1, "type": "pose", "robot": 0, "seq": 42, "stamp": 2.1, "x": 0.45, "y": -0.15, "theta": 1.57}

Control messages: ``{"v": 1, "type": "hello"}`` (runtime -> robot: "send your poses to
me"; repeated until poses arrive) and ``{"v": 1, "type": "stop"}`` (runtime -> robot:
brake and end the session).

``seq`` of a pose counts the robot's pose updates (the simulated robot: control
ticks since reset); a command carries the ``seq`` of the pose set it was computed
from, so the robot can match replies and measure round trips, and either side
drops datagrams older than the newest it has seen. ``stamp`` is the sender's
clock in seconds (simulated time on the simulated robot). Units are SI: m, m/s,
rad, rad/s; x, y, theta in the arena frame of :mod:`irmarl.geometry` (origin at
the arena centre, +x east, +y north, theta 0 facing east, CCW positive).
Python floats are written with ``repr`` precision, so values round-trip exactly.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from typing import Any

PROTOCOL = 1
MAX_DATAGRAM = 65_507


class MessageError(ValueError):
    """A datagram is not a valid message of this protocol."""


@dataclass(frozen=True)
class Vector3:
    x: float = 0.0
    y: float = 0.0
    z: float = 0.0

    def as_dict(self) -> dict[str, float]:
        return {"x": self.x, "y": self.y, "z": self.z}


@dataclass(frozen=True)
class Twist:
    """geometry_msgs/Twist: the base follows linear.x [m/s] and angular.z [rad/s]."""

    linear: Vector3 = field(default_factory=Vector3)
    angular: Vector3 = field(default_factory=Vector3)

    @classmethod
    def planar(cls, v: float, w: float) -> "Twist":
        return cls(Vector3(float(v), 0.0, 0.0), Vector3(0.0, 0.0, float(w)))


@dataclass(frozen=True)
class Pose2D:
    """geometry_msgs/Pose2D."""

    x: float
    y: float
    theta: float


@dataclass(frozen=True)
class TwistCommand:
    robot: int
    seq: int
    stamp: float
    twist: Twist

    def encode(self) -> bytes:
        return _dump({"v": PROTOCOL, "type": "twist", "robot": self.robot, "seq": self.seq, "stamp": self.stamp,
                      "linear": self.twist.linear.as_dict(), "angular": self.twist.angular.as_dict()})


@dataclass(frozen=True)
class PoseReport:
    robot: int
    seq: int
    stamp: float
    pose: Pose2D

    def encode(self) -> bytes:
        return _dump({"v": PROTOCOL, "type": "pose", "robot": self.robot, "seq": self.seq, "stamp": self.stamp,
                      "x": self.pose.x, "y": self.pose.y, "theta": self.pose.theta})


@dataclass(frozen=True)
class Control:
    """``hello`` or ``stop``."""

    kind: str

    def encode(self) -> bytes:
        return _dump({"v": PROTOCOL, "type": self.kind})


def _dump(obj: dict[str, Any]) -> bytes:
    return json.dumps(obj, allow_nan=False, separators=(",", ":")).encode()


def _number(obj: dict, key: str) -> float:
    value = obj.get(key)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise MessageError(f"{key}: must be a finite number, got {value!r}")
    return float(value)


def _index(obj: dict, key: str) -> int:
    value = obj.get(key)
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise MessageError(f"{key}: must be an integer >= 0, got {value!r}")
    return value


def _vector(obj: dict, key: str) -> Vector3:
    value = obj.get(key)
    if not isinstance(value, dict):
        raise MessageError(f"{key}: must be an object with x, y, z, got {value!r}")
    return Vector3(_number(value, "x"), _number(value, "y"), _number(value, "z"))


def decode(datagram: bytes) -> TwistCommand | PoseReport | Control:
    """Parse one datagram; raises :class:`MessageError` naming what is wrong."""
    try:
        obj = json.loads(datagram.decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as err:
        raise MessageError(f"not a JSON message: {err}") from None
    if not isinstance(obj, dict):
        raise MessageError("not a JSON object")
    if obj.get("v") != PROTOCOL:
        raise MessageError(f"v: protocol version must be {PROTOCOL}, got {obj.get('v')!r}")
    kind = obj.get("type")
    if kind == "twist":
        return TwistCommand(_index(obj, "robot"), _index(obj, "seq"), _number(obj, "stamp"),
                            Twist(_vector(obj, "linear"), _vector(obj, "angular")))
    if kind == "pose":
        return PoseReport(_index(obj, "robot"), _index(obj, "seq"), _number(obj, "stamp"),
                          Pose2D(_number(obj, "x"), _number(obj, "y"), _number(obj, "theta")))
    if kind in ("hello", "stop"):
        return Control(kind)
    raise MessageError(f"type: must be twist, pose, hello or stop, got {kind!r}")
