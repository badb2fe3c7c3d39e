"""``motiond ports``: the serial ports a servo adapter is on, and what stops you using them.

Lists every USB serial port with its VID:PID, serial number, manufacturer and product, the
stable ``/dev/serial/by-id/`` path to put in a config and a guess of the adapter (U2D2,
Waveshare bus-servo board, CH340, …), then checks what bites on Linux — the ``dialout`` group,
brltty, ModemManager, the FTDI latency timer — and says how to fix each.  ``--replug`` names the
port an adapter gets: unplug it, press Enter, plug it in, press Enter (or ``--wait-seconds N``
without prompts: it waits that long for a port to appear).  ``--json`` prints one JSON object.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable, Sequence
from pathlib import Path

from motiond.drivers.port_discovery import (
    HostCheck,
    HostView,
    PortChange,
    SerialPortInfo,
    host_checks,
    list_serial_ports,
    port_change,
    wait_for_change,
)

__all__ = ["register", "run_ports"]

DESCRIPTION = (
    "Lists every USB serial port with its VID:PID, serial number, manufacturer and product, the "
    "stable /dev/serial/by-id/ path to put in a config and a guess of the adapter (U2D2, "
    "Waveshare bus-servo board, CH340, ...), then checks what bites on Linux - the dialout "
    "group, brltty, ModemManager, the FTDI latency timer - and says how to fix each. --replug "
    "names the port an adapter gets: unplug it, press Enter, plug it in, press Enter (or "
    "--wait-seconds N without prompts). --json prints one JSON object."
)
"""The ``--help`` description (the module docstring as plain text)."""

REPLUG_SETTLE = 5.0  # [s] after Enter, how long udev may take to make the new device node


def _describe(p: SerialPortInfo) -> list[str]:
    head = f"{p.device}"
    if p.vid_pid:
        head += f"  {p.vid_pid}"
    if p.adapter:
        head += f"  {p.adapter}"
    lines = [head]
    details = [
        ("stable path", p.by_id or "(none: no udev by-id link; see docs/99-motiond.rules)"),
        ("manufacturer", p.manufacturer),
        ("product", p.product),
        ("serial", p.serial_number),
        ("driver", p.driver),
        ("USB port", p.location),
    ]
    if p.latency_timer is not None:
        details.append(("latency timer", f"{p.latency_timer * 1e3:.0f} ms"))
    for label, value in details:
        if value:
            lines.append(f"    {label}: {value}")
    return lines


def _print_checks(checks: Sequence[HostCheck], out: Callable[[str], None]) -> None:
    for c in checks:
        out(f"{c.level}: {c.what}")
        if c.fix:
            out(f"    fix: {c.fix}")


def _change_text(change: PortChange) -> list[str]:
    if change.appeared:
        lines = []
        for p in change.appeared:
            lines.append(f"the adapter is {p.device}" + (f" ({p.adapter})" if p.adapter else ""))
            lines.append(f"put this in the config's bus port: {p.stable_path}")
        return lines
    if change.disappeared:
        gone = ", ".join(p.device for p in change.disappeared)
        return [f"{gone} went away and nothing came back: plug the adapter in again"]
    return ["no port appeared: is the cable a data cable (some are charge-only)? "
            "`sudo dmesg | tail` says what the kernel saw"]  # fmt: skip


def run_ports(
    args: argparse.Namespace,
    host: HostView | None = None,
    *,
    prompt: Callable[[str], str] = input,
    out: Callable[[str], None] = print,
) -> int:
    """``motiond ports``; the host view and prompt are parameters for the tests.

    Returns 0 when no check is an error (and, with ``--replug``, a port appeared), else 1.
    """
    host = host or HostView()
    change: PortChange | None = None
    if args.replug:
        if args.wait_seconds is not None:
            before = list_serial_ports(host)
            if not args.json:
                out(f"plug the adapter in now (waiting up to {args.wait_seconds:g} s) …")
            change = wait_for_change(before, args.wait_seconds, host)
        else:
            try:
                prompt("unplug the adapter, then press Enter ")
                before = list_serial_ports(host)
                prompt("plug it in, then press Enter ")
            except EOFError:
                out("motiond ports --replug: no answer on stdin; use --wait-seconds N to run "
                    "without prompts")  # fmt: skip
                return 2
            change = wait_for_change(before, REPLUG_SETTLE, host)
            if not change.appeared:  # plugged in before the first Enter: compare with nothing
                change = port_change([], list_serial_ports(host)) if not before else change
    ports = list_serial_ports(host)
    checks = host_checks(ports, host)
    failed = any(c.level == "error" for c in checks) or (change is not None and not change.appeared)
    if args.json:
        doc: dict[str, object] = {
            "ports": [p.as_dict() for p in ports],
            "checks": [c.as_dict() for c in checks],
        }
        if change is not None:
            doc["appeared"] = [p.as_dict() for p in change.appeared]
            doc["disappeared"] = [p.as_dict() for p in change.disappeared]
        out(json.dumps(doc, indent=2))
        return 1 if failed else 0
    if change is not None:
        for line in _change_text(change):
            out(line)
        out("")
    if ports:
        out(f"{len(ports)} serial port(s):")
        for p in ports:
            for line in _describe(p):
                out(line)
        out("")
    _print_checks(checks, out)
    return 1 if failed else 0


def _run(args: argparse.Namespace) -> int:
    host = None
    if args.root is not None:  # a fake host tree (tests, or an image being prepared)
        import os

        host = HostView.under(Path(args.root), uid=os.getuid(), gids=os.getgroups(),
                              user=HostView().user)  # fmt: skip
    return run_ports(args, host)


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add ``ports`` to the ``motiond`` command line."""
    p = sub.add_parser(
        "ports",
        help="list serial ports (adapter, VID:PID, stable path) and check dialout, brltty, "
        "ModemManager, FTDI latency",
        description=DESCRIPTION,
    )
    p.add_argument(
        "--replug",
        action="store_true",
        help="name the port an adapter gets: unplug it, Enter, plug it in, Enter",
    )
    p.add_argument(
        "--wait-seconds",
        type=float,
        metavar="N",
        help="with --replug: no prompts; wait up to N s for a port to appear",
    )
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    p.add_argument("--root", help=argparse.SUPPRESS)  # a fake host tree (sys/, dev/, etc/, proc/)
    p.set_defaults(handler=_run)
