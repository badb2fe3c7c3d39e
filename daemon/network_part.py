"""``motiond --config RIG --network FILE``: the daemon runs its own part of a network of rigs.

At start, before any servo is touched (:func:`plan_part`): the network file is read and checked
as one network (its errors refuse the start, at their file:line); this rig must be one of its
parts (by the config's ``name:``), its behaviour must be the one the network verified
(``part_hash``), the config must have ``api.zenoh``, and without the network key every Zenoh
endpoint must be loopback. Then, on the daemon's Zenoh session (:class:`NetworkPart`): the part
publishes its heartbeat, listens for ``2 × peer_lost`` and refuses to start if a peer runs
another network (another hash), and runs: sends on linked channels become Zenoh publications,
received messages become client events with origin ``peer:<rig>``, heartbeats become
``joined(peer)``/``lost(peer)`` facts, and the client events a link delivers are refused from
the API. Every refusal is :class:`NetworkRefused` with one line saying what and what to do (the
daemon exits 2). docs/networks.md "Running a network".
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from motiond.controllers.config_source import ConfigError
from motiond.controllers.esm import Input
from motiond.daemon.peer_monitor import PeerView
from motiond.daemon.telemetry import NetworkStatus, PeerStatus
from motiond.daemon.zenoh_config import ZenohConfig, is_loopback_endpoint
from motiond.daemon.zenoh_links import Inbound, NetworkLinks, Note, Wiring

if TYPE_CHECKING:  # the network file's modules are imported when a network is asked for
    from motiond.daemon.loop_service import LoopService
    from motiond.daemon.network_file import RigNetwork
    from motiond.daemon.network_model import Part
    from motiond.daemon.rig_config import RigConfig

__all__ = ["NetworkPart", "NetworkRefused", "PartPlan", "plan_part", "wiring_of"]


class NetworkRefused(Exception):
    """This part may not run (the message is one line: what, where, what to do)."""


@dataclass(frozen=True)
class PartPlan:
    """What start-up decided for this rig's part.

    Attributes:
        network: the network, read and verified.
        part: this rig's part of it.
        wiring: what the part sends, hears and watches.
        key: the network key (None: none; every endpoint is loopback).
        refused_events: client events a link delivers → why the API refuses them.
        warnings: what start-up says but does not refuse (no key on loopback, a check that was
            not exhaustive).
        zenoh: the Zenoh session the network file gives this rig (its ``zenoh:`` endpoint and
            its peers'), used because the rig config has no ``api.zenoh``; None: the config's.
    """

    network: RigNetwork
    part: Part
    wiring: Wiring
    key: bytes | None
    refused_events: Mapping[str, str]
    warnings: tuple[str, ...]
    zenoh: ZenohConfig | None = None


def wiring_of(net: RigNetwork, rig: str) -> Wiring:
    """What ``rig``'s part of ``net`` sends, hears and watches."""
    part = net.parts[rig]
    events = part.network.client_events if part.network is not None else {}
    inbound = tuple(
        Inbound(x.sender, x.channel, x.event, x.capacity, events.get(x.event) is not None)
        for x in net.links_to(rig)
    )
    outbound = {x.channel: x.receiver for x in net.links_from(rig)}
    return Wiring(net.name, net.hash, rig, net.peer_lost, net.peers_of(rig), inbound, outbound)


def plan_part(rig: RigConfig, network: str, environ: Mapping[str, str]) -> PartPlan:
    """Read and check ``network`` (a path or a bundled network's name) for ``rig``'s part.

    Raises:
        NetworkRefused: the network does not read or does not verify; the rig is not one of
            its parts; its behaviour is not the one verified; the config has no ``api.zenoh``;
            no network key while an endpoint is not loopback.
    """
    from motiond.daemon.network_file import (
        check_rig_network,
        network_key,
        part_hash,
        read_rig_network,
    )

    try:
        net = read_rig_network(network)
    except ConfigError as exc:
        raise NetworkRefused(str(exc)) from None

    report = check_rig_network(net)
    if report.errors:
        first = report.errors[0]
        more = f" (and {len(report.errors) - 1} more)" if len(report.errors) > 1 else ""
        raise NetworkRefused(
            f"{first.where}: network {net.name} does not verify: {first.kind}: "
            f"{first.message}{more}; motiond check {net.file} shows every finding with its "
            "counterexample"
        )
    part = net.parts.get(rig.name)
    if part is None:
        raise NetworkRefused(
            f"{rig.file}: rig {rig.name!r} is not a part of network {net.name} ({net.file} "
            f"names {', '.join(net.parts)}); start it with a --config whose name: is one of them"
        )
    mine = part_hash(rig)
    if mine != part.part_hash:
        raise NetworkRefused(
            f"{rig.file}: the behaviour of rig {rig.name!r} is not the one network {net.name} "
            f"verified from {part.config} (part hash {mine[:12]} here, {part.part_hash[:12]} "
            f"verified): one of the two files changed; start {rig.name} with --config "
            f"{part.config}, or make the network name this file and run motiond check "
            f"{net.file} again"
        )
    zenoh = rig.api.zenoh if rig.api.zenoh is not None else network_zenoh(net, rig.name)
    if zenoh is None:
        raise NetworkRefused(
            f"{rig.file}: network {net.name} runs over Zenoh and neither this rig config has "
            f"an api.zenoh nor the network file gives {rig.name} an endpoint: add `zenoh: "
            f"tcp/127.0.0.1:<port>` to every rig of {net.file} (rigs on one machine), or "
            "`api: {zenoh: {listen: [<endpoint>], connect: [<each peer's endpoint>]}}` to "
            "this config (docs/networks.md)"
        )
    key = network_key(net, environ)
    warnings: list[str] = []
    endpoints = (*zenoh.listen, *zenoh.connect)
    if key is None:
        beyond = [e for e in endpoints if not is_loopback_endpoint(e)]
        if beyond:
            raise NetworkRefused(
                f"{rig.file}: network {net.name}: ${net.key_env} is not set and api.zenoh "
                f"reaches beyond this machine ({', '.join(beyond)}): no anonymous write from "
                f"the network; set ${net.key_env} to the same secret for every part"
            )
        warnings.append(
            f"network {net.name}: ${net.key_env} is not set: heartbeats and link messages "
            "carry no MAC (allowed because every endpoint is loopback)"
        )
    if not report.exhaustive:
        warnings.append(f"network {net.name}: {report.not_verified()}")
    refused = {
        x.event: f"{x.event} comes from the {x.sender} over network {net.name}"
        f" ({x.sender}.{x.channel}); it is not taken from clients while the network runs"
        for x in net.links_to(rig.name)
    }
    from_network = zenoh if rig.api.zenoh is None else None
    return PartPlan(
        net, part, wiring_of(net, rig.name), key, refused, tuple(warnings), from_network
    )


def network_zenoh(net: RigNetwork, rig: str) -> ZenohConfig | None:
    """The Zenoh session the network file gives ``rig``: listen on its ``zenoh:`` endpoint,
    connect to every peer's (None: the file gives ``rig`` none)."""
    own = net.parts[rig].zenoh
    if own is None:
        return None
    peers = tuple(e for p in net.peers_of(rig) if (e := net.parts[p].zenoh) is not None)
    return ZenohConfig(listen=(own,), connect=peers)


class NetworkPart:
    """This rig's part running: its links on the daemon's Zenoh session and the loop's port.

    The loop's behaviour stage calls :meth:`take` at the start of each tick and :meth:`send` for
    each send on an ``outputs:`` channel (both on its thread, never blocking).

    Args:
        plan: what :func:`plan_part` decided.
        session: the daemon's open Zenoh session.
        run: the daemon run's id (``ZenohServer.run_id``).
        service: the loop's service (client events refused, the ``network`` status).
        tick_period: the loop's period [s] (in the bound).
    """

    def __init__(
        self,
        plan: PartPlan,
        session: Any,
        run: str,
        service: LoopService,
        tick_period: float,
    ) -> None:
        self.plan = plan
        self.service = service
        self.tick_period = tick_period
        self.links = NetworkLinks(
            session,
            plan.wiring,
            run,
            plan.key,
            loop_time=lambda: service.snapshot().time,
            running=lambda: service.snapshot().tick >= 0,  # Up for peers once the loop ticks
            tick_period=tick_period,
        )

    @property
    def bound(self) -> float:
        """The longest age of ``lost(peer)`` when the engine gets it [s]."""
        return self.links.monitor.bound(self.tick_period)

    def start(self) -> None:
        """Start the links; refuse the linked client events from the API; show the peers in
        the status."""
        self.links.start()
        self.service.refuse_events(self.plan.refused_events)
        self.service.attach_network_view(self.status)

    def join(self, window: float | None = None) -> None:
        """Listen ``window`` seconds (default ``2 × peer_lost``) for a peer of another network.

        Raises:
            NetworkRefused: a peer's heartbeat carried another network's hash.
        """
        wait = 2.0 * self.plan.network.peer_lost if window is None else window
        report = self.links.wait_mismatch(wait)
        if report is not None:
            raise NetworkRefused(f"{report.reason} (heard before starting: refused)")

    def stop(self) -> None:
        """Stop the links (the API no longer shows the network)."""
        self.service.attach_network_view(None)
        self.links.stop()

    def startup_line(self) -> str:
        """What start-up prints: the network, its hash, the peers, the bound."""
        net, w = self.plan.network, self.plan.wiring
        links = [f"in {x.sender}.{x.channel}→{x.event}" for x in w.inbound]
        links += [f"out {c}→{to}" for c, to in w.outbound.items()]
        return (
            f"motiond: network {net.name} (hash {net.hash[:12]}), part {w.rig}; peers "
            f"{', '.join(w.peers) or 'none'}; {', '.join(links) or 'no links'}; a peer silent "
            f"{net.peer_lost:g} s is lost (lost() within {self.bound:.3f} s of its last "
            f"heartbeat); heartbeat every {self.links.monitor.heartbeat_period:g} s"
        )

    # --- the loop's port -----------------------------------------------------------------------

    def take(self) -> tuple[Sequence[tuple[Input, str]], Sequence[Note]]:
        """Peer facts and received messages (with origin ``peer:<rig>``), and log notes."""
        return self.links.take()

    def send(self, channel: str, value: Any) -> Note | None:
        """A send on ``channel``: published when a link carries it (the log note), else None."""
        return self.links.send(channel, value)

    def status(self) -> NetworkStatus:
        """The network part of ``GET /v1/status``."""
        net = self.plan.network
        return NetworkStatus(
            name=net.name,
            hash=net.hash[:12],
            rig=self.plan.wiring.rig,
            peer_lost=net.peer_lost,
            bound=self.bound,
            peers={p: _peer_status(v) for p, v in self.links.view().items()},
        )


def _peer_status(view: PeerView) -> PeerStatus:
    return PeerStatus(
        state=view.state.value,
        run=view.run,
        heartbeat_age=view.heartbeat_age,
        heartbeats=view.heartbeats,
        reason=view.reason,
    )
