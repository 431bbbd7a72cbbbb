"""Where a team's ROS 2 topics live on DDS (domain, namespace, interface, cmd_vel type).

Kept apart from :mod:`irmarl.deploy.dds` so command lines can offer the options without
importing Cyclone DDS (the optional ``ros2`` extra).
"""

from __future__ import annotations

import argparse
import re
from dataclasses import dataclass

from irmarl.games.config import ConfigError

MAX_DOMAIN_ID = 232  # the largest id whose RTPS ports fit (DDSI port mapping)
_NAME_TOKEN = re.compile(r"[A-Za-z][A-Za-z0-9_]*")


@dataclass(frozen=True)
class DdsSettings:
    """Where the robots' topics live. ``loss_per_mille`` drops that share of every outgoing
    RTPS packet of this process (Cyclone DDS's ``Internal/Test/XmitLossiness``), for tests of
    DDS reliability; never set it on a real robot."""

    domain_id: int = 0
    namespace: str = ""
    interface: str | None = "lo"
    stamped: bool = False
    loss_per_mille: int = 0

    def __post_init__(self):
        if isinstance(self.domain_id, bool) or not isinstance(self.domain_id, int) \
                or not 0 <= self.domain_id <= MAX_DOMAIN_ID:
            raise ConfigError("domain_id", f"must be an integer in [0, {MAX_DOMAIN_ID}], got {self.domain_id!r}")
        if self.namespace and not all(_NAME_TOKEN.fullmatch(p) for p in self.namespace.split("/")):
            raise ConfigError("namespace", f"must be ROS name tokens joined by '/', e.g. 'team_a', "
                                           f"got {self.namespace!r}")
        if self.interface is not None and not re.fullmatch(r"[A-Za-z0-9_.:-]+", self.interface):
            raise ConfigError("interface", f"must be a network interface name such as 'lo', got {self.interface!r}")
        if isinstance(self.loss_per_mille, bool) or not isinstance(self.loss_per_mille, int) \
                or not 0 <= self.loss_per_mille < 1000:
            raise ConfigError("loss_per_mille", f"must be an integer in [0, 999], got {self.loss_per_mille!r}")

    def topic(self, robot: str, name: str) -> str:
        """The DDS topic of ROS topic ``/[ns/]robot/name`` (rmw's ``rt`` prefix for topics)."""
        return "rt/" + "/".join(p for p in (self.namespace, robot, name) if p)

    def config_xml(self) -> str | None:
        """The Cyclone DDS domain configuration (None: Cyclone's own, e.g. from CYCLONEDDS_URI)."""
        if self.interface is None and not self.loss_per_mille:
            return None
        general = discovery = ""
        if self.interface == "lo":  # lo has no multicast: discover peers by unicast on 127.0.0.1
            general = ('<General><Interfaces><NetworkInterface name="lo"/></Interfaces>'
                       "<AllowMulticast>false</AllowMulticast></General>")
            # Cyclone re-sends participant announcements every 30 s by default but prunes an unanswered
            # unicast peer after 30 s, so one lost first announcement could hide a peer for good; every
            # second, a lost one costs a second (51 ports x 352 B/s on lo).
            discovery = ("<Discovery><ParticipantIndex>auto</ParticipantIndex>"
                         "<MaxAutoParticipantIndex>50</MaxAutoParticipantIndex>"
                         "<SPDPInterval>1s</SPDPInterval>"
                         '<Peers><Peer address="127.0.0.1"/></Peers></Discovery>')
        elif self.interface is not None:  # a robot network: Cyclone's multicast discovery on that interface
            general = f'<General><Interfaces><NetworkInterface name="{self.interface}"/></Interfaces></General>'
        loss = (f"<Internal><Test><XmitLossiness>{self.loss_per_mille}</XmitLossiness></Test></Internal>"
                if self.loss_per_mille else "")
        return f'<CycloneDDS><Domain id="any">{general}{discovery}{loss}</Domain></CycloneDDS>'

    # --- command line -------------------------------------------------------------
    @staticmethod
    def add_arguments(parser: argparse.ArgumentParser) -> None:
        parser.add_argument("--domain_id", type=int, default=0, help="DDS domain (ROS_DOMAIN_ID)")
        parser.add_argument("--namespace", default="", help="ROS namespace of the robots' topics")
        parser.add_argument("--interface", default="lo",
                            help="network interface; 'default' leaves it to CYCLONEDDS_URI / Cyclone DDS")
        parser.add_argument("--stamped", action="store_true",
                            help="geometry_msgs/TwistStamped on cmd_vel (Jazzy's TurtleBot3 bringup)")
        parser.add_argument("--loss_per_mille", type=int, default=0, help=argparse.SUPPRESS)

    @classmethod
    def from_arguments(cls, a: argparse.Namespace) -> "DdsSettings":
        return cls(a.domain_id, a.namespace, None if a.interface == "default" else a.interface, a.stamped,
                   a.loss_per_mille)

    def as_arguments(self) -> list[str]:
        args = ["--domain_id", str(self.domain_id), "--namespace", self.namespace,
                "--interface", "default" if self.interface is None else self.interface,
                "--loss_per_mille", str(self.loss_per_mille)]
        return args + (["--stamped"] if self.stamped else [])
