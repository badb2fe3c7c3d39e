"""``motiond ports`` on fake hosts built as the kernel and udev lay them out, and on this one.

The fake trees follow the layouts the kernel documents (Documentation/ABI/testing/sysfs-bus-usb:
``/sys/class/tty/ttyUSB0/device`` → the usb-serial port under the interface ``1-1:1.0`` under
the device ``1-1`` with ``idVendor``/``idProduct``/``serial``/``manufacturer``/``product``; a
``ttyACM`` device link straight to the interface; the FTDI ``latency_timer`` under
``/sys/bus/usb-serial/devices/``) and udev's ``/dev/serial/by-id/usb-…`` links.  On this machine
the listing is compared with pyserial's own ``serial.tools.list_ports`` (an independent reader of
the same sysfs).
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import pytest
from serial.tools import list_ports

from motiond.daemon.commands.ports import run_ports
from motiond.drivers.port_discovery import (
    HostView,
    host_checks,
    list_serial_ports,
    port_change,
    wait_for_change,
)

USER = "ada"
UID = 4242  # not the owner of the fake nodes (the test process is)


def add_usb_port(
    root: Path,
    name: str,
    *,
    vid: str,
    pid: str,
    serial: str,
    driver: str,
    usb: str = "1-1",
    product: str = "USB <-> Serial Converter",
    manufacturer: str = "FTDI",
    latency_ms: int | None = None,
) -> None:
    """One USB serial adapter in the fake tree: sysfs device, tty class link, device node and
    its by-id link, as the kernel and udev make them."""
    sys = root / "sys"
    device = sys / "devices" / "pci0000:00" / "0000:00:14.0" / "usb1" / usb
    device.mkdir(parents=True)
    for key, value in (("idVendor", vid), ("idProduct", pid), ("serial", serial),
                       ("manufacturer", manufacturer), ("product", product)):  # fmt: skip
        (device / key).write_text(value + "\n")
    iface = device / f"{usb}:1.0"
    iface.mkdir()
    (iface / "bInterfaceNumber").write_text("00\n")
    drivers = sys / "bus" / "usb" / "drivers" / driver
    drivers.mkdir(parents=True, exist_ok=True)
    if name.startswith("ttyUSB"):  # usb-serial: a port device below the interface
        port = iface / name
        port.mkdir()
        serial_drivers = sys / "bus" / "usb-serial" / "drivers" / driver
        serial_drivers.mkdir(parents=True, exist_ok=True)
        (port / "driver").symlink_to(os.path.relpath(serial_drivers, port))
        if latency_ms is not None:
            (port / "latency_timer").write_text(f"{latency_ms}\n")
        links = sys / "bus" / "usb-serial" / "devices"
        links.mkdir(parents=True, exist_ok=True)
        (links / name).symlink_to(os.path.relpath(port, links))
    else:  # cdc_acm: the tty's device is the interface itself
        port = iface
        (iface / "driver").symlink_to(os.path.relpath(drivers, iface))
    tty = port / "tty" / name
    tty.mkdir(parents=True)
    (tty / "device").symlink_to(os.path.relpath(port, tty))
    cls = sys / "class" / "tty"
    cls.mkdir(parents=True, exist_ok=True)
    (cls / name).symlink_to(os.path.relpath(tty, cls))
    dev = root / "dev"
    by_id = dev / "serial" / "by-id"
    by_id.mkdir(parents=True, exist_ok=True)
    node = dev / name
    node.write_text("")
    node.chmod(0o660)
    (by_id / f"usb-{manufacturer}_{product.replace(' ', '_')}_{serial}-if00-port0").symlink_to(
        f"../../{name}"
    )


def base_tree(root: Path, *, members: str = "") -> int:
    """An empty host: sysfs with a virtual console, /dev, /etc/group naming the fake nodes'
    group ``dialout``, an empty /proc.  Returns that group's ID."""
    (root / "sys" / "class" / "tty" / "tty0").mkdir(parents=True)  # no device: skipped
    (root / "dev").mkdir()
    (root / "proc").mkdir()
    (root / "etc").mkdir()
    gid = (root / "dev").stat().st_gid
    (root / "etc" / "group").write_text(f"root:x:0:\ndialout:x:{gid}:{members}\nplugdev:x:46:\n")
    return gid


