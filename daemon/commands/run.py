"""``motiond run --config FILE [--sim] [--dashboard] [--network NETWORK]`` (also the default
without a sub-command; ``--adopt`` or ``--reset`` for servos another tool left calibrated) and
``motiond check-config FILE``."""

from __future__ import annotations

import argparse
import dataclasses
import io
import logging
import os
import secrets
import sys
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Literal

from motiond import drivers
from motiond.controllers.config_source import ConfigError
from motiond.daemon.api import ApiConfigError, ApiServer, ApiSettings, default_socket_path
from motiond.daemon.api.server import dashboard_url
from motiond.daemon.behaviour import load_behaviour
from motiond.daemon.control_loop import ControlLoop
from motiond.daemon.driver_bus import driver_bus_config, simulated_lines, simulated_port
from motiond.daemon.feasibility import validate_rig
from motiond.daemon.frame_stream import FrameStreams, open_frame_streams
from motiond.daemon.loop_service import LoopService
from motiond.daemon.network_part import NetworkPart, NetworkRefused, PartPlan, plan_part
from motiond.daemon.planner import ProcessPlanner
from motiond.daemon.realtime import RealtimeReport, precise_sleep_until, prepare, restore
from motiond.daemon.rig_calibration import with_calibration
from motiond.daemon.rig_config import ApiConfig, RigConfig
from motiond.daemon.rig_loader import load_rig_file
from motiond.daemon.rigs import ConfigNotFound, resolve_config
from motiond.daemon.runner import StopFlag, handle_signals, run
from motiond.daemon.serial_lock import open_locked
from motiond.daemon.startup import StartupError
from motiond.daemon.status_line import LOG_PERIOD, TERMINAL_PERIOD, StatusLine, status_text
from motiond.daemon.zenoh_server import ZenohServer, ZenohStartError

__all__ = [
    "PacedClock",
    "add_run_arguments",
    "api_settings",
    "check_config",
    "foreign_calibration",
    "live_status",
    "register",
    "run_daemon",
]


LOG_FORMAT = "%(asctime)s %(name)s %(levelname)s %(message)s"


def _load(name: str) -> RigConfig:
    # with the rig's calibration file applied (motiond calibrate; docs/operations.md)
    return with_calibration(load_rig_file(resolve_config(name), check_sections=validate_rig))


def check_config(args: argparse.Namespace) -> int:
    """Validate a rig config; print a one-line summary or the first error (exit 0 / 2)."""
    try:
        rig = _load(args.file)
    except (ConfigError, ConfigNotFound) as exc:
        print(f"motiond: {exc}", file=sys.stderr)
        return 2
    virtual = len(rig.joints) - len(rig.actuated())
    extra = "" if rig.behaviour is None else ", behaviour network checked"
    print(
        f"{rig.file}: ok — rig {rig.name!r}, {len(rig.actuated())} servo joints"
        f"{f' + {virtual} virtual' if virtual else ''} on {len(rig.buses)} bus(es), "
        f"{rig.loop.rate:g} Hz{extra}"
    )
    return 0


live_status = status_text
"""The one-line status (:func:`motiond.daemon.status_line.status_text`)."""


class PacedClock:
    """The simulator's clock for ``--sim``: virtual time (the wire model advances it while the
    SDKs wait for replies), paced to the wall clock between ticks.

    Args:
        spin: busy-wait this long before each wall-clock deadline [s]
            (:func:`~motiond.daemon.realtime.precise_sleep_until`).
    """

    def __init__(self, spin: float = 0.0) -> None:
        from motiond.sim_backend.clock import VirtualClock

        self.clock = VirtualClock(0.0)
        self._origin = time.monotonic()
        self.spin = spin

    def resync(self) -> None:
        """Tie the wall clock to the present virtual time.  Called just before the first tick:
        start-up (imports, the API server, bring-up in virtual time) takes wall time that never
        happened on the simulated wire; without this the first tick would jump the virtual clock
        by it and trip every servo's Bus Watchdog."""
        self._origin = time.monotonic() - self.clock.now()

    def sleep_until(self, t: float) -> None:
        precise_sleep_until(self._origin + t, self.spin)
        self.clock.advance_to(max(t, time.monotonic() - self._origin))


