"""Two rigs talking over Zenoh on loopback: the shipped network ``lamp_follows_arm`` on two real
``motiond --sim`` daemons (the arm and Luxo, 200 Hz loops; Zenoh on two 127.0.0.1 ports, the
lamp connecting to the arm).

- ``link_latency_ms``: a link message from the arm's transition to the lamp's — the arm's
  ``Ready -> Reaching`` (it sends ``reaching!start``) to the lamp's ``Idle -> Following``, and the
  arm's ``Reaching -> Ready`` (``reaching!stop``) to the lamp's ``Following -> Idle`` — p50/p99/max.
  Each transition is stamped when its event-log publication (``motiond/<rig>/events/transition``)
  reaches this process, on this process's one monotonic clock: on one host that clock serves
  both rigs (on two machines the clocks would differ and each side would be stamped on its
  own). Both stamps go through the same publication path (log entry → publisher → Zenoh), so
  its delay cancels; what is left is the link (publication at the end of the arm's tick,
  delivery, the lamp's next tick) within a few ms of jitter;
- ``rates_hz``: messages per second a plain subscriber gets on the arm's frame stream
  (``motiond/arm/frames/tool``, 20 Hz), both heartbeats (``peer_lost / 5`` → 10 Hz) and both
  telemetries (50 Hz), over the talking phase;
- ``loop``: each rig's own timing (``GET /v1/status``'s ``timing``: release jitter p50/p99/max
  [ms] over its window, deadline misses during the phase) in three phases of
  ``PHASE_SECONDS``: ``alone`` (each daemon without ``--network``, Zenoh on, nobody talking),
  ``network_quiet`` (``--network``: heartbeats and the 20 Hz frame stream, the arm not
  reaching) and ``network_talking`` (the arm reaches, its tool is moved by ``motionctl pose``
  every second, the lamp follows it; reach/stop cycles for the latency), each begun
  ``SETTLE_SECONDS`` after start-up (the planner's worker process starts 3 s after the loop,
  and is not the network's cost). Each phase outlasts
  the timing window (4096 ticks at 200 Hz: 20.5 s). (The loop's stage durations are not
  reported: under ``--sim`` they are measured on the simulator's virtual clock, which the
  computation does not advance.)
- ``retarget_ms``: what one streamed sample costs the lamp's tick, measured in process
  (``CartesianTargets.retarget_tracker``: IK warm-started at the last goal, at most 10
  iterations) for samples 1 cm apart and for samples out of reach.

Run ``python tests/bench/bench_two_rigs.py``; prints JSON. Needs ``pip install 'motiond[zenoh]'``.
Outside CI, like the other benchmarks.
"""

from __future__ import annotations

import json
import os
import socket
import statistics
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from contextlib import ExitStack, contextmanager
from pathlib import Path
from typing import Any

import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from motiond.daemon.client import Client
from motiond.daemon.rigs import bundled_configs
from tests.daemon.zenoh_support import raw_session
from tests.journey.support import Daemon

NETWORK = "lamp_follows_arm"
NAME = "lamp-follows-arm"
PHASE_SECONDS = 21.0
"""Each timing phase outlasts the loop's timing window (4096 ticks at 200 Hz: 20.5 s)."""
WAIT = 30.0
"""Longest wait for one thing to happen [s]."""
SETTLE_SECONDS = 10.0
"""Wait this long after both daemons are READY before a phase: each starts its planner's worker
process 3 s after its loop (``prewarm_after``), a start-up cost that is not the network's."""
POINTS = ((0.203, 0.063, 0.076), (0.17, 0.03, 0.10))
"""Where ``motionctl pose`` moves the arm's tool in turn while it reaches [m, arm base]."""


def _ms(samples: list[float]) -> dict[str, float]:
    ordered = sorted(samples)
    if not ordered:
        return {"n": 0}
    return {
        "p50": round(1000 * statistics.median(ordered), 3),
        "p99": round(1000 * ordered[min(len(ordered) - 1, int(0.99 * len(ordered)))], 3),
        "max": round(1000 * ordered[-1], 3),
        "n": len(ordered),
    }


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


def _config(rig: str, tmp: Path, listen: str, connect: list[str]) -> Path:
    data = yaml.safe_load(bundled_configs()[rig].read_text(encoding="utf-8"))
    data["api"] = {
        "socket": str(tmp / "api.sock"),
        "zenoh": {"listen": [listen], "connect": connect},
    }
    path = tmp / f"{rig}.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return path


