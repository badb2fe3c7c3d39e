"""A network file: rigs that talk to rigs (docs/networks.md "The network file").

A network file names the rigs (their config files), binds each cross-rig channel (a send on
one rig's ``outputs:`` channel becomes a client event of another) and each frame stream (one
rig's frame as a ``targets:`` entry of another), and says when a silent peer is lost::

    network:
      name: lamp-follows-arm
      peer_lost: 0.5 s
      rigs:
        arm:  {config: ../arm.yaml}
        lamp: {config: ../luxo.yaml, base: {xyz: [0.30, 0, 0], rpy: [0, 0, 180 deg]}}
      links:
        - {from: arm.reaching, to: lamp.arm_reaching, capacity: 4}
      streams:
        - {from: arm.tool, to: lamp.arm_tool, offset: [0, 0, 0.10], rate: 20 Hz}

:func:`read_rig_network` reads and validates it (every problem a ConfigError at the network
file's line, saying what to do); :func:`part_hash` fingerprints a rig's behaviour as the daemon
runs it, and :attr:`RigNetwork.hash` the whole network, so that each daemon can refuse a part
that is not the one verified.  :func:`check_rig_network` composes the rigs into one ESM
network (:mod:`motiond.controllers.esm.rig_network`) and checks it.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from importlib import resources
from pathlib import Path

from motiond.controllers.config_source import (
    ConfigDocument,
    ConfigError,
    SourceSpan,
    load_yaml_text,
)
from motiond.controllers.esm import CheckReport, ClientEvent, Network
from motiond.controllers.esm.rig_network import (
    ComposedNetwork,
    RigLink,
    RigPart,
    check_composed,
    compose_parts,
)
from motiond.controllers.esm.types import Value
from motiond.daemon.config_file import read_config_file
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
from motiond.daemon.network_reader import NetworkReader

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
    "bundled_networks",
    "check_rig_network",
    "compose_rig_network",
    "composed_rig_network",
    "is_network_document",
    "link_event",
    "network_hash",
    "network_key",
    "part_hash",
    "read_rig_network",
    "resolve_network",
    "rig_network_from_document",
    "shown_file",
]


# ---------------------------------------------------------------------------- finding the file


def bundled_networks() -> dict[str, Path]:
    """The network files shipped in ``configs/networks/``, by name (file name without
    ``.yaml``)."""
    root = resources.files("motiond.configs.networks")
    found: dict[str, Path] = {}
    for entry in root.iterdir():
        if entry.name.endswith(".yaml") and entry.is_file():
            found[entry.name[: -len(".yaml")]] = Path(str(entry))
    return dict(sorted(found.items()))


def resolve_network(name_or_path: str | Path) -> Path:
    """The network file meant by ``name_or_path``: an existing file, else a bundled network
    of that name (``lamp_follows_arm``).

    Raises:
        ConfigError: naming the bundled networks, when neither exists.
    """
    path = Path(name_or_path).expanduser()
    if path.is_file():
        return path
    bundled = bundled_networks()
    key = path.name[: -len(".yaml")] if path.name.endswith(".yaml") else path.name
    if key in bundled and path.parent == Path("."):
        return bundled[key]
    raise ConfigError(
        str(name_or_path),
        0,
        "(file)",
        f"no network file {str(name_or_path)!r}: not a file, and not a bundled network "
        f"(bundled: {', '.join(bundled) or 'none'}); pass the path of a network YAML or one of "
        "those names",
    )


def shown_file(path: str | Path) -> str:
    """How reports name a file: a bundled one as ``configs/networks/x.yaml`` (its installed
    path is long and says nothing), another as given."""
    root = os.path.abspath(str(resources.files("motiond.configs")))
    full = os.path.abspath(path)
    if full.startswith(root + os.sep):
        return "configs/" + Path(full[len(root) + 1 :]).as_posix()
    return str(path)


def is_network_document(doc: ConfigDocument) -> bool:
    """Whether a parsed YAML file is a network file (its top key is ``network:``)."""
    return isinstance(doc.data, dict) and "network" in doc.data


# ---------------------------------------------------------------------------- reading


def read_rig_network(path: str | Path) -> RigNetwork:
    """Read and validate a network file (a path, or a bundled network's name).

    Each rig's config (relative to the network file's folder, or a bundled rig's name) is
    loaded with the rig loader and its behaviour loaded and checked alone; every binding is
    then validated against them.

    Raises:
        ConfigError: at the network file's line (or the rig file's, for a rig that does not
            load), saying what is wrong and what to do.
    """
    file = resolve_network(path)
    doc = load_yaml_text(read_config_file(file), str(file))
    return rig_network_from_document(doc, file.parent)


def rig_network_from_document(doc: ConfigDocument, folder: Path) -> RigNetwork:
    """Validate a parsed network file whose relative rig paths start at ``folder``."""
    return NetworkReader(doc, folder).read()


def link_event(net: RigNetwork, link: Link, value: Value | None) -> ClientEvent:
    """The client event a message ``value`` on ``link`` is handed to the receiver's engine as:
    a label event carries no value (the sender sent the event's own name), a typed one the
    value."""
    part = net.parts[link.receiver]
    wanted = part.network.client_events.get(link.event) if part.network is not None else None
    return ClientEvent(link.event, None if wanted is None else value)


def network_key(net: RigNetwork, environ: Mapping[str, str] | None = None) -> bytes | None:
    """The network key from ``$<key_env>`` (None when unset or empty)."""
    value = (os.environ if environ is None else environ).get(net.key_env, "")
    return value.encode("utf-8") if value else None


# ---------------------------------------------------------------------------- checking


def _behaviour_document(part: Part) -> tuple[ConfigDocument, ConfigDocument | None]:
    """A part's behaviour as its rig loads it: the ``behaviour:`` section, or the file a
    ``behaviour: {file: PATH, params: {...}}`` names (relative to the rig file) with the
    rig's overrides."""
    rig = part.rig_config
    if rig is None or rig.behaviour is None:
        raise ConfigError(
            str(part.config), 0, "behaviour", f"{part.rig} has no behaviour: to compose"
        )
    section = rig.behaviour
    data = section.data
    overrides = None
    if isinstance(data, dict) and "file" in data and "machines" not in data:
        path = Path(rig.file).parent / str(data["file"])
        doc = load_yaml_text(read_config_file(path), str(path))
        overrides = section.sub(("params",)) if "params" in data else None
    else:
        doc = section
    shown = {  # reports name a bundled rig configs/arm.yaml, not its installed path
        path: SourceSpan(shown_file(span.file), span.line, span.column)
        for path, span in doc.positions.items()
    }
    return ConfigDocument(shown_file(doc.file), doc.data, shown, doc.root), overrides


def composed_rig_network(net: RigNetwork) -> ComposedNetwork:
    """The one network with how reports show its parts (:mod:`motiond.controllers.esm.
    rig_network`): every part with a behaviour, a buffer per link, a peer machine per rig that
    hears another (it receives its messages or waits for its ``lost``/``joined``)."""
    parts: list[RigPart] = []
    for p in net.parts.values():
        if p.network is None:
            continue
        doc, overrides = _behaviour_document(p)
        parts.append(RigPart(p.rig, doc, overrides, p.network, p.span))
    links = [
        RigLink(x.sender, x.channel, x.receiver, x.event, x.capacity, x.span) for x in net.links
    ]
    pairs: list[tuple[str, str, SourceSpan]] = []  # (watcher, peer, the watcher's line)
    for p in net.parts.values():
        heard = {x.sender for x in net.links_to(p.rig)}
        if p.network is not None:
            heard |= set(p.network.peers)
        pairs += [(p.rig, peer, p.span) for peer in net.parts if peer in heard]
    rate = max((p.rig_config.loop.rate for p in net.parts.values() if p.rig_config), default=1000.0)
    return compose_parts(
        shown_file(net.file),
        parts,
        links,
        pairs,
        never=net.never,
        always_can_reach=net.always_can_reach,
        budget=net.budget,
        rate_hz=rate,
    )


def compose_rig_network(net: RigNetwork) -> Network:
    """The one ESM network of every part, the links' buffers and the peers' states."""
    return composed_rig_network(net).network


def check_rig_network(net: RigNetwork, mode: str = "any", **options: object) -> CheckReport:
    """Check the composed network: every interleaving, any delay, any loss (``any`` mode;
    timed properties are checked per rig only, the rigs' clocks being unsynchronised).

    Args:
        net: the network file, read.
        mode: ``"any"`` (the only mode a network is checked in).
        options: ``budget``, ``clock``, ``max_seconds``, ``max_memory`` of
            :func:`~motiond.controllers.esm.check`.

    Raises:
        ValueError: for another mode.
    """
    if mode != "any":
        raise ValueError(
            f"a network is checked in mode 'any' (got {mode!r}): its rigs run on clocks that "
            "are not synchronised, so timed properties are checked per rig"
        )
    return check_composed(composed_rig_network(net), **options)