def foreign_calibration(args: argparse.Namespace) -> Literal["refuse", "adopt", "reset"]:
    """What start-up does with calibration another tool left on a servo: ``--adopt``,
    ``--reset``, or refuse (``drivers.BusConfig.foreign_calibration``)."""
    if getattr(args, "adopt", False):
        return "adopt"
    if getattr(args, "reset", False):
        return "reset"
    return "refuse"


def api_settings(
    rig_name: str, api: ApiConfig, *, dashboard: bool, environ: Mapping[str, str]
) -> ApiSettings:
    """Where the API listens for this run: the rig's ``api:`` section, and for the dashboard
    (``--dashboard`` or ``api.dashboard: true``) a TCP listener with a token.

    The dashboard's listener is ``api.host``/``api.port`` when given, else 127.0.0.1 on a free
    port (the URL printed says which); its token is ``$<api.token_env>`` when set, else a new
    random one for this run (``secrets.token_urlsafe(32)``: 256 bits). Without the dashboard a
    loopback listener takes the token only if the variable is set, as before.

    Args:
        rig_name: the rig's name (the default socket path).
        api: the rig config's ``api:`` section.
        dashboard: whether this run serves the dashboard.
        environ: the environment (the token variable).
    """
    socket = Path(api.socket) if api.socket else default_socket_path(rig_name)
    token = environ.get(api.token_env) or None
    host, port = api.host, api.port
    if dashboard:
        if host is None:
            host, port = "127.0.0.1", 0
        if token is None:
            token = secrets.token_urlsafe(32)
    return ApiSettings(socket, host, port, token, allow_origins=api.allow_origins)


def start_zenoh(
    service: LoopService, rig: RigConfig, settings: ApiSettings, environ: Mapping[str, str]
) -> ZenohServer:
    """Start the rig's Zenoh session (``api.zenoh``; docs/zenoh.md) and say where it is.

    Commands over Zenoh need ``$<api.token_env>``; without it they are refused (said here).
    """
    config = rig.api.zenoh
    if config is None:
        raise ValueError(f"{rig.file}: api.zenoh is off; there is no Zenoh session to start")
    token = environ.get(rig.api.token_env) or None
    server = ZenohServer(
        service,
        rig.name,
        config,
        settings,
        token=token,
        token_env=rig.api.token_env,
        status_rate=rig.loop.status_rate,
    )
    server.start()
    where = ", ".join((*config.listen, *(f"connect {e}" for e in config.connect)))
    commands = (
        "commands need the token"
        if token is not None
        else f"commands refused: ${rig.api.token_env} is not set"
    )
    print(f"motiond: Zenoh on {where} (keys motiond/{rig.name}/…; {commands})")
    return server


