"""Fingerprints: a rig's behaviour as the daemon runs it (``part_hash``) and a whole network.

A daemon started with ``--network`` refuses a part whose behaviour is not the one the network
verified, and a peer whose heartbeat carries another network hash (docs/networks.md).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

from motiond.controllers.config_source import load_yaml_text
from motiond.daemon.config_file import read_config_file

if TYPE_CHECKING:
    from motiond.daemon.network_model import RigNetwork
    from motiond.daemon.rig_config import RigConfig

__all__ = ["network_hash", "part_hash"]


_ORDERED = frozenset({"machines", "vars", "composite", "sensors", "client"})
"""Mappings of a behaviour whose order means something (declaration order: machine slots and
the firing order; variables' slots; composite children; sensors' slots; client events)."""


def _canonical(value: Any, ordered: bool = False) -> Any:
    """``value`` as JSON data whose text depends on meaning only: mappings sorted by key
    except those whose order is declaration order (kept as a list of pairs)."""
    if isinstance(value, dict):
        items = [(str(k), _canonical(v, str(k) in _ORDERED)) for k, v in value.items()]
        return {"__ordered__": items} if ordered else dict(sorted(items))
    if isinstance(value, list):
        return [_canonical(v) for v in value]
    if isinstance(value, float) and value.is_integer():
        return int(value)
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    return str(value)


def _digest(data: Any) -> str:
    text = json.dumps(data, sort_keys=True, separators=(",", ":"), ensure_ascii=True)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def _behaviour_data(rig: RigConfig) -> tuple[Any, Any]:
    """The behaviour as the daemon loads it: the inline section, or the file ``behaviour:
    {file: PATH}`` names (relative to the rig file) — and the rig's parameter overrides."""
    section = rig.behaviour
    if section is None:
        return None, None
    data = section.data
    if isinstance(data, dict) and "file" in data and "machines" not in data:
        path = Path(rig.file).parent / str(data["file"])
        text = read_config_file(path)
        return load_yaml_text(text, str(path)).data, data.get("params")
    return data, None


def part_hash(rig: RigConfig) -> str:
    """Hex SHA-256 of ``rig``'s behaviour as the daemon runs it: the resolved behaviour data
    (inline, or the file it names), the parameter overrides, the control rate and the names of
    its targets.  Stable across key order (except where order is declaration order) and
    comments; changed by any edit of what the engine runs."""
    behaviour, overrides = _behaviour_data(rig)
    targets = rig.document.data.get("targets") if isinstance(rig.document.data, dict) else None
    data = {
        "behaviour": _canonical(behaviour),
        "params": _canonical(overrides),
        "rate_hz": _canonical(float(rig.loop.rate)),
        "targets": sorted(str(t) for t in targets) if isinstance(targets, dict) else [],
    }
    return _digest(data)


def network_hash(net: RigNetwork) -> str:
    """Hex SHA-256 of the network's meaning (not its paths, comments or description) and
    every part's ``part_hash``."""
    data = {
        "name": net.name,
        "peer_lost": net.peer_lost,
        "key_env": net.key_env,
        "parts": [
            [p.rig, list(p.base.xyz), list(p.base.rpy), p.part_hash] for p in net.parts.values()
        ],
        "links": sorted([x.sender, x.channel, x.receiver, x.event, x.capacity] for x in net.links),
        "streams": sorted(
            [x.sender, x.frame, x.receiver, x.target, list(x.offset), x.rate_hz]
            for x in net.streams
        ),
        "never": sorted(t for t, _ in net.never),
        "always_can_reach": sorted(t for t, _ in net.always_can_reach),
        "check": _canonical(dict(net.budget)),
    }
    return _digest(data)
