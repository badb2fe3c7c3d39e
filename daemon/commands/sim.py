"""``motiond sim CONFIG``: serve a rig's simulated buses on pseudo-terminals.

Each bus gets a pty whose path is printed (``bus NAME: /dev/pts/N``); the daemon, the SDK
examples or any serial tool open it like ``/dev/ttyUSB0``. Faults are injected while it runs by
typing lines on standard input (``silent 2 for=1.5``; ``help`` lists the kinds), or up front with
``--fault``. See docs/simulator.md.

CONFIG is a rig config (``configs/luxo.yaml``, or a bundled rig's name), or a bare bus list::

    buses:
      - {port: /tmp/ttySIM0, baud: 1000000, protocol: 2.0,
         servos: [{id: 1, model: xl330_m288}, {id: 2, model: xl330_m288, firmware: 52,
                   left_by_other_tool: {homing_offset: 300, drive_mode: 1}}]}

Servos as the world leaves them (``firmware:``, ``factory: true``, ``left_by_other_tool:``;
see :mod:`motiond.daemon.sim_scenario`) are set per servo in a bare list, or for a rig config in
``--scenario FILE`` (``servos: {NAME: {...}}``).
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import threading
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

from motiond.controllers.config_source import ConfigError, load_yaml_text
from motiond.controllers.local import KinematicModel, load_kinematics
from motiond.daemon.realtime import raise_priority
from motiond.daemon.rigs import ConfigNotFound, resolve_config
from motiond.daemon.sim_plugs import PLUG_HELP, PluggedServo, Plugs
from motiond.daemon.sim_scenario import Scenario, check_bare_servo_keys, read_scenario, servo_spec
from motiond.sim_backend import (
    SUPPORTED_MODELS,
    RealTimeClock,
    RigJoint,
    ServoSpec,
    SimulatedBus,
    SimulatedRig,
    UnknownModel,
    model_info,
)
from motiond.sim_backend.fault_spec import FaultSpecError, parse_fault
from motiond.sim_backend.hand import HandError
from motiond.sim_backend.hand_spec import HAND_HELP, describe_hand, parse_hand_command
from motiond.sim_backend.pty_server import PtyServer

__all__ = ["SimBus", "SimConfig", "SimPhysics", "main", "read_sim_config", "register"]


@dataclass(frozen=True)
class SimBus:
    """One bus to simulate."""

    name: str
    link: str | None
    baud: int
    protocol: float
    latency: float
    servos: tuple[ServoSpec, ...]
    echo: bool = False  # the adapter returns the host's TX on RX (docs/simulator.md)
    names: tuple[str, ...] = ()  # a rig config's servo names, one per servo (plug commands)


@dataclass(frozen=True)
class SimPhysics:
    """The rig behind the buses: its tree and which servo drives which joint."""

    model: KinematicModel
    joints: tuple[tuple[str, RigJoint], ...]  # (bus name, coupling)


@dataclass(frozen=True)
class SimConfig:
    """What ``motiond sim`` serves."""

    buses: tuple[SimBus, ...]
    physics: SimPhysics | None = None
    joint_servos: tuple[tuple[str, str], ...] = ()  # (joint, servo name) (plug commands)


def read_sim_config(path: Path, scenario: Path | None = None) -> SimConfig:
    """The buses (and, with a ``kinematics:`` section, the physics) of the config at ``path``
    (a rig config, or a bare ``buses:`` list); a rig config's servos as ``scenario`` (a
    ``--scenario`` file, :mod:`motiond.daemon.sim_scenario`) leaves them."""
    text = path.read_text(encoding="utf-8")
    doc = load_yaml_text(text, str(path))
    buses = doc.get(("buses",)) if isinstance(doc.data, dict) else None
    if isinstance(buses, list):
        if scenario is not None:
            raise doc.error(
                ("buses",),
                "--scenario is for a rig config; in a bare bus list put firmware, factory "
                "and left_by_other_tool on the servos themselves",
            )
        return SimConfig(tuple(_bare(doc, buses)))
    world = read_scenario(scenario) if scenario is not None else None
    from motiond.daemon.payload import with_payloads
    from motiond.daemon.rig_loader import load_rig  # the daemon's own validation

    rig = load_rig(text, str(path))
    out = []
    for name, bus in rig.buses.items():
        specs = []
        names = []
        for servo in rig.servos.values():
            if servo.bus != name:
                continue
            names.append(servo.name)
            try:
                model = model_info(servo.model).name
            except UnknownModel:
                raise doc.error(
                    ("servos", servo.name, "model"),
                    f"the simulator has no model {servo.model!r}; it has "
                    + ", ".join(SUPPORTED_MODELS),
                ) from None
            specs.append(_rig_servo(world, servo.name, servo.id, model))
        out.append(SimBus(name, None, bus.baud, bus.protocol, bus.latency, tuple(specs), bus.echo,
                          tuple(names)))  # fmt: skip
    if world is not None:
        world.check_names(list(rig.servos))
    physics = None
    if isinstance(doc.data, dict) and "kinematics" in doc.data:
        # The config's payload: bodies ride on the simulated rig too (as in ``motiond --sim``).
        from motiond.daemon.urdf_file import urdf_text_of

        urdf = urdf_text_of(doc.sub(("kinematics",)), rig.file)
        loaded = load_kinematics(doc, name=rig.name, urdf_text=urdf)
        tree = with_payloads(loaded, rig.payloads, rig.document)
        couplings = []
        for joint in rig.joints.values():
            if joint.servo is None:
                continue
            servo = rig.servos[joint.servo]
            bus_index = list(rig.buses).index(servo.bus)
            couplings.append(
                (
                    servo.bus,
                    RigJoint(
                        joint.name,
                        servo.id,
                        bus=bus_index,
                        direction=joint.direction,
                        offset=joint.offset,
                        gear=joint.gear_ratio,
                    ),
                )
            )
        physics = SimPhysics(tree, tuple(couplings))
    joint_servos = tuple((j.name, j.servo) for j in rig.joints.values() if j.servo is not None)
    return SimConfig(tuple(out), physics, joint_servos)


def _rig_servo(world: Scenario | None, name: str, servo_id: int, model: str) -> ServoSpec:
    """A rig config's servo: configured (Return Delay Time 0, the rig's ID and baud) unless
    the scenario leaves it otherwise."""
    if world is None or name not in world.servos:
        return ServoSpec(servo_id, model, return_delay_us=0.0)
    keys = world.servos[name]
    return servo_spec(world.doc, ("servos", name), keys, servo_id, model, 0.0)


def _bare(doc: object, buses: list[object]) -> list[SimBus]:
    from motiond.controllers.config_source import ConfigDocument

    assert isinstance(doc, ConfigDocument)
    out = []
    for i, raw in enumerate(buses):
        if not isinstance(raw, dict):
            raise doc.error(("buses", i), "must be a mapping with port, baud, protocol, servos")
        baud = raw.get("baud", 1_000_000)
        if not isinstance(baud, int) or baud <= 0:
            raise doc.error(
                ("buses", i, "baud"), f"must be a positive integer [bit/s] (got {baud!r})"
            )
        servos = raw.get("servos")
        if not isinstance(servos, list) or not servos:
            raise doc.error(("buses", i, "servos"), "must be a non-empty list of {id, model}")
        specs = []
        for k, s in enumerate(servos):
            path = ("buses", i, "servos", k)
            if not isinstance(s, dict) or not isinstance(s.get("id"), int):
                raise doc.error(path, "must be {id: INT, model: NAME}")
            model = s.get("model")
            if not isinstance(model, str):
                raise doc.error(path, "needs a model name, e.g. xl330_m288 or sts3215")
            try:
                name = model_info(model).name
            except UnknownModel as exc:
                raise doc.error((*path, "model"), str(exc)) from None
            check_bare_servo_keys(doc, path, s)
            rdt = s.get("return_delay_us", 0.0)
            if isinstance(rdt, bool) or not isinstance(rdt, (int, float)) or rdt < 0:
                raise doc.error(
                    (*path, "return_delay_us"), f"must be a delay >= 0 [µs] (got {rdt!r})"
                )
            specs.append(servo_spec(doc, path, s, s["id"], name, float(rdt)))
        link = raw.get("port")
        echo = raw.get("echo", False)
        if not isinstance(echo, bool):
            raise doc.error(("buses", i, "echo"), f"must be true or false (got {echo!r})")
        out.append(
            SimBus(
                name=str(raw.get("name", f"bus{i}")),
                link=str(link) if link is not None else None,
                baud=baud,
                protocol=float(raw.get("protocol", 2.0)),
                latency=float(raw.get("latency", 0.0)),
                servos=tuple(specs),
                echo=echo,
            )
        )
    return out


DESCRIPTION = (
    "Each bus gets a pseudo-terminal whose path is printed (bus NAME: /dev/pts/N); the daemon, "
    "the SDK examples or any serial tool open it like /dev/ttyUSB0. Faults are injected while "
    "it runs by typing lines on standard input (silent 2 for=1.5; help lists the kinds), or up "
    "front with --fault. See docs/simulator.md."
)
"""The ``--help`` description: the module docstring's second paragraph as plain text."""