@contextmanager
def _pair(network: bool) -> Iterator[tuple[Daemon, Daemon, str, str]]:
    """The arm and the lamp, READY (with ``--network``: each having heard the other)."""
    base = Path(tempfile.mkdtemp(prefix="md2r", dir="/tmp"))
    arm_at = f"tcp/127.0.0.1:{_free_port()}"
    lamp_at = f"tcp/127.0.0.1:{_free_port()}"
    extra = ["--sim", "--status-every", "0", *(["--network", NETWORK] if network else [])]
    with ExitStack() as stack:
        daemons = []
        for rig, listen, connect in (("arm", arm_at, []), ("luxo", lamp_at, [arm_at])):
            tmp = base / rig
            tmp.mkdir()
            d = Daemon(_config(rig, tmp, listen, connect), tmp, extra)
            stack.callback(d.close)
            daemons.append(d)
        for d in daemons:
            d.wait_ready()
        arm, lamp = daemons
        if network:
            for d, peer in ((arm, "luxo"), (lamp, "arm")):
                _until(lambda d=d, peer=peer: _peer_up(d, peer), f"{peer} Up")
        time.sleep(SETTLE_SECONDS)
        yield arm, lamp, arm_at, lamp_at


def _peer_up(d: Daemon, peer: str) -> bool:
    with d.client() as c:
        net = c.status().network
    return net is not None and net.peers[peer].state == "up"


def _until(probe: Any, what: str, timeout: float = WAIT) -> None:
    end = time.monotonic() + timeout
    while not probe():
        if time.monotonic() > end:
            raise RuntimeError(f"{what}: not within {timeout:g} s")
        time.sleep(0.01)


def _state(c: Client, machine: str) -> str | None:
    esm = c.status().esm
    return None if esm is None else esm.states[machine]


def _misses(d: Daemon) -> int:
    with d.client() as c:
        return c.status().timing.deadline_misses


def _timing(d: Daemon, misses_before: int) -> dict[str, Any]:
    with d.client() as c:
        t = c.status().timing
    return {
        "jitter_ms": t.jitter_ms.model_dump(),
        "deadline_misses": t.deadline_misses - misses_before,
        "window_ticks": t.window,
    }


def _quiet_phase(arm: Daemon, lamp: Daemon) -> dict[str, Any]:
    before = {"arm": _misses(arm), "luxo": _misses(lamp)}
    end = time.monotonic() + PHASE_SECONDS
    while time.monotonic() < end:
        time.sleep(0.1)
    return {"arm": _timing(arm, before["arm"]), "luxo": _timing(lamp, before["luxo"])}


class Transitions:
    """Each rig's transitions as they arrive here, stamped on this process's clock."""

    def __init__(self) -> None:
        self.lock = threading.Condition()
        self.seen: list[tuple[str, str, str, float]] = []  # rig, from, to, arrival [s]

    def handler(self, rig: str) -> Any:
        def on_sample(sample: Any) -> None:
            at = time.monotonic()
            body = json.loads(bytes(sample.payload.to_bytes()))
            with self.lock:
                for t in body["data"].get("transitions", []):
                    self.seen.append((rig, str(t.get("source")), str(t.get("target")), at))
                self.lock.notify_all()

        return on_sample

    def wait(self, rig: str, to: str, after: int, timeout: float = WAIT) -> tuple[int, float]:
        """The index and arrival of the first transition of ``rig`` into ``to`` after index
        ``after``."""
        with self.lock:
            found = self.lock.wait_for(
                lambda: next(
                    (
                        (i, s[3])
                        for i, s in enumerate(self.seen)
                        if i > after and s[0] == rig and s[2] == to
                    ),
                    None,
                ),
                timeout,
            )
        if found is None:
            raise RuntimeError(f"{rig} did not go to {to} within {timeout:g} s: {self.seen[-5:]}")
        return found

    def mark(self) -> int:
        with self.lock:
            return len(self.seen) - 1