def run_daemon(args: argparse.Namespace) -> int:
    """Run the daemon on ``args.config`` until SIGINT/SIGTERM; the exit code says how it ended."""
    live = sys.stdout.isatty()
    if isinstance(sys.stdout, io.TextIOWrapper):
        # A pipe or a file is block-buffered: the readiness table and the status lines would
        # reach a service's log only at exit.
        sys.stdout.reconfigure(line_buffering=True)
    period = getattr(args, "status_every", None)
    if period is None:
        period = TERMINAL_PERIOD if live else LOG_PERIOD
    try:
        status = StatusLine(sys.stdout, live, period)
    except ValueError as exc:
        print(f"motiond: --status-every: {exc}", file=sys.stderr)
        return 2
    logging.basicConfig(level=logging.INFO, handlers=[status.handler(sys.stderr, LOG_FORMAT)])
    if args.config is None:
        print("motiond: give --config FILE (a rig YAML or a bundled rig name)", file=sys.stderr)
        return 2
    try:
        rig = _load(args.config)
    except (ConfigError, ConfigNotFound) as exc:
        print(f"motiond: {exc}", file=sys.stderr)
        return 2
    if args.sim or any(b.backend == "sim" for b in rig.buses.values()):
        rig = rig.with_sim()
    plan: PartPlan | None = None
    if getattr(args, "network", None):  # before any servo: read, check, compare the part
        try:
            plan = plan_part(rig, args.network, os.environ)
        except NetworkRefused as exc:
            print(f"motiond: {exc}", file=sys.stderr)
            return 2
        for warning in plan.warnings:
            print(f"motiond: warning: {warning}", file=sys.stderr)
        if plan.zenoh is not None:  # the network file's endpoints: the config has no api.zenoh
            rig = dataclasses.replace(rig, api=dataclasses.replace(rig.api, zenoh=plan.zenoh))

    paced = PacedClock(rig.loop.spin)
    sim = all(b.backend == "sim" for b in rig.buses.values())
    lines = {}
    if sim:  # with kinematics: the simulated servos move the rig under gravity
        lines = simulated_lines(rig, paced.clock, load_behaviour(rig).model)

    policy = foreign_calibration(args)

    def make_bus(name: str) -> drivers.Bus:
        cfg = dataclasses.replace(driver_bus_config(rig, name), foreign_calibration=policy)
        if rig.buses[name].backend == "sim":
            line = lines.get(name) or simulated_port(rig, name, paced.clock)
            bus = drivers.ServoBus(cfg, serial=line.port, clock=paced.clock.now)
        else:  # locked: a second motiond or motiond torque-off is refused, never fights it
            bus = drivers.ServoBus(cfg, serial_factory=open_locked)
        return bus

    api: list[ApiServer] = []
    zenoh: list[ZenohServer] = []
    parts: list[NetworkPart] = []
    streams: list[FrameStreams] = []
    realtime: list[RealtimeReport] = []
    dashboard = bool(getattr(args, "dashboard", False)) or rig.api.dashboard
    settings = api_settings(rig.name, rig.api, dashboard=dashboard, environ=os.environ)
    try:  # before any servo moves: a token too short, a port out of range
        settings.check()
    except ApiConfigError as exc:
        print(f"motiond: api: {exc}", file=sys.stderr)
        return 2
    urls: list[str] = []

    def on_service(service: LoopService) -> None:
        server = ApiServer(service, settings)
        server.start()
        api.append(server)
        tcp = server.tcp_address
        print(
            f"motiond: API on {settings.socket}"
            + (f" and {settings.host}:{tcp[1]}" if tcp is not None else "")
        )
        if dashboard and tcp is not None and settings.host is not None:
            urls.append(dashboard_url(settings.host, tcp[1], settings.token))
        if rig.api.zenoh is not None:  # before prepare(): Zenoh's threads keep normal scheduling
            zenoh.append(start_zenoh(service, rig, settings, os.environ))
        if plan is not None:  # its thread too; refused here if a peer runs another network
            part = NetworkPart(plan, zenoh[0].session, zenoh[0].run_id, service, rig.loop.period)
            parts.append(part)
            part.start()
            part.join()
            print(part.startup_line())
            frames = open_frame_streams(  # the sender's thread too
                plan.network, rig, zenoh[0].session, zenoh[0].run_id, service, plan.key, part.links
            )
            if frames is not None:
                streams.append(frames)
                print(frames.startup_line())
        # Last thing before the servos are touched: later threads (none) would inherit the
        # priority; the API server's thread keeps normal scheduling below the loop.
        report = prepare(rig.loop.priority, rig.loop.lock_memory)
        realtime.append(report)
        for warning in report.warnings:
            print(f"motiond: warning: {warning}", file=sys.stderr)
        for note in report.notes:
            print(f"motiond: loop: {note}")
        if report.priority:
            print(f"motiond: loop: SCHED_FIFO priority {report.priority}")
            for part in parts:  # heartbeats and losses on time on a loaded host
                part.links.realtime(max(1, report.priority - 1))
            for frames in streams:  # samples younger than peer_lost on a loaded host
                frames.realtime(max(1, report.priority - 1))

    every = status.every(rig.loop.rate)

    def status_line(loop: ControlLoop) -> None:
        """Every ``--status-every`` seconds: one line of state, rate, jitter, misses, faults
        (redrawn in place on a terminal, with the command to send an event)."""
        if not every or loop.state.tick_count % every:
            return
        where = str(api[0].socket_path) if live and api and api[0].socket_path else ""
        status.show(status_text(loop.snapshot(), where))

    def announce(readiness: str) -> None:
        """The readiness table, then the dashboard's URL (Jupyter's way: one line to open)."""
        print(readiness)
        for url in urls:
            print(f"Dashboard: {url}")

    now = paced.clock.now if sim else time.monotonic

    def hardware_sleep(t: float) -> None:
        precise_sleep_until(t, rig.loop.spin)

    sleep_until = paced.sleep_until if sim else hardware_sleep

    def ready(loop: ControlLoop) -> None:
        """Just before the first tick: the network part joins the loop; the sim's clock."""
        for part in parts:
            loop.network.peers = part
        for frames in streams:  # streamed targets (a network's streams:)
            frames.attach(loop)
        if sim:
            paced.resync()

    stop = StopFlag()
    try:
        with handle_signals(stop):
            result = run(
                rig,
                make_bus,
                now,
                sleep_until,
                stop,
                on_service=on_service,
                on_ready=lambda service, loop: ready(loop),
                on_tick=status_line,
                announce=announce,
                # its worker process starts (and imports) once the servos are up and the loop
                # runs — or at the first plan, if one comes sooner
                make_planner=lambda deliver: ProcessPlanner(deliver, prewarm_after=3.0),
            )
    except StartupError as exc:
        print(f"motiond: {exc}", file=sys.stderr)
        return 3
    except ApiConfigError as exc:
        print(f"motiond: api: {exc}", file=sys.stderr)
        return 2
    except ZenohStartError as exc:
        print(f"motiond: api.zenoh: {exc}", file=sys.stderr)
        return 2
    except NetworkRefused as exc:
        print(f"motiond: {exc}", file=sys.stderr)
        return 2
    finally:
        for part in parts:
            part.stop()
        for frames in streams:
            frames.stop()
        for zenoh_server in zenoh:
            zenoh_server.stop()
        for server in api:
            server.stop()
        for report in realtime:  # this process may go on (tests run the daemon in-process)
            restore(report)
    status.end()
    print(f"motiond: stopped ({result.reason}) after {result.ticks} ticks", file=sys.stderr)
    return result.code


