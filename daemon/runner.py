"""The daemon's main loop and its exit paths.

:func:`run` brings the rig up, publishes it through a :class:`LoopService`, runs the control
loop on a :class:`TickScheduler` until it is stopped, and stops the rig safely on every path:

* a stop request (SIGINT, SIGTERM, :meth:`StopFlag.request`) → the park motion, then torque off
  or hold (``shutdown.then``), within ``shutdown.timeout``; a second request skips the park;
* an exception in a tick → the same sequence; an exception during it → torque off at once;
* a lost port → handled inside the loop (hold what can be held, retry, report);
* SIGKILL → nothing here can run: the servos' Bus Watchdog stops them
  (``watchdog.bus_watchdog``), armed at start-up and fed by every tick's write.

systemd: READY once the loop runs, WATCHDOG from the loop itself every half watchdog period,
STOPPING on exit (:mod:`motiond.daemon.sdnotify`).
"""

from __future__ import annotations

import logging
import math
import signal
import threading
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from types import FrameType
from typing import Literal

from motiond import drivers
from motiond.controllers.esm import to_dot, to_mermaid
from motiond.daemon import sdnotify
from motiond.daemon.behaviour import RigBehaviour, load_behaviour
from motiond.daemon.control_loop import ControlLoop, LoopPhase
from motiond.daemon.loop_service import LoopService
from motiond.daemon.planner import Deliver, Planner, ProcessPlanner
from motiond.daemon.rig_config import RigConfig
from motiond.daemon.rig_views import RigViews
from motiond.daemon.scheduler import TickScheduler
from motiond.daemon.service import JointInfo, RigInfo
from motiond.daemon.startup import ReadinessRow, bring_up, readiness_table
from motiond.daemon.text_table import format_table

__all__ = ["RunResult", "StopFlag", "handle_signals", "readiness_text", "rig_info", "run"]

log = logging.getLogger("motiond")