def _talking_phase(
    arm: Daemon, lamp: Daemon, arm_at: str, lamp_at: str
) -> tuple[dict[str, Any], dict[str, Any], dict[str, float]]:
    sessions = [raw_session(arm_at), raw_session(lamp_at)]
    transitions = Transitions()
    counts: dict[str, int] = {}
    lock = threading.Lock()

    def count(name: str) -> Any:
        counts[name] = 0

        def on(sample: Any) -> None:
            with lock:
                counts[name] += 1

        return on

    subs = [
        sessions[0].declare_subscriber("motiond/arm/events/transition", transitions.handler("arm")),
        sessions[1].declare_subscriber(
            "motiond/luxo/events/transition", transitions.handler("luxo")
        ),
        sessions[0].declare_subscriber("motiond/arm/frames/tool", count("arm_frames_tool")),
        sessions[0].declare_subscriber(f"motiond/arm/net/{NAME}/heartbeat", count("arm_heartbeat")),
        sessions[1].declare_subscriber(
            f"motiond/luxo/net/{NAME}/heartbeat", count("luxo_heartbeat")
        ),
        sessions[0].declare_subscriber("motiond/arm/telemetry", count("arm_telemetry")),
        sessions[1].declare_subscriber("motiond/luxo/telemetry", count("luxo_telemetry")),
    ]
    start_lat: list[float] = []
    stop_lat: list[float] = []
    try:
        with Client(arm.socket, timeout=WAIT) as a:
            if not a.event("ready").accepted:
                raise RuntimeError("the arm refused ready")
            _until(lambda: _state(a, "arm") == "Ready", "arm Ready")
            time.sleep(0.5)  # the subscriptions reach the daemons' sessions
            before = {"arm": _misses(arm), "luxo": _misses(lamp)}
            with lock:
                for name in counts:
                    counts[name] = 0
            t0 = time.monotonic()
            moves = 0
            while time.monotonic() - t0 < PHASE_SECONDS:
                mark = transitions.mark()
                if not a.event("reach").accepted:
                    raise RuntimeError("the arm refused reach")
                _, at_arm = transitions.wait("arm", "Reaching", mark)
                _, at_lamp = transitions.wait("luxo", "Following", mark)
                start_lat.append(at_lamp - at_arm)
                for _ in range(2):  # the tool moves; the lamp's head follows it
                    a.pose("tool", POINTS[moves % 2])
                    moves += 1
                    time.sleep(1.0)
                mark = transitions.mark()
                if not a.event("stop").accepted:
                    raise RuntimeError("the arm refused stop")
                _, at_arm = transitions.wait("arm", "Ready", mark)
                _, at_lamp = transitions.wait("luxo", "Idle", mark)
                stop_lat.append(at_lamp - at_arm)
            elapsed = time.monotonic() - t0
            loops = {"arm": _timing(arm, before["arm"]), "luxo": _timing(lamp, before["luxo"])}
            with lock:
                rates = {name: round(n / elapsed, 2) for name, n in counts.items()}
    finally:
        for s in subs:
            s.undeclare()
        for session in sessions:
            session.close()
    latency = {
        "start (Ready->Reaching to Idle->Following)": _ms(start_lat),
        "stop (Reaching->Ready to Following->Idle)": _ms(stop_lat),
        "all": _ms(start_lat + stop_lat),
    }
    return latency, loops, rates


def _retarget_cost() -> dict[str, Any]:
    """What a streamed sample costs the lamp's tick, in process (Luxo on ideal buses, virtual
    time; this host's CPU clock): ``CartesianTargets.retarget_tracker`` for samples 1 cm apart
    inside the reach, and for samples out of reach (refused after at most
    ``STREAM_IK_ITERATIONS``)."""
    import numpy as np

    from motiond.daemon.behaviour import load_behaviour
    from motiond.daemon.service import Pose
    from tests.daemon.rig_support import start

    run = start("luxo")
    loop = run.loop
    loop.attach_behaviour(load_behaviour(run.rig))
    run.run_for(0.5)
    cartesian = loop.cartesian
    p0 = np.array([0.2, 0.02, 0.2])
    if not cartesian.pose(Pose("head", (0.2, 0.02, 0.2)), loop.state.time, origin="ik").accepted:
        raise RuntimeError("the lamp refused its first target")
    run.run_for(1.0)

    def cost(points: list[Any], accepted: bool) -> dict[str, float]:
        samples = []
        for p in points:
            start_t = time.perf_counter()
            out = cartesian.retarget_tracker("head", (float(p[0]), float(p[1]), float(p[2])))
            samples.append(time.perf_counter() - start_t)
            if out.accepted != accepted:
                raise RuntimeError(out.reason)
            run.step()
        return _ms(samples)

    steps = [p0 + 0.01 * np.array([0.0, np.sin(i / 5), np.cos(i / 7)]) for i in range(400)]
    far = [np.array([0.5, 0.0, 0.2 + 0.001 * i]) for i in range(200)]
    return {"reachable_1cm_steps": cost(steps, True), "out_of_reach": cost(far, False)}


def main() -> None:
    os.environ.pop("MOTIOND_NETWORK_KEY", None)  # loopback: no key needed
    out: dict[str, Any] = {"host_cpus": os.cpu_count(), "phase_seconds": PHASE_SECONDS}
    loop: dict[str, Any] = {}
    with _pair(network=False) as (arm, lamp, _, _):
        loop["alone"] = _quiet_phase(arm, lamp)
    with _pair(network=True) as (arm, lamp, arm_at, lamp_at):
        loop["network_quiet"] = _quiet_phase(arm, lamp)
        latency, talking, rates = _talking_phase(arm, lamp, arm_at, lamp_at)
        loop["network_talking"] = talking
    out["retarget_ms"] = _retarget_cost()
    out["link_latency_ms"] = latency
    out["rates_hz"] = rates
    out["loop"] = loop
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