def host(root: Path, gids: set[int]) -> HostView:
    return HostView.under(root, uid=UID, gids=gids, user=USER)


def u2d2(root: Path, latency_ms: int = 16) -> None:
    add_usb_port(root, "ttyUSB0", vid="0403", pid="6014", serial="FT6Z5XDE", driver="ftdi_sio",
                 latency_ms=latency_ms)  # fmt: skip


def args(**kw: object) -> argparse.Namespace:
    base: dict[str, object] = {"replug": False, "wait_seconds": None, "json": False}
    return argparse.Namespace(**{**base, **kw})


def test_a_u2d2_is_listed_with_its_identity_and_stable_path(tmp_path: Path) -> None:
    gid = base_tree(tmp_path)
    u2d2(tmp_path)
    [port] = list_serial_ports(host(tmp_path, {gid}))
    assert port.device == str(tmp_path / "dev" / "ttyUSB0")
    assert (port.vid_pid, port.serial_number, port.driver) == ("0403:6014", "FT6Z5XDE", "ftdi_sio")
    assert (port.manufacturer, port.product, port.location) == (
        "FTDI", "USB <-> Serial Converter", "1-1",
    )  # fmt: skip
    assert port.by_id == str(
        tmp_path / "dev/serial/by-id/usb-FTDI_USB_<->_Serial_Converter_FT6Z5XDE-if00-port0"
    )
    assert port.stable_path == port.by_id
    assert "U2D2" in port.adapter
    assert "FT232H" in port.adapter
    assert port.latency_timer == pytest.approx(0.016)


def test_a_ch343_on_cdc_acm_is_the_waveshare_board(tmp_path: Path) -> None:
    gid = base_tree(tmp_path)
    add_usb_port(tmp_path, "ttyACM0", vid="1a86", pid="55d3", serial="5434012345",
                 driver="cdc_acm", manufacturer="WCH", product="USB Single Serial")  # fmt: skip
    [port] = list_serial_ports(host(tmp_path, {gid}))
    assert (port.name, port.vid_pid, port.driver) == ("ttyACM0", "1a86:55d3", "cdc_acm")
    assert "CH343" in port.adapter
    assert "Waveshare" in port.adapter
    assert port.latency_timer is None  # not FTDI: nothing to check
    assert not [c for c in host_checks([port], host(tmp_path, {gid})) if c.level != "ok"]


def test_the_ftdi_latency_timer_above_1_ms_is_a_warning_with_its_fix(tmp_path: Path) -> None:
    gid = base_tree(tmp_path)
    u2d2(tmp_path, latency_ms=16)
    view = host(tmp_path, {gid})
    checks = host_checks(list_serial_ports(view), view)
    [lt] = [c for c in checks if "latency timer" in c.what]
    assert lt.level == "warning"
    assert "16 ms" in lt.what
    assert "59 Hz" in lt.what
    path = tmp_path / "sys/bus/usb-serial/devices/ttyUSB0/latency_timer"
    assert f"echo 1 | sudo tee {path}" in lt.fix
    assert "99-motiond.rules" in lt.fix
    assert path.read_text().strip() == "16"  # the fix names the very file the kernel reads


def test_the_ftdi_latency_timer_at_1_ms_is_ok(tmp_path: Path) -> None:
    gid = base_tree(tmp_path)
    u2d2(tmp_path, latency_ms=1)
    view = host(tmp_path, {gid})
    assert [c.level for c in host_checks(list_serial_ports(view), view)] == ["ok", "ok"]


