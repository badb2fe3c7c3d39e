"""Find the serial ports a servo-bus adapter can be on, guess which adapter each is, and check
what stops a Linux user from using them (``motiond ports``).

The ports are read from sysfs, as pyserial's ``serial.tools.list_ports_linux`` reads them
(``/sys/class/tty/<name>/device``, the USB device's ``idVendor``, ``idProduct``, ``serial``,
``manufacturer``, ``product``), with the stable ``/dev/serial/by-id/`` links udev makes. Every
filesystem root — ``/sys``, ``/dev``, ``/etc/group``, ``/proc`` and the places a package installs
to — is a field of :class:`HostView`, so the tests run on a fake tree; pyserial's own lister has
no such parameter, which is why it is not called here (tests/drivers/test_port_discovery.py
checks this module against it on the machine the tests run on).
"""

from __future__ import annotations

import os
import re
import stat
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from .adapter import read_latency_timer

__all__ = [
    "ADAPTERS",
    "HostCheck",
    "HostView",
    "PortChange",
    "SerialPortInfo",
    "adapter_guess",
    "host_checks",
    "list_serial_ports",
    "port_change",
    "wait_for_change",
]

ADAPTERS: dict[tuple[int, int | None], str] = {
    # FTDI (VID 0x0403; PIDs from the Linux kernel's drivers/usb/serial/ftdi_sio_ids.h).  The
    # ROBOTIS U2D2 is an FT232H (ROBOTIS e-Manual, U2D2 page; docs/99-motiond.rules); the older
    # USB2Dynamixel and most FTDI cables are FT232R.
    (0x0403, 0x6014): "ROBOTIS U2D2 (FTDI FT232H)",
    (0x0403, 0x6001): "FTDI FT232R (USB2Dynamixel, FTDI cables)",
    (0x0403, 0x6010): "FTDI FT2232 (dual-port adapter)",
    (0x0403, 0x6011): "FTDI FT4232 (quad-port adapter)",
    (0x0403, 0x6015): "FTDI FT-X (FT230X/FT231X adapter)",
    # WCH (VID 0x1a86; Linux drivers/usb/serial/ch341.c for 7523, cdc-acm for 55d3/55d4).
    # Waveshare's bus-servo adapter and ST/SC servo driver boards use the CH343 (55d3) or the
    # CH9102 (55d4) (Waveshare wiki, "Bus Servo Adapter (A)"); Feetech's URT-1/FE-URT boards a
    # CH340 or CH343 (docs/99-motiond.rules).
    (0x1A86, 0x55D3): "WCH CH343 (Waveshare bus-servo adapter, Feetech FE-URT board)",
    (0x1A86, 0x55D4): "WCH CH9102 (Waveshare servo driver board)",
    (0x1A86, 0x7523): "WCH CH340 (cheap USB-serial adapter, Feetech URT-1)",
    # Silicon Labs CP210x (VID 0x10c4, PID 0xea60: drivers/usb/serial/cp210x.c).
    (0x10C4, 0xEA60): "Silicon Labs CP210x (ESP32 boards, some servo drivers)",
    # ROBOTIS' own boards: OpenCR enumerates as the STM32 virtual COM port 0483:5740 (ROBOTIS'
    # OpenCR udev rule 99-opencr-cdc.rules); OpenRB-150 and later boards carry the ROBOTIS
    # vendor ID 0x2f5d (any product: matched on the vendor alone).
    (0x0483, 0x5740): "ROBOTIS OpenCR (STM32 virtual COM port)",
    (0x2F5D, None): "ROBOTIS board (OpenRB-150 …)",
}
"""(VID, PID) → what adapter it most likely is; PID ``None`` matches the whole vendor."""

BRLTTY_GRABS = frozenset({(0x1A86, 0x7523), (0x0403, 0x6001)})
"""Adapters brltty's udev rules claim as braille displays (85-brltty.rules: the CH340 and the
FT232R), so the serial device disappears a second after it appears."""