class StopFlag:
    """A thread- and signal-safe stop request with its reason; counts repeated requests."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.reason = ""
        self.count = 0

    def request(self, reason: str) -> None:
        """Ask the daemon to stop (safe from a signal handler or any thread)."""
        with self._lock:
            if not self.reason:
                self.reason = reason
            self.count += 1


@contextmanager
def handle_signals(flag: StopFlag) -> Iterator[None]:
    """Route SIGINT and SIGTERM to ``flag`` while inside (main thread only); restores after."""

    def handler(signum: int, frame: FrameType | None) -> None:
        flag.request(signal.Signals(signum).name)

    old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def rig_info(rig: RigConfig, behaviour: RigBehaviour | None = None) -> RigInfo:
    """What clients may command on ``rig``."""
    b = behaviour or RigBehaviour()
    events = tuple(b.network.client_events) if b.network is not None else ()
    return RigInfo(
        rig.name,
        rig.loop.rate,
        tuple(
            JointInfo(j.name, j.soft_lower, j.soft_upper, j.limits.velocity, j.kind)
            for j in rig.actuated()
        ),
        frames=tuple(f for f in b.model.frame_names if f != "base") if b.model else (),
        clips=tuple(b.clips),
        events=events,
    )


def readiness_text(rig: RigConfig, rows: Sequence[ReadinessRow]) -> str:
    """The readiness table printed once the rig is armed: a title, then per joint its bus,
    servo ID, model, firmware, where its health is read (:attr:`ReadinessRow.health`),
    position [°], temperature [°C] and voltage [V], in columns as wide as their widest cell;
    when another tool's calibration was adopted or reset on some servo, a last column says
    which (:attr:`ReadinessRow.calibration`)."""
    table: list[tuple[str, ...]] = [
        ("joint", "bus", "id", "model", "fw", "health", "pos °", "°C", "V")
    ]
    for r in rows:
        table.append(
            (
                r.joint,
                r.bus,
                str(r.servo_id),
                r.model,
                str(r.firmware),
                r.health,
                f"{math.degrees(r.position):.1f}",
                f"{r.temperature:.0f}" if r.temperature is not None else "-",
                f"{r.voltage:.1f}" if r.voltage is not None else "-",
            )
        )
    title = f"{rig.name}: {len(rows)} joints on {len(rig.buses)} bus(es), loop {rig.loop.rate:g} Hz"
    right: tuple[bool, ...] = (False, False, True, False, True, False, True, True, True)
    if any(r.calibration != "-" for r in rows):  # another tool's calibration: say what was done
        column = ["calibration", *(r.calibration for r in rows)]
        table = [(*line, cell) for line, cell in zip(table, column, strict=True)]
        right = (*right, False)
    return "\n".join([title, *format_table(table, right)])


def _diagram(behaviour: RigBehaviour) -> Callable[[Literal["mermaid", "dot"]], str]:
    network = behaviour.network

    def draw(fmt: Literal["mermaid", "dot"]) -> str:
        if network is None:
            return _no_diagram(fmt)
        return to_mermaid(network) if fmt == "mermaid" else to_dot(network)

    return draw


@dataclass(frozen=True)
class RunResult:
    """How a run ended.

    Attributes:
        code: process exit code (0 stopped on request, 1 after an exception).
        reason: what stopped it.
        ticks: ticks run.
    """

    code: int
    reason: str
    ticks: int


def _no_diagram(fmt: Literal["mermaid", "dot"]) -> str:
    return "stateDiagram-v2\n" if fmt == "mermaid" else "digraph behaviour {}\n"


def _planner_on_demand(deliver: Deliver) -> Planner:
    """A worker-process planner whose process starts at the first plan."""
    return ProcessPlanner(deliver, prewarm=False)


def run(
    rig: RigConfig,
    make_bus: Callable[[str], drivers.Bus],
    now: Callable[[], float],
    sleep_until: Callable[[float], None],
    stop: StopFlag,
    *,
    on_service: Callable[[LoopService], None] | None = None,
    on_ready: Callable[[LoopService, ControlLoop], None] | None = None,
    on_tick: Callable[[ControlLoop], None] | None = None,
    announce: Callable[[str], None] = print,
    make_planner: Callable[[Deliver], Planner] | None = None,
) -> RunResult:
    """Run the daemon on ``rig`` until it stops (see the module docstring).

    Args:
        rig: the validated config.
        make_bus: builds each bus by name (hardware or simulator).
        now: the monotonic clock [s].
        sleep_until: waits until ``now() >= t`` (a virtual clock advances).
        stop: the stop request (signals, tests).
        on_service: called with the service before the servos are touched (starts the API
            server: commands queue until the first tick).
        on_ready: called once the rig is armed, just before the first tick (keep it short:
            the servos' Bus Watchdog is running).
        on_tick: called after every tick on the loop thread (tests drive faults from it).
        announce: where the readiness table goes.
        make_planner: builds the planner of planned motions from the service's plan inbox
            (default: a :class:`~motiond.daemon.planner.ProcessPlanner` whose worker process
            starts at the first plan; the daemon passes ``ProcessPlanner``, started at once;
            tests in virtual time pass ``InlinePlanner``).

    Raises:
        StartupError: the rig could not be brought up (nothing left with torque on).
    """
    behaviour = load_behaviour(rig)  # config errors before any servo is touched
    service = LoopService(rig_info(rig, behaviour), _diagram(behaviour))
    service.attach_rig_views(RigViews(rig, behaviour))  # the dashboard's URDF, machines, clips
    if on_service is not None:
        # Before torque-on: starting a server takes long enough to trip the Bus Watchdog if
        # it ran between arming the servos and the first tick.
        on_service(service)
    # Its worker process starts (and imports) while the servos are brought up, off this thread.
    planner = (make_planner or _planner_on_demand)(service.deliver_plan)
    try:
        loop, found = bring_up(rig, make_bus, now)
    except BaseException as exc:
        service.close(f"the rig could not be brought up: {exc}")
        planner.close()
        raise
    if loop.rig is not rig:  # an adopted calibration narrowed some soft limits: say so
        service.replace_info(rig_info(loop.rig, behaviour))
    loop.attach_behaviour(behaviour)
    service.attach_behaviour_history(loop.network.history)  # GET /v1/esm/live
    loop.publish = service.publish
    loop.take_commands = service.take_commands
    loop.commands.take_plans = service.take_plans
    loop.motions.planner = planner
    loop.log_event = service.log
    rows, _ = readiness_table(loop, found)
    announce(readiness_text(rig, rows))
    scheduler = TickScheduler(rig.loop.period, now, sleep_until)
    wd = sdnotify.watchdog_period()
    wd_every = max(1, int(wd / 2 / rig.loop.period)) if wd else 0
    code = 0
    try:
        if on_ready is not None:
            on_ready(service, loop)
        sdnotify.ready()
        sdnotify.status(f"{rig.name}: running at {rig.loop.rate:g} Hz")
        while loop.state.phase is not LoopPhase.STOPPED:
            if stop.reason:
                if loop.state.phase is not LoopPhase.PARKING:
                    loop.request_shutdown(stop.reason)
                elif stop.count > 1:
                    loop.emergency_stop_now(f"{stop.reason} (repeated: park skipped)")
                    break
            release = scheduler.wait()
            try:
                loop.tick(release)
            except Exception as exc:
                log.exception("tick %d failed", loop.state.tick_count)
                code = 1
                if loop.state.phase is LoopPhase.PARKING:
                    loop.emergency_stop_now(f"exception during shutdown: {exc!r}")
                    break
                loop.request_shutdown(f"exception: {exc!r}")
            if wd_every and loop.state.tick_count % wd_every == 0:
                sdnotify.watchdog()
            if on_tick is not None:
                on_tick(loop)
    except BaseException as exc:  # e.g. an on_tick/on_ready failure: never leave torque on
        loop.emergency_stop_now(f"aborted: {exc!r}")
        raise
    finally:
        sdnotify.stopping()
        service.close(f"the daemon stopped: {loop.state.stop_reason}")
        loop.publish(loop.snapshot())
        loop.buses.close()
        planner.close()
    return RunResult(code, loop.state.stop_reason, loop.state.tick_count)