def test_a_user_not_in_dialout_is_told_the_usermod_command(tmp_path: Path) -> None:
    base_tree(tmp_path)
    u2d2(tmp_path, latency_ms=1)
    view = host(tmp_path, {1000})
    [access] = [c for c in host_checks(list_serial_ports(view), view) if c.level == "error"]
    assert "group dialout" in access.what
    assert f"{USER} is not in it" in access.what
    assert access.fix == f"sudo usermod -aG dialout {USER}, then log out and in again"


def test_a_user_added_to_dialout_since_login_is_told_to_log_in_again(tmp_path: Path) -> None:
    base_tree(tmp_path, members=f"pi,{USER}")
    u2d2(tmp_path, latency_ms=1)
    view = host(tmp_path, {1000})  # /etc/group lists them; this session's groups do not
    [access] = [c for c in host_checks(list_serial_ports(view), view) if c.level == "error"]
    assert "was added to dialout" in access.what
    assert "newgrp dialout" in access.fix


def test_brltty_installed_with_a_ch340_is_an_error_with_the_fix(tmp_path: Path) -> None:
    gid = base_tree(tmp_path)
    add_usb_port(tmp_path, "ttyUSB0", vid="1a86", pid="7523", serial="", driver="ch341",
                 manufacturer="QinHeng", product="USB Serial")  # fmt: skip
    (tmp_path / "usr" / "bin").mkdir(parents=True)
    (tmp_path / "usr" / "bin" / "brltty").write_text("")
    view = host(tmp_path, {gid})
    ports = list_serial_ports(view)
    assert "CH340" in ports[0].adapter
    [brl] = [c for c in host_checks(ports, view) if c.what.startswith("brltty")]
    assert brl.level == "error"
    assert "/usr/bin/brltty" in brl.what
    assert str(tmp_path / "dev" / "ttyUSB0") in brl.what
    assert brl.fix.startswith("sudo apt remove brltty")
    # brltty without an adapter it claims: still said, as a warning
    (tmp_path / "usr" / "bin" / "brltty").unlink()
    (tmp_path / "proc" / "77").mkdir()
    (tmp_path / "proc" / "77" / "comm").write_text("brltty\n")
    [brl] = [c for c in host_checks([], view) if c.what.startswith("brltty")]
    assert brl.level == "error"
    assert "running" in brl.what


def test_modemmanager_running_is_a_warning_with_the_udev_rule(tmp_path: Path) -> None:
    gid = base_tree(tmp_path)
    u2d2(tmp_path, latency_ms=1)
    for pid, comm in ((1, "systemd"), (812, "ModemManager"), (900, "bash")):
        (tmp_path / "proc" / str(pid)).mkdir()
        (tmp_path / "proc" / str(pid) / "comm").write_text(comm + "\n")
    (tmp_path / "proc" / "self").mkdir()
    view = host(tmp_path, {gid})
    [mm] = [c for c in host_checks(list_serial_ports(view), view) if "ModemManager" in c.what]
    assert mm.level == "warning"
    assert "ID_MM_DEVICE_IGNORE" in mm.fix
    assert "systemctl disable --now ModemManager" in mm.fix


def test_no_adapter_says_so_and_what_to_do(tmp_path: Path) -> None:
    gid = base_tree(tmp_path)
    view = host(tmp_path, {gid})
    lines: list[str] = []
    assert run_ports(args(), view, out=lines.append) == 0
    assert lines[0] == "warning: no USB serial adapter found (no ttyUSB*/ttyACM* device)"
    assert "--replug" in lines[1]
    assert "dmesg" in lines[1]


