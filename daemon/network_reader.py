"""Validating a network file against the rigs it names (every problem a ConfigError at the
network file's line that says what to do).  Used by :func:`motiond.daemon.network_file.
read_rig_network`."""

from __future__ import annotations

import os
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from motiond.controllers.config_source import (
    ConfigDocument,
    ConfigError,
    KeyPath,
    SourceSpan,
    parse_quantity,
)
from motiond.controllers.esm.expr import did_you_mean
from motiond.controllers.esm.transitions import check_keys
from motiond.controllers.esm.types import (
    BOOL,
    EnumType,
    FloatType,
    IntType,
    Type,
    Value,
    describe_type,
)
from motiond.daemon.network_hash import network_hash, part_hash
from motiond.daemon.network_model import (
    DEFAULT_CAPACITY,
    DEFAULT_KEY_ENV,
    DEFAULT_PEER_LOST,
    DEFAULT_STREAM_RATE,
    MAX_CAPACITY,
    Link,
    Part,
    Placement,
    RigNetwork,
    Stream,
)

__all__ = ["NetworkReader"]

_NETWORK_KEYS = (
    "name",
    "description",
    "key_env",
    "peer_lost",
    "rigs",
    "links",
    "streams",
    "check",
    "never",
    "always_can_reach",
)
_RIG_KEYS = ("config", "base", "zenoh")
_BASE_KEYS = ("xyz", "rpy")
_LINK_KEYS = ("from", "to", "capacity")
_STREAM_KEYS = ("from", "to", "offset", "rate")
_NAME = re.compile(r"^[a-z0-9][a-z0-9-]*$")
_ENV = re.compile(r"^[A-Z_][A-Z0-9_]*$")
_END = re.compile(r"^([A-Za-z_][A-Za-z0-9_-]*)\.([A-Za-z_][A-Za-z0-9_]*)$")
_PEER_LOST_RANGE = (0.05, 60.0)  # [s]: shorter than a few loop periods, or longer than a minute