_PORT_NAMES = re.compile(r"^(ttyUSB|ttyACM|ttyXRUSB|ttyAMA|ttyTHS)\d+$")
"""USB adapters, and the on-board UARTs of the Raspberry Pi (ttyAMA) and Jetson (ttyTHS) that
servo HATs use; ttyS* (a PC's legacy UARTs, nearly always absent) are left out, as pyserial
leaves out those without a device."""


@dataclass(frozen=True)
class SerialPortInfo:
    """One serial port.

    Attributes:
        device: Its device node, e.g. ``/dev/ttyUSB0``.
        name: The kernel's name, e.g. ``ttyUSB0``.
        by_id: Its stable ``/dev/serial/by-id/…`` path (the same adapter gets it on every
            boot and in every USB socket), or None (not a USB device, or no udev).
        vid: USB vendor ID, or None (not USB).
        pid: USB product ID, or None.
        serial_number: The USB serial number string, or None.
        manufacturer: The USB manufacturer string, or None.
        product: The USB product string, or None.
        driver: The kernel driver (``ftdi_sio``, ``ch341``, ``cdc_acm``, …), or None.
        location: The USB port path (``1-1.2``), or None.
        adapter: What adapter it probably is (:data:`ADAPTERS`), or ``""``.
        latency_timer: The FTDI latency timer [s], or None (not an FTDI adapter).
    """

    device: str
    name: str
    by_id: str | None = None
    vid: int | None = None
    pid: int | None = None
    serial_number: str | None = None
    manufacturer: str | None = None
    product: str | None = None
    driver: str | None = None
    location: str | None = None
    adapter: str = ""
    latency_timer: float | None = None

    @property
    def vid_pid(self) -> str:
        """``"0403:6014"``, or ``""`` when not a USB device."""
        if self.vid is None or self.pid is None:
            return ""
        return f"{self.vid:04x}:{self.pid:04x}"

    @property
    def stable_path(self) -> str:
        """The path a config should name: the by-id link when there is one."""
        return self.by_id or self.device

    def as_dict(self) -> dict[str, object]:
        """A JSON-ready mapping (latency timer in seconds)."""
        return {
            "device": self.device,
            "name": self.name,
            "by_id": self.by_id,
            "vid_pid": self.vid_pid or None,
            "serial_number": self.serial_number,
            "manufacturer": self.manufacturer,
            "product": self.product,
            "driver": self.driver,
            "location": self.location,
            "adapter": self.adapter or None,
            "latency_timer_s": self.latency_timer,
        }


@dataclass(frozen=True)
class HostView:
    """Where to look: the host's filesystem roots and who the user is (tests: a fake tree).

    Attributes:
        sys: The sysfs root (``/sys``).
        dev: The device directory (``/dev``).
        group_file: The group database (``/etc/group``).
        proc: The process list (``/proc``).
        root: The root that installed programs live under (``/``: ``usr/bin/brltty``).
        uid: The user's ID.
        gids: The groups this process has (those added since login are missing until the
            user logs in again).
        user: The user's login name.
    """

    sys: Path = Path("/sys")
    dev: Path = Path("/dev")
    group_file: Path = Path("/etc/group")
    proc: Path = Path("/proc")
    root: Path = Path("/")
    uid: int = field(default_factory=os.getuid)
    gids: frozenset[int] = field(default_factory=lambda: frozenset({os.getgid(), *os.getgroups()}))
    user: str = field(default_factory=lambda: _login_name())

    @classmethod
    def under(cls, root: Path, *, uid: int, gids: Iterable[int], user: str) -> HostView:
        """Every root below ``root`` (``root/sys``, ``root/dev``, …): a fake host."""
        return cls(root / "sys", root / "dev", root / "etc" / "group", root / "proc", root,
                   uid, frozenset(gids), user)  # fmt: skip