def test_replug_names_the_port_that_appeared(tmp_path: Path) -> None:
    gid = base_tree(tmp_path)
    add_usb_port(tmp_path, "ttyACM0", vid="2f5d", pid="2202", serial="A1", driver="cdc_acm",
                 usb="1-2", manufacturer="ROBOTIS", product="OpenRB-150")  # fmt: skip
    view = host(tmp_path, {gid})
    asked: list[str] = []

    def enter(text: str) -> str:
        asked.append(text)
        if len(asked) == 2:  # "plug it in": the U2D2 appears
            u2d2(tmp_path, latency_ms=1)
        return ""

    lines: list[str] = []
    assert run_ports(args(replug=True), view, prompt=enter, out=lines.append) == 0
    assert asked == ["unplug the adapter, then press Enter ", "plug it in, then press Enter "]
    assert lines[0] == f"the adapter is {tmp_path}/dev/ttyUSB0 (ROBOTIS U2D2 (FTDI FT232H))"
    assert lines[1].endswith("usb-FTDI_USB_<->_Serial_Converter_FT6Z5XDE-if00-port0")
    assert any("ROBOTIS board" in line for line in lines)  # the OpenRB-150 still listed


def test_replug_without_prompts_waits_for_the_port(tmp_path: Path) -> None:
    gid = base_tree(tmp_path)
    view = host(tmp_path, {gid})
    now = [0.0]

    def sleep(dt: float) -> None:
        now[0] += dt
        if now[0] >= 1.0 and not (tmp_path / "dev" / "ttyUSB0").exists():
            u2d2(tmp_path, latency_ms=1)

    change = wait_for_change([], 3.0, view, clock=lambda: now[0], sleep=sleep)
    assert [p.name for p in change.appeared] == ["ttyUSB0"]
    assert 1.0 <= now[0] < 1.2
    nothing = wait_for_change(list_serial_ports(view), 0.5, view, clock=lambda: now[0],
                              sleep=sleep)  # fmt: skip
    assert not nothing
    assert now[0] >= 1.5
    lines: list[str] = []
    code = run_ports(args(replug=True, wait_seconds=0.0, json=True), view, out=lines.append)
    doc = json.loads("\n".join(lines))
    assert code == 1
    assert doc["appeared"] == []
    assert doc["ports"][0]["vid_pid"] == "0403:6014"


def test_port_change_sees_an_adapter_moved_to_another_socket(tmp_path: Path) -> None:
    gid = base_tree(tmp_path)
    u2d2(tmp_path)
    view = host(tmp_path, {gid})
    before = list_serial_ports(view)
    other = tmp_path / "other"
    base_tree(other)
    add_usb_port(other, "ttyUSB0", vid="0403", pid="6014", serial="FT6Z5XDE",
                 driver="ftdi_sio", usb="1-4")  # fmt: skip
    after = list_serial_ports(host(other, {gid}))
    change = port_change(before, after)
    assert [p.location for p in change.appeared] == ["1-4"]
    assert [p.location for p in change.disappeared] == ["1-1"]


def test_json_carries_ports_and_checks(tmp_path: Path) -> None:
    base_tree(tmp_path)
    u2d2(tmp_path, latency_ms=16)
    lines: list[str] = []
    assert run_ports(args(json=True), host(tmp_path, {1000}), out=lines.append) == 1
    doc = json.loads("\n".join(lines))
    assert doc["ports"][0]["latency_timer_s"] == pytest.approx(0.016)
    assert doc["ports"][0]["adapter"] == "ROBOTIS U2D2 (FTDI FT232H)"
    assert {c["level"] for c in doc["checks"]} == {"error", "warning"}


def test_on_this_machine_the_usb_ports_are_pyserials() -> None:
    """The real host: our listing's USB ports are those pyserial lists with a VID (this CI
    machine has none — then both are empty and `motiond ports` says what to do)."""
    ours = {(p.device, p.vid, p.pid, p.serial_number) for p in list_serial_ports() if p.vid}
    theirs = {(p.device, p.vid, p.pid, p.serial_number) for p in list_ports.comports() if p.vid}
    assert ours == theirs
    lines: list[str] = []
    assert run_ports(args(json=True), out=lines.append) in (0, 1)
    doc = json.loads("\n".join(lines))
    if not doc["ports"]:
        assert doc["checks"][0]["what"].startswith("no USB serial adapter found")