class NetworkReader:
    """Reads one parsed network file; :meth:`read` validates it whole."""

    def __init__(self, doc: ConfigDocument, folder: Path) -> None:
        self.doc = doc
        self.folder = folder

    def err(self, path: KeyPath, problem: str) -> ConfigError:
        return self.doc.error(path, problem)

    def read(self) -> RigNetwork:
        doc = self.doc
        if not isinstance(doc.data, dict) or "network" not in doc.data:
            raise self.err((), "not a network file: expected a top-level 'network:' mapping")
        check_keys(doc, (), doc.data, ("network",), "a network file")
        top = check_keys(doc, ("network",), doc.data["network"], _NETWORK_KEYS, "network")
        n: KeyPath = ("network",)
        name = top.get("name")
        if not isinstance(name, str) or not _NAME.match(name):
            raise self.err(
                (*n, "name") if "name" in top else n,
                "name: the network's name, lower-case letters, digits and - (it is part of "
                f"every key expression), e.g. name: lamp-follows-arm (got {name!r})",
            )
        description = top.get("description", "")
        if not isinstance(description, str):
            raise self.err((*n, "description"), "description: text")
        key_env = top.get("key_env", DEFAULT_KEY_ENV)
        if not isinstance(key_env, str) or not _ENV.match(key_env):
            raise self.err(
                (*n, "key_env"),
                "key_env: the name of the environment variable holding the network key "
                f"(upper-case letters, digits, _), e.g. {DEFAULT_KEY_ENV} (got {key_env!r})",
            )
        peer_lost = self._peer_lost(top)
        parts = self._parts(top)
        links = self._links(top, parts)
        streams = self._streams(top, parts)
        never = self._conditions(top, "never")
        reach = self._conditions(top, "always_can_reach")
        budget = self._budget(top)
        draft = RigNetwork(
            name,
            doc.file,
            description,
            parts,
            links,
            streams,
            peer_lost,
            key_env,
            "",
            never,
            reach,
            budget,
            doc,
        )
        self._peers(draft)
        return RigNetwork(
            name,
            doc.file,
            description,
            parts,
            links,
            streams,
            peer_lost,
            key_env,
            network_hash(draft),
            never,
            reach,
            budget,
            doc,
        )

    # ------------------------------------------------------------------ scalars
    def _peer_lost(self, top: dict[str, Any]) -> float:
        if "peer_lost" not in top:
            return DEFAULT_PEER_LOST
        path: KeyPath = ("network", "peer_lost")
        try:
            value = parse_quantity(top["peer_lost"], "time", where="peer_lost")
        except ValueError as exc:
            raise self.err(path, str(exc)) from None
        lo, hi = _PEER_LOST_RANGE
        if not lo <= value <= hi:
            raise self.err(
                path,
                f"peer_lost must be between {lo * 1000:g} ms and {hi:g} s (got "
                f"{top['peer_lost']!r}): heartbeats go every peer_lost / 5, and a peer is "
                "declared lost after that much silence",
            )
        return value

    def _budget(self, top: dict[str, Any]) -> dict[str, Any]:
        if "check" not in top:
            return {}
        keys = ("max_states", "max_seconds", "max_memory")
        return dict(check_keys(self.doc, ("network", "check"), top["check"], keys, "check"))

    def _conditions(self, top: dict[str, Any], key: str) -> tuple[tuple[str, SourceSpan], ...]:
        raw = top.get(key)
        if raw is None:
            return ()
        items = [raw] if isinstance(raw, str) else raw
        if not isinstance(items, list):
            raise self.err(("network", key), f"{key}: a condition, or a list of conditions")
        out: list[tuple[str, SourceSpan]] = []
        for i, text in enumerate(items):
            path: KeyPath = ("network", key) if isinstance(raw, str) else ("network", key, i)
            if not isinstance(text, str):
                raise self.err(
                    path,
                    f'{key}: each condition is text, e.g. "lamp.lamp == Looking and '
                    'arm.arm != Reaching"',
                )
            out.append((text, self.doc.where(path)))
        return tuple(out)

    # ------------------------------------------------------------------ rigs
    def _parts(self, top: dict[str, Any]) -> dict[str, Part]:
        path: KeyPath = ("network", "rigs")
        raw = top.get("rigs")
        if not isinstance(raw, dict) or len(raw) < 2:
            raise self.err(
                path if "rigs" in top else ("network",),
                "rigs: at least two rigs, each rig's name mapped to its config, e.g. "
                "rigs: {arm: {config: ../arm.yaml}, lamp: {config: ../luxo.yaml}}",
            )
        parts: dict[str, Part] = {}
        prefixes: dict[str, str] = {}
        for rig, body in raw.items():
            rpath: KeyPath = (*path, rig)
            if not isinstance(rig, str) or not rig.replace("-", "_").isidentifier() or "__" in rig:
                raise self.err(
                    rpath,
                    f"a rig's name is its config's name: (letters, digits, - or _; no "
                    f"'__'), got {rig!r}",
                )
            prefix = rig.replace("-", "_")
            if prefix in prefixes:
                raise self.err(
                    rpath,
                    f"rigs {prefixes[prefix]!r} and {rig!r} differ only by - and _: "
                    "rename one (the checker names machines <rig>__<machine>)",
                )
            prefixes[prefix] = rig
            if isinstance(body, str):
                body = {"config": body}
            body = check_keys(self.doc, rpath, body, _RIG_KEYS, f"rig {rig!r}")
            parts[rig] = self._part(rig, rpath, body)
            same = [o for o, p in parts.items() if o != rig and p.zenoh == parts[rig].zenoh]
            if parts[rig].zenoh is not None and same:
                raise self.err(
                    (*rpath, "zenoh"),
                    f"zenoh: {parts[rig].zenoh} is also {same[0]}'s: each rig's daemon "
                    "listens on an endpoint of its own (another port)",
                )
        return parts

    def _config_path(self, rig: str, path: KeyPath, value: Any) -> Path:
        if not isinstance(value, str) or not value.strip():
            raise self.err(
                path,
                f"config: the path of {rig}'s rig config, relative to this network "
                "file's folder (or a bundled rig's name, e.g. arm)",
            )
        candidate = Path(value).expanduser()
        if (
            not candidate.is_absolute()
        ):  # ../arm.yaml as the folder's sibling (no symlinks followed)
            candidate = Path(os.path.normpath(self.folder / candidate))
        if candidate.is_file():
            return candidate
        from motiond.daemon.rigs import bundled_configs

        bundled = bundled_configs()
        if "/" not in value and value.removesuffix(".yaml") in bundled:
            return bundled[value.removesuffix(".yaml")]
        raise self.err(
            path,
            f"no rig config {value!r}: not a file relative to the network file's folder "
            f"({self.folder}), nor a bundled rig ({', '.join(bundled)}); give the path of the "
            f"rig's YAML",
        )

    def _part(self, rig: str, path: KeyPath, body: dict[str, Any]) -> Part:
        from motiond.daemon.behaviour import load_behaviour
        from motiond.daemon.rig_loader import load_rig_file

        if "config" not in body:
            raise self.err(path, f"rig {rig!r} needs config: the path of its rig YAML")
        config = self._config_path(rig, (*path, "config"), body["config"])
        rig_config = load_rig_file(config)  # a ConfigError names the rig file and line
        if rig_config.name != rig:
            raise self.err(
                path,
                f"the rig {rig!r} names {config} whose name: is {rig_config.name!r}: a rig is "
                f"known by its config's name:, so call it {rig_config.name!r} here (or load "
                "another config)",
            )
        behaviour = load_behaviour(rig_config)  # the rig checks clean alone, or ConfigError
        base = self._placement((*path, "base"), body.get("base")) if "base" in body else Placement()
        return Part(
            rig,
            config,
            base,
            part_hash(rig_config),
            self.doc.where(path),
            rig_config,
            behaviour,
            self._zenoh_endpoint(rig, (*path, "zenoh"), body.get("zenoh")),
        )

    def _zenoh_endpoint(self, rig: str, path: KeyPath, value: Any) -> str | None:
        """``zenoh: tcp/127.0.0.1:7447``: where ``rig``'s daemon listens unless its config
        has ``api.zenoh`` (loopback only: beyond this machine a rig config's ``api.zenoh``
        with TLS certificates says how)."""
        if value is None:
            return None
        from motiond.daemon.zenoh_config import endpoint_problem, is_loopback_endpoint

        problem = endpoint_problem(value)
        if problem is not None:
            raise self.err(path, f"zenoh: where {rig}'s daemon listens: {problem}")
        if not is_loopback_endpoint(value) or not str(value).startswith("tcp/"):
            raise self.err(
                path,
                f"zenoh: {value} — a network file gives only loopback tcp/ endpoints (rigs "
                f"on one machine); for rigs on several machines give {rig}'s rig config an "
                "api.zenoh with tls/ endpoints and certificates (docs/zenoh.md, Security)",
            )
        return str(value)

    def _vector(self, path: KeyPath, value: Any, kind: str, what: str) -> tuple[float, ...]:
        unit = "m" if kind == "length" else "rad (or '180 deg')"
        if not isinstance(value, list) or len(value) != 3:
            raise self.err(
                path, f"{what} must be three numbers [x, y, z] in {unit} (got {value!r})"
            )
        out: list[float] = []
        for k, v in enumerate(value):
            try:
                out.append(parse_quantity(v, kind, where=what))
            except ValueError as exc:
                raise self.err((*path, k), str(exc)) from None
        return tuple(out)

    def _placement(self, path: KeyPath, value: Any) -> Placement:
        body = check_keys(self.doc, path, value, _BASE_KEYS, "base")
        xyz = self._vector((*path, "xyz"), body.get("xyz", [0, 0, 0]), "length", "xyz")
        rpy = self._vector((*path, "rpy"), body.get("rpy", [0, 0, 0]), "angle", "rpy")
        return Placement((xyz[0], xyz[1], xyz[2]), (rpy[0], rpy[1], rpy[2]))

    # ------------------------------------------------------------------ bindings
    def _items(self, top: dict[str, Any], key: str) -> list[tuple[KeyPath, Any]]:
        raw = top.get(key)
        if raw is None:
            return []
        if not isinstance(raw, list):
            raise self.err(("network", key), f"{key}: a list of {{from: RIG.X, to: RIG.Y}}")
        return [(("network", key, i), item) for i, item in enumerate(raw)]

    def _end(
        self, path: KeyPath, value: Any, parts: Mapping[str, Part], what: str
    ) -> tuple[str, str]:
        m = _END.match(value) if isinstance(value, str) else None
        if m is None:
            raise self.err(path, f"{what} must be RIG.NAME, e.g. arm.reaching (got {value!r})")
        rig, name = m.group(1), m.group(2)
        if rig not in parts:
            hint = did_you_mean(rig, list(parts))
            raise self.err(
                path,
                f"no rig {rig!r} in this network{hint} (rigs: {', '.join(parts)}); add it "
                "under rigs: or fix the name",
            )
        return rig, name

    def _links(self, top: dict[str, Any], parts: Mapping[str, Part]) -> tuple[Link, ...]:
        out: list[Link] = []
        senders: dict[tuple[str, str], KeyPath] = {}
        receivers: dict[tuple[str, str], KeyPath] = {}
        for path, item in self._items(top, "links"):
            body = check_keys(self.doc, path, item, _LINK_KEYS, "a link")
            for key in ("from", "to"):
                if key not in body:
                    raise self.err(
                        path,
                        f"a link needs from: SENDER.CHANNEL and to: RECEIVER.EVENT (no {key}:)",
                    )
            sender, channel = self._end((*path, "from"), body["from"], parts, "from")
            receiver, event = self._end((*path, "to"), body["to"], parts, "to")
            if sender == receiver:
                raise self.err(
                    path,
                    f"a link joins two rigs ({sender} to itself here): within one rig, "
                    "machines talk over a channel of its behaviour",
                )
            capacity = body.get("capacity", DEFAULT_CAPACITY)
            if (
                isinstance(capacity, bool)
                or not isinstance(capacity, int)
                or not 1 <= capacity <= MAX_CAPACITY
            ):
                raise self.err(
                    (*path, "capacity"),
                    f"capacity: the messages the receiver keeps unconsumed, an integer in "
                    f"1..{MAX_CAPACITY} (got {capacity!r})",
                )
            for seen, key, end in (
                (senders, "from", (sender, channel)),
                (receivers, "to", (receiver, event)),
            ):
                if end in seen:
                    raise self.err(
                        (*path, key),
                        f"{end[0]}.{end[1]} is already bound by the link at line "
                        f"{self.doc.where(seen[end]).line}: a channel has one sender and one "
                        "receiver; bind each once",
                    )
                seen[end] = path
            self._link_types(path, parts[sender], channel, parts[receiver], event)
            out.append(Link(sender, channel, receiver, event, capacity, self.doc.where(path)))
        return tuple(out)

    def _link_types(
        self, path: KeyPath, sender: Part, channel: str, receiver: Part, event: str
    ) -> None:
        s_net, r_net = sender.network, receiver.network
        if s_net is None or channel not in s_net.outputs:
            outputs = sorted(s_net.outputs) if s_net is not None else []
            raise self.err(
                (*path, "from"),
                f"{channel!r} is not an output channel of {sender.rig}'s behaviour "
                f"({sender.config}){did_you_mean(channel, outputs)} (outputs: "
                f"{', '.join(outputs) or 'none'}); list it under the behaviour's outputs: and "
                f"send on it ({channel}!value)",
            )
        if r_net is None or event not in r_net.client_events:
            events = list(r_net.client_events) if r_net is not None else []
            raise self.err(
                (*path, "to"),
                f"{event!r} is not a client event of {receiver.rig}'s behaviour "
                f"({receiver.config}){did_you_mean(event, events)} (client events: "
                f"{', '.join(events) or 'none'}); declare it under inputs: client: (a label, or "
                f"{event}: TYPE for a value) and take it in a transition",
            )
        wanted = r_net.client_events[event]
        for t in s_net.transitions:
            for c, mtype, const in t.outputs_sent:
                if c != channel:
                    continue
                problem = _mismatch(mtype, const, wanted, event)
                if problem:
                    raise self.err(
                        path,
                        f"{sender.rig} sends {problem} on {channel} ({t.span}: {t.text!r}) but "
                        f"{receiver.rig}.{event} "
                        + (
                            "is a label (no value): send one symbol, named like the event "
                            f"({channel}!{event}), or give the event a type"
                            if wanted is None
                            else f"takes {describe_type(wanted)}: make the types agree"
                        ),
                    )

    def _streams(self, top: dict[str, Any], parts: Mapping[str, Part]) -> tuple[Stream, ...]:
        out: list[Stream] = []
        targets_bound: dict[tuple[str, str], KeyPath] = {}
        for path, item in self._items(top, "streams"):
            body = check_keys(self.doc, path, item, _STREAM_KEYS, "a stream")
            for key in ("from", "to"):
                if key not in body:
                    raise self.err(
                        path,
                        f"a stream needs from: SENDER.FRAME and to: RECEIVER.TARGET (no {key}:)",
                    )
            sender, frame = self._end((*path, "from"), body["from"], parts, "from")
            receiver, target = self._end((*path, "to"), body["to"], parts, "to")
            if sender == receiver:
                raise self.err(path, f"a stream joins two rigs ({sender} to itself here)")
            s_beh, r_beh = parts[sender].behaviour, parts[receiver].behaviour
            frames = (
                [f for f in s_beh.model.frame_names if f != "base"]
                if s_beh is not None and s_beh.model is not None
                else []
            )
            if frame not in frames:
                raise self.err(
                    (*path, "from"),
                    f"{frame!r} is not a frame of {sender}'s kinematics ({parts[sender].config})"
                    f"{did_you_mean(frame, frames)} (frames: "
                    f"{', '.join(frames) or 'none: it has no kinematics:'})",
                )
            targets = list(r_beh.targets) if r_beh is not None else []
            if target not in targets:
                raise self.err(
                    (*path, "to"),
                    f"{target!r} is not a target of {receiver} ({parts[receiver].config})"
                    f"{did_you_mean(target, targets)} (targets: {', '.join(targets) or 'none'}); "
                    f"add it under the rig's targets: with the point it keeps when no stream "
                    "feeds it",
                )
            if (receiver, target) in targets_bound:
                raise self.err(
                    (*path, "to"),
                    f"{receiver}.{target} is already fed by the stream at line "
                    f"{self.doc.where(targets_bound[(receiver, target)]).line}: one stream per "
                    "target",
                )
            targets_bound[(receiver, target)] = path
            offset = self._vector(
                (*path, "offset"), body.get("offset", [0, 0, 0]), "length", "offset"
            )
            rate = DEFAULT_STREAM_RATE
            if "rate" in body:
                try:
                    rate = parse_quantity(body["rate"], "frequency", where="rate")
                except ValueError as exc:
                    raise self.err((*path, "rate"), str(exc)) from None
                sender_rig = parts[sender].rig_config
                loop_rate = sender_rig.loop.rate if sender_rig is not None else rate
                if not 0 < rate <= loop_rate:
                    raise self.err(
                        (*path, "rate"),
                        f"rate must be positive and at most {sender}'s loop rate "
                        f"({loop_rate:g} Hz) (got {body['rate']!r})",
                    )
            out.append(
                Stream(
                    sender,
                    frame,
                    receiver,
                    target,
                    (offset[0], offset[1], offset[2]),
                    rate,
                    self.doc.where(path),
                )
            )
        return tuple(out)

    def _peers(self, net: RigNetwork) -> None:
        """Every peer a behaviour waits for (``lost(p)``/``joined(p)``) that is a rig of this
        network is one it links or streams with.  A peer that is no rig here is allowed — one
        rig config may take part in several networks — and its facts never come (the check
        says which transitions never fire), unless its name is close to a rig's: a typo."""
        for rig, part in net.parts.items():
            network = part.network
            if network is None:
                continue
            connected = net.peers_of(rig)
            for peer in network.peers:
                if peer in connected:
                    continue
                hint = did_you_mean(peer, [r for r in net.parts if r != rig])
                if peer not in net.parts and not hint:
                    continue
                waits = sorted(
                    k for k in network.fact_keys if k in (f"lost({peer})", f"joined({peer})")
                )
                why = (
                    f"no rig {peer!r} is in this network{hint}"
                    if peer not in net.parts
                    else f"the network has no link or stream between {rig} and {peer}"
                )
                raise self.err(
                    ("network", "rigs", rig),
                    f"{rig}'s behaviour declares the peer {peer!r} ({part.config}"
                    + (f"; it waits for {', '.join(waits)}" if waits else "")
                    + f") but {why}: connect them with a link or a stream, or fix the peer's "
                    "name",
                )