def _login_name() -> str:
    for key in ("USER", "LOGNAME"):
        if os.environ.get(key):
            return os.environ[key]
    try:
        import pwd

        return pwd.getpwuid(os.getuid()).pw_name
    except (ImportError, KeyError):
        return str(os.getuid())


def adapter_guess(vid: int | None, pid: int | None) -> str:
    """What adapter a VID:PID most likely is (:data:`ADAPTERS`), or ``""``."""
    if vid is None:
        return ""
    return ADAPTERS.get((vid, pid), ADAPTERS.get((vid, None), ""))


def _read(path: Path) -> str | None:
    try:
        return path.read_text(encoding="utf-8", errors="replace").strip()
    except OSError:
        return None


def _hex(path: Path) -> int | None:
    text = _read(path)
    try:
        return int(text, 16) if text else None
    except ValueError:
        return None


def _by_id_links(dev: Path) -> dict[str, str]:
    """Kernel name → its ``/dev/serial/by-id`` link (the link's target read, not followed
    outside ``dev``: the links are relative, ``../../ttyUSB0``)."""
    out: dict[str, str] = {}
    folder = dev / "serial" / "by-id"
    try:
        entries = sorted(folder.iterdir())
    except OSError:
        return out
    for link in entries:
        try:
            target = os.readlink(link)
        except OSError:
            continue
        out.setdefault(os.path.basename(os.path.normpath(target)), str(link))
    return out


def _usb_device(device: Path, sys_root: Path) -> Path | None:
    """The USB device directory above a tty's device (the first one with ``idVendor``)."""
    here = device
    top = sys_root.resolve()
    while here != here.parent and here != top:
        if (here / "idVendor").is_file():
            return here
        here = here.parent
    return None


def _port(name: str, host: HostView, by_id: dict[str, str]) -> SerialPortInfo | None:
    link = host.sys / "class" / "tty" / name / "device"
    if not link.exists():
        return None  # a virtual terminal or pty, no hardware behind it
    device = link.resolve()
    driver_link = device / "driver"
    driver = os.path.basename(os.readlink(driver_link)) if driver_link.is_symlink() else None
    usb = _usb_device(device, host.sys)
    if usb is None and not name.startswith(("ttyAMA", "ttyTHS")):
        return None
    vid = pid = None
    serial = manufacturer = product = location = None
    if usb is not None:
        vid, pid = _hex(usb / "idVendor"), _hex(usb / "idProduct")
        serial, manufacturer = _read(usb / "serial"), _read(usb / "manufacturer")
        product, location = _read(usb / "product"), usb.name
        if driver is None:  # ttyACM: the driver is the interface's
            iface = device if (device / "bInterfaceNumber").exists() else device.parent
            dl = iface / "driver"
            driver = os.path.basename(os.readlink(dl)) if dl.is_symlink() else None
    lt = read_latency_timer(name, str(host.sys))
    return SerialPortInfo(
        device=str(host.dev / name),
        name=name,
        by_id=by_id.get(name),
        vid=vid,
        pid=pid,
        serial_number=serial,
        manufacturer=manufacturer,
        product=product,
        driver=driver,
        location=location,
        adapter=adapter_guess(vid, pid) if usb is not None else "on-board UART",
        latency_timer=lt.latency if lt is not None else None,
    )


def list_serial_ports(host: HostView | None = None) -> list[SerialPortInfo]:
    """The serial ports a servo adapter can be on (USB adapters, Pi/Jetson UARTs), sorted."""
    host = host or HostView()
    try:
        names = sorted(p.name for p in (host.sys / "class" / "tty").iterdir())
    except OSError:
        return []
    by_id = _by_id_links(host.dev)
    out = []
    for name in names:
        if not _PORT_NAMES.match(name):
            continue
        port = _port(name, host, by_id)
        if port is not None:
            out.append(port)
    return out


# --- what bites on Linux -------------------------------------------------------------------