HELP = (
    "commands: KIND [ID] [key=value ...] to inject a fault (kinds: silent, late, corrupt, "
    "truncate, stray_status, hardware_error, watchdog_trip, duplicate_id, wrong_model, unplug, "
    "voltage, brownout; keys: at, for, delay, count, bits, source, model_number, firmware, "
    "voltage, at_packet, packets); " + HAND_HELP + "; " + PLUG_HELP + "; 'status'; 'quit'"
)


def _status(name: str, bus: SimulatedBus) -> str:
    lines = []
    for s in bus.servos:
        fw = s.firmware
        lines.append(
            f"{name} id {s.id} {s.info.name}: torque {'on' if s.torque_on else 'off'}, "
            f"position {fw.position:+.4f} rad, current {fw.current:+.3f} A, "
            f"{fw.temperature:.1f} °C, {fw.supply:.1f} V, hardware error 0x{fw.hardware_error:02x}"
            + (", bus watchdog tripped" if fw.watchdog_tripped else "")
        )
    return "\n".join(lines)


SIM_PRIORITY = 60
"""SCHED_FIFO priority of each pty's serving thread by default: above the daemon's loop (50,
docs/operations.md "Real time") — the servos it stands in for answer whatever the host does,
so a busy host must delay the daemon, not the servos (else their Bus Watchdogs trip on a
daemon that sent in time).  The thread sleeps between packets: it takes no core whole."""


