"""Two small rigs as one network, for tests/daemon/test_network_part.py and
tests/journey/test_two_rigs.py: Luxo on the simulator renamed ``left`` and ``right`` with a
behaviour each, and the network ``pair`` that links them.

``left`` sends ``hello!wave`` on its linked ``outputs:`` channel when a client sends it ``go``
(and again every 0.5 s: a lossy link wants retransmission); ``right`` takes it as its client
event ``left_hello`` (``Waiting -> Greeted``) and holds on ``lost(left)`` (``-> Holding:
motion.stop()``) until ``joined(left)``.
"""

from __future__ import annotations

import re
import socket
from dataclasses import dataclass
from pathlib import Path

__all__ = [
    "LEFT_BEHAVIOUR",
    "NETWORK",
    "RIGHT_BEHAVIOUR",
    "Pair",
    "free_port",
    "rig_config",
    "write_pair",
    "zenoh_api",
]

LUXO = (Path(__file__).parents[2] / "configs" / "luxo.yaml").read_text()

LEFT_BEHAVIOUR = """\
behaviour:
  description: says hello to the right rig while asked to
  inputs:
    client: [go, quiet]
  outputs: [hello]
  machines:
    left:
      states: [Idle, Greeting]
      transitions:
        - "Idle -> Greeting on go: hello!wave"
        - "Greeting -> Greeting after 0.5 s: hello!wave"
        - "Greeting -> Idle on quiet: hello!bye"
"""

RIGHT_BEHAVIOUR = """\
behaviour:
  description: greeted by the left rig; holds when it goes
  inputs:
    client: [{left_hello: [wave, bye]}]
    peers: [left]
  machines:
    right:
      states: [Waiting, Greeted, Holding]
      transitions:
        - "Waiting -> Greeted: left_hello?wave"
        - "Waiting -> Waiting: left_hello?bye"
        - "Greeted -> Greeted: left_hello?wave"
        - "Greeted -> Waiting: left_hello?bye"
        - "Waiting -> Holding on lost(left): motion.stop()"
        - "Greeted -> Holding on lost(left): motion.stop()"
        - "Holding -> Waiting on joined(left)"
        - "Holding -> Greeted: left_hello?wave"    # heard again, whatever became of joined
        - "Holding -> Waiting: left_hello?bye"
"""

NETWORK = """\
network:
  name: pair
  description: the left rig greets the right one
  peer_lost: 0.5 s
  rigs:
    left: {{config: {left}}}
    right: {{config: {right}}}
  links:
    - {{from: left.hello, to: right.left_hello, capacity: 4}}
"""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


def rig_config(name: str, behaviour: str, api: str) -> str:
    """Luxo with another name, ``api`` and ``behaviour`` (YAML sections)."""
    text, n = re.subn(r"^name: luxo$", f"name: {name}", LUXO, flags=re.M)
    assert n == 1
    text, n = re.subn(r"^api:\n(?:[ #].*\n)*", api, text, flags=re.M)
    assert n == 1
    text, n = re.subn(r"^behaviour:\n(?:[ #].*\n|\n)*", behaviour, text, flags=re.M)
    assert n == 1
    return text


def zenoh_api(sock: Path, listen: str, connect: str | None) -> str:
    lines = f"api:\n  socket: {sock}\n  zenoh:\n    listen: [{listen}]\n"
    if connect is not None:
        lines += f"    connect: [{connect}]\n"
    return lines


@dataclass(frozen=True)
class Pair:
    """The files of the pair: the network and each rig's config."""

    network: Path
    left: Path
    right: Path


def write_pair(folder: Path, sockets: Path) -> Pair:
    """Write ``left.yaml``, ``right.yaml`` (each on its own loopback port, connecting to the
    other: one Zenoh link whichever starts first) and ``pair.yaml`` into ``folder``; the API
    sockets go into ``sockets`` (Unix socket paths must stay short)."""
    left_port, right_port = free_port(), free_port()
    left, right = folder / "left.yaml", folder / "right.yaml"
    left_api = zenoh_api(
        sockets / "left.sock", f"tcp/127.0.0.1:{left_port}", f"tcp/127.0.0.1:{right_port}"
    )
    right_api = zenoh_api(
        sockets / "right.sock", f"tcp/127.0.0.1:{right_port}", f"tcp/127.0.0.1:{left_port}"
    )
    left.write_text(rig_config("left", LEFT_BEHAVIOUR, left_api))
    right.write_text(rig_config("right", RIGHT_BEHAVIOUR, right_api))
    network = folder / "pair.yaml"
    network.write_text(NETWORK.format(left=left.name, right=right.name))
    return Pair(network, left, right)