@dataclass(frozen=True)
class HostCheck:
    """One check of the host.

    Attributes:
        level: ``"ok"``, ``"warning"`` or ``"error"``.
        what: What was found (the port, the program, the value).
        fix: How to fix it (empty when ``ok``).
    """

    level: str
    what: str
    fix: str = ""

    def as_dict(self) -> dict[str, str]:
        """A JSON-ready mapping."""
        return {"level": self.level, "what": self.what, "fix": self.fix}


def _groups(group_file: Path) -> dict[int, tuple[str, tuple[str, ...]]]:
    """GID → (name, members) from an ``/etc/group``-format file."""
    out: dict[int, tuple[str, tuple[str, ...]]] = {}
    text = _read(group_file) or ""
    for line in text.splitlines():
        parts = line.split(":")
        if len(parts) < 4 or not parts[2].isdigit():
            continue
        members = tuple(m for m in parts[3].split(",") if m)
        out[int(parts[2])] = (parts[0], members)
    return out


def _access(port: SerialPortInfo, host: HostView) -> HostCheck:
    node = Path(port.device)
    try:
        st = node.stat()
    except OSError as exc:
        return HostCheck("error", f"{port.device}: cannot be read ({exc.strerror or exc})",
                         "unplug and replug the adapter; check `dmesg | tail` for why its "
                         "device node went away")  # fmt: skip
    mode = st.st_mode
    if host.uid == 0:
        return HostCheck("ok", f"{port.device}: readable (running as root)")
    if st.st_uid == host.uid and mode & stat.S_IRUSR and mode & stat.S_IWUSR:
        return HostCheck("ok", f"{port.device}: yours")
    if mode & stat.S_IROTH and mode & stat.S_IWOTH:
        return HostCheck("ok", f"{port.device}: open to every user")
    groups = _groups(host.group_file)
    name, members = groups.get(st.st_gid, (str(st.st_gid), ()))
    if st.st_gid in host.gids and mode & stat.S_IRGRP and mode & stat.S_IWGRP:
        return HostCheck("ok", f"{port.device}: {host.user} is in its group {name}")
    if host.user in members:
        return HostCheck(
            "error",
            f"{port.device} belongs to group {name}; {host.user} was added to {name} but this "
            "login session started before that",
            f"log out and in again (or run `newgrp {name}` in this shell)",
        )
    return HostCheck(
        "error",
        f"{port.device} belongs to group {name} and {host.user} is not in it: opening it fails "
        "with 'Permission denied'",
        f"sudo usermod -aG {name} {host.user}, then log out and in again",
    )


def _processes(proc: Path) -> set[str]:
    """The command names (``comm``) of every running process."""
    out: set[str] = set()
    try:
        entries = list(proc.iterdir())
    except OSError:
        return out
    for entry in entries:
        if entry.name.isdigit():
            comm = _read(entry / "comm")
            if comm:
                out.add(comm)
    return out


BRLTTY_FILES = ("usr/bin/brltty", "bin/brltty", "usr/lib/udev/rules.d/85-brltty.rules",
                "lib/udev/rules.d/85-brltty.rules")  # fmt: skip
"""Where the brltty package puts its program and its udev rule (Debian/Ubuntu, Fedora)."""