def _prioritise(priority: str) -> Callable[[], None]:
    """The serving thread's set-up for ``--priority`` (``auto``: :data:`SIM_PRIORITY` where the
    system allows it, silently normal otherwise; a number: that one, or say why not)."""

    def setup() -> None:
        if priority == "0":
            return
        why = raise_priority(SIM_PRIORITY if priority == "auto" else int(priority))
        if why and priority != "auto":
            print(f"motiond sim: normal scheduling: {why}", file=sys.stderr, flush=True)

    return setup


def _priority(text: str) -> str:
    """``--priority``'s value: ``auto`` or a SCHED_FIFO priority 0..99 (0: normal)."""
    if text == "auto" or (text.isdigit() and 0 <= int(text) <= 99):
        return text
    raise argparse.ArgumentTypeError(f"must be auto or 0..99 (got {text!r})")


def _announce(name: str, what: str) -> Callable[[str], None]:
    def say(path: str) -> None:
        print(f"bus {name}: {what} {path}", flush=True)

    return say


def _run(args: argparse.Namespace) -> int:
    try:
        path = resolve_config(args.config)
        scenario = Path(args.scenario) if args.scenario is not None else None
        config = read_sim_config(Path(path), scenario)
    except (ConfigNotFound, ConfigError, OSError) as exc:
        print(f"motiond sim: {exc}", file=sys.stderr)
        return 2
    if args.link_dir is not None:
        try:  # a udev-like directory of links: made if missing, as `mkdir -p` would
            Path(args.link_dir).mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            reason = exc.strerror or exc
            print(f"motiond sim: --link-dir {args.link_dir}: {reason}", file=sys.stderr)
            return 2
    clock = RealTimeClock()
    lock = threading.Lock()  # one for all buses: they may share one rig
    servers: list[tuple[str, SimulatedBus, PtyServer]] = []
    named: list[PluggedServo] = []
    joint_of = {servo: joint for joint, servo in config.joint_servos}
    for b in config.buses:
        specs = b.servos
        if args.factory:  # every servo as it comes out of the box (ID 1, factory baud)
            specs = tuple(replace(s, factory=True, return_delay_us=None) for s in specs)
        bus = SimulatedBus(specs, baudrate=b.baud, clock=clock, adapter_latency=b.latency)
        for servo_name, sim_servo in zip(b.names, bus.servos, strict=False):
            named.append(PluggedServo(b.name, servo_name, joint_of.get(servo_name), sim_servo))
        bus.port.echo = b.echo
        link = b.link
        if args.link_dir is not None:
            link = str(Path(args.link_dir) / b.name)
        server = PtyServer(
            bus,
            link=link,
            lock=lock,
            on_replug=_announce(b.name, "replugged"),
            on_serve=_prioritise(args.priority),
        )
        servers.append((b.name, bus, server))
    if not named:  # a bare bus list: 'plug all' / 'unplug all' still work
        named = [PluggedServo(name, f"{name}:{s.id}", None, s) for name, bus, _ in servers
                 for s in bus.servos]  # fmt: skip
    plugs = Plugs(named, {name: bus for name, bus, _ in servers}, lock)

    rig = None
    if config.physics is not None:
        rig = SimulatedRig(
            config.physics.model,
            [bus for _, bus, _ in servers],
            [coupling for _, coupling in config.physics.joints],
        )
    try:
        for spec in args.fault or ():
            for _, bus, _ in servers:
                bus.faults.add(parse_fault(spec, clock.now(), bus.packets))
    except FaultSpecError as exc:
        print(f"motiond sim: --fault: {exc}", file=sys.stderr)
        return 2
    for name, _, server in servers:  # every bus's link checked before any pty is made
        try:
            server.check_link()
        except FileExistsError as exc:
            print(f"motiond sim: bus {name}: {exc}", file=sys.stderr)
            return 2
    for name, _, server in servers:
        pty = server.start()
        extra = f" (link {server.link})" if server.link is not None else ""
        print(f"bus {name}: {pty}{extra}", flush=True)
    if args.unplugged:
        plugs.unplug_all()
        print("servos: all unplugged; 'plug JOINT' (or 'plug all') on stdin", flush=True)
    if config.physics is not None:
        print(f"physics: {config.physics.model.n} joints under gravity", flush=True)
    done = threading.Event()
    if args.duration is not None:
        timer = threading.Timer(args.duration, done.set)
        timer.daemon = True
        timer.start()
    try:
        _command_loop(servers, clock, done, rig, plugs, until_eof=args.duration is None)
    finally:
        for _, _, server in servers:
            server.stop()
    return 0