def add_run_arguments(parser: argparse.ArgumentParser) -> None:
    """``--config`` and ``--sim`` (on the ``run`` sub-command and, via cli.py, the top level)."""
    parser.add_argument("--config", help="rig YAML path or bundled rig name (luxo, arm, hand)")
    parser.add_argument("--sim", action="store_true", help="run on the simulated bus")
    parser.add_argument(
        "--dashboard",
        action="store_true",
        help="serve the browser dashboard and print its URL (with a token of this run); "
        "listens on api.host/api.port if set, else 127.0.0.1 on a free port (api.dashboard: "
        "true in the config does the same)",
    )
    parser.add_argument(
        "--status-every",
        type=float,
        metavar="SECONDS",
        help=f"seconds between two status lines (default: {TERMINAL_PERIOD:g} on a terminal, "
        f"redrawn in place; {LOG_PERIOD:g} otherwise, one plain line each; 0: none)",
    )
    parser.add_argument(
        "--network",
        metavar="FILE",
        help="run this rig's part of a network of rigs (a network YAML or a bundled network's "
        "name, docs/networks.md): checked before any servo moves, refused (exit 2) when it "
        "does not verify or this rig's behaviour is not the one verified",
    )
    found = parser.add_mutually_exclusive_group()
    found.add_argument(
        "--adopt",
        action="store_true",
        help="a servo carries another tool's calibration (Homing Offset, Drive Mode, position "
        "limits): use it for this run (logged) instead of refusing to start",
    )
    found.add_argument(
        "--reset",
        action="store_true",
        help="a servo carries another tool's calibration: write the factory values (Homing "
        "Offset 0, Drive Mode 0, full position range; each write logged) and start",
    )


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add ``run`` and ``check-config``."""
    p = sub.add_parser("run", help="run the daemon on a rig (the default command)")
    add_run_arguments(p)
    p.set_defaults(handler=run_daemon)
    c = sub.add_parser("check-config", help="validate a rig config and report the first error")
    c.add_argument("file", help="rig YAML path or bundled rig name")
    c.set_defaults(handler=check_config)