def host_checks(ports: Sequence[SerialPortInfo], host: HostView | None = None) -> list[HostCheck]:
    """What stops this user from using the ports on this host, each with its fix: access to
    each device node (the ``dialout`` group, or the node's own), brltty (it claims CH340 and
    FT232R adapters as braille displays), ModemManager (it probes new serial ports with AT
    commands, for seconds, and the servos hear them), each FTDI latency timer above 1 ms."""
    host = host or HostView()
    out: list[HostCheck] = []
    if not ports:
        out.append(HostCheck(
            "warning",
            "no USB serial adapter found (no ttyUSB*/ttyACM* device)",
            "plug the adapter in (U2D2, Waveshare/Feetech board, …) and run `motiond ports` "
            "again; `motiond ports --replug` names the port that appears; if none does, "
            "`sudo dmesg | tail` says why (brltty claiming it, a missing driver, a charge-only "
            "cable)",
        ))  # fmt: skip
    for port in ports:
        out.append(_access(port, host))
    running = _processes(host.proc)
    installed = [p for p in BRLTTY_FILES if (host.root / p).exists()]
    if installed or "brltty" in running:
        grabbed = [p.device for p in ports if (p.vid, p.pid) in BRLTTY_GRABS]
        where = f"/{installed[0]}" if installed else "running"
        out.append(HostCheck(
            "error" if grabbed or not ports else "warning",
            f"brltty is installed ({where}): its udev rule claims CH340 (1a86:7523) and FT232R "
            "(0403:6001) adapters as braille displays, and their serial port vanishes a second "
            "after it appears" + (f" ({', '.join(grabbed)} is one)" if grabbed else ""),
            "sudo apt remove brltty (or: sudo systemctl mask brltty-udev.service), then "
            "unplug and replug the adapter",
        ))  # fmt: skip
    if "ModemManager" in running:
        out.append(HostCheck(
            "warning",
            "ModemManager is running: it opens every new serial port and sends modem probes "
            "(AT commands) for several seconds, which the servos hear and which hold the port",
            "install docs/99-motiond.rules (ENV{ID_MM_DEVICE_IGNORE}=\"1\" for the servo "
            "adapters) — or, with no modem on this machine: sudo systemctl disable --now "
            "ModemManager",
        ))  # fmt: skip
    for port in ports:
        lt = port.latency_timer
        if lt is None:
            continue
        path = host.sys / "bus" / "usb-serial" / "devices" / port.name / "latency_timer"
        if lt > 0.001 + 1e-9:
            out.append(HostCheck(
                "warning",
                f"{port.device}: FTDI latency timer {lt * 1e3:.0f} ms: every reply waits for "
                f"it, so the loop cannot run faster than about {1 / (lt + 0.001):.0f} Hz",
                f"echo 1 | sudo tee {path} (now); to keep it: sudo cp docs/99-motiond.rules "
                "/etc/udev/rules.d/ && sudo udevadm control --reload && sudo udevadm trigger",
            ))  # fmt: skip
        else:
            out.append(HostCheck("ok", f"{port.device}: FTDI latency timer {lt * 1e3:.0f} ms"))
    return out


# --- unplug / replug -----------------------------------------------------------------------


@dataclass(frozen=True)
class PortChange:
    """What changed between two listings.

    Attributes:
        appeared: Ports in the second listing only.
        disappeared: Ports in the first listing only.
    """

    appeared: tuple[SerialPortInfo, ...]
    disappeared: tuple[SerialPortInfo, ...]

    def __bool__(self) -> bool:
        return bool(self.appeared or self.disappeared)


def port_change(before: Sequence[SerialPortInfo], after: Sequence[SerialPortInfo]) -> PortChange:
    """The ports that appeared and disappeared from ``before`` to ``after`` (by device node
    and USB identity: an adapter replugged into another socket may keep its ttyUSB name)."""

    def key(p: SerialPortInfo) -> tuple[object, ...]:
        return (p.device, p.vid, p.pid, p.serial_number, p.location)

    old, new = {key(p) for p in before}, {key(p) for p in after}
    return PortChange(
        tuple(p for p in after if key(p) not in old),
        tuple(p for p in before if key(p) not in new),
    )


def wait_for_change(
    before: Sequence[SerialPortInfo],
    seconds: float,
    host: HostView | None = None,
    *,
    appear: bool = True,
    poll: float = 0.1,
    clock: Callable[[], float] = time.monotonic,
    sleep: Callable[[float], None] = time.sleep,
) -> PortChange:
    """List the ports every ``poll`` [s] for at most ``seconds`` [s] until one appears (or,
    with ``appear`` False, until any change); the change (empty when none came in time)."""
    deadline = clock() + seconds
    while True:
        change = port_change(before, list_serial_ports(host))
        if change.appeared if appear else change:
            return change
        if clock() >= deadline:
            return change
        sleep(poll)