def _mismatch(mtype: Type, const: Value | None, wanted: Type | None, event: str) -> str:
    """What a message of type ``mtype`` (constant ``const``, if known) is, when a client event
    of type ``wanted`` (None: a label) cannot take it; else ""."""
    if wanted is None:
        if isinstance(mtype, EnumType) and mtype.values == (event,):
            return ""
        if isinstance(mtype, EnumType) and len(mtype.values) == 1:
            return f"the symbol {mtype.values[0]}"
        return f"a value of type {describe_type(mtype)}"
    if wanted == mtype:
        return ""
    if isinstance(wanted, EnumType) and isinstance(mtype, EnumType):
        if set(mtype.values) <= set(wanted.values):
            return ""
        extra = sorted(set(mtype.values) - set(wanted.values))
        return f"{', '.join(extra)} (not among its values)"
    if isinstance(wanted, IntType) and isinstance(mtype, IntType):
        lo, hi = (const, const) if isinstance(const, int) else (mtype.lo, mtype.hi)
        if wanted.lo is None or (
            lo is not None
            and hi is not None
            and wanted.lo <= lo
            and hi <= (wanted.hi if wanted.hi is not None else hi)
        ):
            return ""
        return f"an int {describe_type(mtype) if const is None else const} outside its range"
    if isinstance(wanted, FloatType) and isinstance(mtype, (IntType, FloatType)):
        return ""
    if wanted == BOOL and mtype == BOOL:
        return ""
    if isinstance(mtype, EnumType) and len(mtype.values) == 1:
        return f"the symbol {mtype.values[0]}"
    return f"a value of type {describe_type(mtype)}"