def _hand_line(text: str, rig: SimulatedRig | None, lock: threading.Lock) -> str | None:
    """What a hand command on ``text`` did (``None``: the line is not a hand command)."""
    names = list(rig.model.dof_names) if rig is not None else []
    try:
        command = parse_hand_command(text, names)
        if command is None:
            return None
        if rig is None:
            return "error: the hand moves a rig's joints: this config has no kinematics: section"
        with lock:
            if command.verb == "hands":
                return "\n".join(describe_hand(h) for h in rig.hands.values()) or "no hands"
            assert command.joint is not None
            if command.verb == "release":
                had = rig.release(command.joint)
                return f"released {command.joint}" if had else f"no hand on {command.joint}"
            hand = rig.hand(
                command.joint,
                command.position,
                command.torque,
                strength=command.strength,
                speed=command.speed,
            )
        return describe_hand(hand)
    except HandError as exc:
        return f"error: {exc}"


def _command_loop(
    servers: list[tuple[str, SimulatedBus, PtyServer]],
    clock: RealTimeClock,
    done: threading.Event,
    rig: SimulatedRig | None = None,
    plugs: Plugs | None = None,
    *,
    until_eof: bool = True,
) -> None:
    """Serve the stdin commands until ``done`` (``quit``, Ctrl-C, ``--duration``'s timer) —
    or, with ``until_eof``, the end of standard input."""

    def read_commands() -> None:
        for line in sys.stdin:
            text = line.strip()
            if not text:
                continue
            if text in ("quit", "exit"):
                break
            if text == "help":
                print(HELP, flush=True)
            elif text == "status":
                for name, bus, server in servers:
                    with server.lock:
                        print(_status(name, bus), flush=True)
            elif (said := _hand_line(text, rig, servers[0][2].lock)) is not None:
                print(said, flush=True)
            elif plugs is not None and (said := plugs.line(text)) is not None:
                print(said, flush=True)
            else:
                try:
                    for _, bus, server in servers:
                        with server.lock:
                            bus.faults.add(parse_fault(text, clock.now(), bus.packets))
                    print(f"fault: {text}", flush=True)
                except FaultSpecError as exc:
                    print(f"error: {exc}", flush=True)
        else:  # end of input, not `quit` (a script's `&` gives it /dev/null)
            if not until_eof:
                return  # --duration's timer ends it
            print(
                "motiond sim: end of standard input, stopping. To serve in the background, "
                "keep its input open (`sleep infinity | motiond sim ...`) or give --duration "
                "SECONDS.",
                file=sys.stderr, flush=True,
            )  # fmt: skip
        done.set()

    threading.Thread(target=read_commands, name="motiond-sim-stdin", daemon=True).start()
    with contextlib.suppress(KeyboardInterrupt):
        done.wait()


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add ``sim`` to the ``motiond`` command line."""
    p = sub.add_parser(
        "sim",
        help="serve a rig's simulated buses on pseudo-terminals",
        description=DESCRIPTION,
    )
    p.add_argument("config", help="rig config path or bundled rig name, or a bare buses: list")
    p.add_argument(
        "--link-dir",
        help="also make a symlink DIR/<bus name> to each pty (DIR is created if missing)",
    )
    p.add_argument(
        "--fault", action="append", help="inject a fault from the start, e.g. 'silent 2 for=1'"
    )
    p.add_argument(
        "--scenario",
        help="rig config only: a YAML file 'servos: {NAME: {factory: true, firmware: N, "
        "left_by_other_tool: {...}}}' (docs/simulator.md)",
    )
    p.add_argument(
        "--factory",
        action="store_true",
        help="every servo as it comes out of the box: ID 1, the model's factory baud rate "
        "(to try motiond setup-motors)",
    )
    p.add_argument(
        "--unplugged",
        action="store_true",
        help="start with every servo unplugged; 'plug JOINT' / 'plug all' on stdin plugs them in",
    )
    p.add_argument("--duration", type=float, help="stop after this many seconds")
    p.add_argument(
        "--priority",
        type=_priority,
        default="auto",
        help=f"SCHED_FIFO priority of the serving threads (default auto: {SIM_PRIORITY} where "
        "allowed — root or CAP_SYS_NICE — so that a busy host delays the daemon, not the "
        "simulated servos; 0: normal scheduling)",
    )
    p.set_defaults(handler=_run)


def main(argv: list[str] | None = None) -> int:
    """``python -m motiond.daemon.commands.sim CONFIG``: the same as ``motiond sim CONFIG``."""
    parser = argparse.ArgumentParser(prog="motiond")
    register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["sim", *(sys.argv[1:] if argv is None else argv)])
    handler = args.handler
    result: int = handler(args)
    return result


if __name__ == "__main__":  # pragma: no cover - exercised through a subprocess in the tests
    sys.exit(main())
