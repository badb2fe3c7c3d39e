"""The values of a network file: rigs, their placements, links and streams (docs/networks.md).

Read by :mod:`motiond.daemon.network_file`; every value is frozen.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from motiond.controllers.config_source import ConfigDocument, SourceSpan
from motiond.controllers.esm import Network

if TYPE_CHECKING:
    from motiond.daemon.behaviour import RigBehaviour
    from motiond.daemon.rig_config import RigConfig

__all__ = [
    "DEFAULT_CAPACITY",
    "DEFAULT_KEY_ENV",
    "DEFAULT_PEER_LOST",
    "DEFAULT_STREAM_RATE",
    "MAX_CAPACITY",
    "Link",
    "Part",
    "Placement",
    "RigNetwork",
    "Stream",
]

DEFAULT_CAPACITY = 4
"""Messages a receiver keeps unconsumed per link when the file gives no ``capacity:``."""

MAX_CAPACITY = 64
"""The largest ``capacity:`` of a link (each message is a state of the checker's buffer)."""

DEFAULT_PEER_LOST = 0.5
"""A peer silent this long [s] is lost when the file gives no ``peer_lost:``."""

DEFAULT_STREAM_RATE = 20.0
"""A frame stream's rate [Hz] when the file gives no ``rate:``."""

DEFAULT_KEY_ENV = "MOTIOND_NETWORK_KEY"
"""The environment variable holding the network key (HMAC-SHA256) by default."""


@dataclass(frozen=True)
class Placement:
    """A rig's base in the network's world frame.

    Attributes:
        xyz: the base origin in the world frame [m].
        rpy: roll, pitch, yaw [rad] (URDF convention: R = Rz(yaw) · Ry(pitch) · Rx(roll)).
    """

    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def matrix(self) -> NDArray[np.float64]:
        """The 4×4 homogeneous transform world ← base."""
        r, p, y = self.rpy
        cr, sr, cp, sp, cy, sy = (
            math.cos(r),
            math.sin(r),
            math.cos(p),
            math.sin(p),
            math.cos(y),
            math.sin(y),
        )
        out = np.eye(4)
        out[:3, :3] = [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
        out[:3, 3] = self.xyz
        return out


@dataclass(frozen=True)
class Part:
    """One rig of a network.

    Attributes:
        rig: the rig's name (the network file's key, equal to the config's ``name:``).
        config: the rig config file, resolved.
        base: the rig's base in the network's world frame.
        part_hash: :func:`part_hash` of the rig as the network file names it.
        span: where the network file declares it.
        rig_config: the loaded rig config (not compared).
        behaviour: its loaded delegated sections: the behaviour network checked alone, the
            kinematic model, the targets (not compared).
        zenoh: the endpoint its daemon listens on when its rig config has no ``api.zenoh``
            (``rigs: {arm: {zenoh: tcp/127.0.0.1:7447}}``; the others connect to it), or None.
            Where a daemon listens is not what the network means: not in the hash.
    """

    rig: str
    config: Path
    base: Placement
    part_hash: str
    span: SourceSpan
    rig_config: RigConfig | None = field(default=None, repr=False, compare=False)
    behaviour: RigBehaviour | None = field(default=None, repr=False, compare=False)
    zenoh: str | None = field(default=None, compare=False)

    @property
    def network(self) -> Network | None:
        """The rig's behaviour network (None: the rig has no ``behaviour:``)."""
        return None if self.behaviour is None else self.behaviour.network


@dataclass(frozen=True)
class Link:
    """A cross-rig channel: ``sender.channel -> receiver.event`` (asynchronous, FIFO, bounded,
    lossy; docs/networks.md "Semantics").

    Attributes:
        sender: the sending rig; ``channel`` one of its behaviour's ``outputs:``.
        receiver: the receiving rig; ``event`` one of its client events (or client channels).
        capacity: the most messages the receiver keeps unconsumed (one more is dropped).
        span: where the network file declares it.
    """

    sender: str
    channel: str
    receiver: str
    event: str
    capacity: int
    span: SourceSpan

    def describe(self) -> str:
        """``arm.reaching→lamp.arm_reaching``."""
        return f"{self.sender}.{self.channel}→{self.receiver}.{self.event}"


@dataclass(frozen=True)
class Stream:
    """A frame stream: the sender's ``frame`` (in the network's world frame) becomes the
    receiver's target ``target`` (plus ``offset``).

    Attributes:
        sender, frame: the sending rig and a frame of its kinematics.
        receiver, target: the receiving rig and one of its ``targets:``.
        offset: added to the frame's position, in the network's world frame [m].
        rate_hz: how often the sender publishes the frame [Hz].
        span: where the network file declares it.
    """

    sender: str
    frame: str
    receiver: str
    target: str
    offset: tuple[float, float, float]
    rate_hz: float
    span: SourceSpan


@dataclass(frozen=True)
class RigNetwork:
    """A network file, read and validated.

    Attributes:
        name: the network's name (``[a-z0-9-]``; part of the Zenoh key expressions).
        file: the network file.
        description: free text.
        parts: the rigs by name, in the file's order.
        links, streams: the bindings.
        peer_lost: a peer silent this long is lost [s].
        key_env: the environment variable holding the network key.
        hash: hex SHA-256 of this file's meaning and every part's ``part_hash``.
        never, always_can_reach: properties across rigs (``"lamp.lamp == Looking and arm.arm
            == Ready"``), with where they are written.
        budget: ``check: {max_states, max_seconds, max_memory}`` as written (for the
            composed network's ``check:``).
        document: the parsed network file (positions for later messages).
    """

    name: str
    file: str
    description: str
    parts: Mapping[str, Part]
    links: tuple[Link, ...]
    streams: tuple[Stream, ...]
    peer_lost: float
    key_env: str
    hash: str
    never: tuple[tuple[str, SourceSpan], ...] = ()
    always_can_reach: tuple[tuple[str, SourceSpan], ...] = ()
    budget: Mapping[str, Any] = field(default_factory=dict)
    document: ConfigDocument | None = field(default=None, repr=False, compare=False)

    @property
    def heartbeat_period(self) -> float:
        """How often every part publishes its heartbeat [s]: ``peer_lost / 5``."""
        return self.peer_lost / 5.0

    def peers_of(self, rig: str) -> tuple[str, ...]:
        """The rigs ``rig`` links or streams with (either way), in the file's rig order."""
        pairs = [(x.sender, x.receiver) for x in self.links]
        pairs += [(x.sender, x.receiver) for x in self.streams]
        found = {b for a, b in pairs if a == rig} | {a for a, b in pairs if b == rig}
        return tuple(r for r in self.parts if r in found)

    def links_to(self, rig: str) -> tuple[Link, ...]:
        """The links whose receiver is ``rig``."""
        return tuple(x for x in self.links if x.receiver == rig)

    def links_from(self, rig: str) -> tuple[Link, ...]:
        """The links whose sender is ``rig``."""
        return tuple(x for x in self.links if x.sender == rig)

    def streams_to(self, rig: str) -> tuple[Stream, ...]:
        """The streams whose receiver is ``rig``."""
        return tuple(x for x in self.streams if x.receiver == rig)

    def streams_from(self, rig: str) -> tuple[Stream, ...]:
        """The streams whose sender is ``rig``."""
        return tuple(x for x in self.streams if x.sender == rig)

    def bound_event(self, rig: str, event: str) -> Link | None:
        """The link that delivers ``rig``'s client event ``event``, if one does (the API then
        refuses that event from clients while the network runs)."""
        for x in self.links:
            if x.receiver == rig and x.event == event:
                return x
        return None
