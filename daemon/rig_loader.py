"""Loading and validating a rig config: YAML text → :class:`RigConfig`, or a :class:`ConfigError`.

Every message names ``file:line: key.path: what is wrong — what to do``; the first error stops
the load (nothing is half-applied: the daemon starts only from a fully valid config).
Numbers without a unit are SI; strings may carry one (``"90 deg"``, ``"5 ms"``, ``"1 Mbps"`` is
not accepted — baud is a plain integer).  Cross-references are checked (a joint's servo exists,
a servo's bus exists, no two servos share an ID on one bus, park poses inside the soft limits,
a servo's model is one the drivers know and of its bus's family).
"""

from __future__ import annotations

import difflib
import math
import urllib.parse
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, cast

from motiond import drivers
from motiond.controllers.config_source import (
    ConfigDocument,
    ConfigError,
    KeyPath,
    load_yaml_text,
    parse_quantity,
)
from motiond.daemon.config_file import read_config_file
from motiond.daemon.payload import load_payloads
from motiond.daemon.rig_config import (
    ApiConfig,
    Backend,
    BusConfig,
    FeedforwardConfig,
    JointConfig,
    JointLimits,
    LoopConfig,
    PayloadConfig,
    RigConfig,
    SafetyConfig,
    ServoConfig,
    ShutdownConfig,
    TrackingConfig,
    WatchdogConfig,
)
from motiond.daemon.zenoh_config import (
    DEFAULT_PORT,
    ZenohConfig,
    endpoint_problem,
    security_problem,
    zenoh_missing,
)
from motiond.daemon.zenoh_tls import NO_SUCH_FILE, TLSFileError, ZenohTLS, check_server_tls
from motiond.drivers.models import all_models

__all__ = ["TOP_LEVEL_KEYS", "load_rig", "load_rig_file", "read_config_file"]

TOP_LEVEL_KEYS = (
    "name",
    "description",
    "loop",
    "buses",
    "servos",
    "joints",
    "safety",
    "shutdown",
    "watchdog",
    "api",
    "kinematics",
    "behaviour",
    "clips",
    "feedforward",
    "payload",
    "poses",
    "targets",
    "tracking",
    "obstacles",
    "calibration",
)
_BACKENDS: tuple[Backend, ...] = ("dynamixel", "feetech", "sim")
_DXL_BAUDS = (9600, 57600, 115200, 1_000_000, 2_000_000, 3_000_000, 4_000_000, 4_500_000)
_FEETECH_BAUDS = (38400, 57600, 115200, 128000, 250000, 500000, 1_000_000)


class _Reader:
    """Typed access to one mapping of the document, with unknown-key detection."""

    def __init__(self, doc: ConfigDocument, path: KeyPath, allowed: tuple[str, ...]) -> None:
        self.doc = doc
        self.path = path
        value = doc.get(path) if path else doc.data
        if not isinstance(value, dict):
            raise doc.error(path, f"must be a mapping (got {_kind(value)})")
        self.data: dict[Any, Any] = value
        for key in value:
            if key not in allowed:
                hint = difflib.get_close_matches(str(key), allowed, n=1)
                what = f"did you mean {hint[0]!r}?" if hint else f"known keys: {', '.join(allowed)}"
                raise doc.error((*path, key), f"unknown key; {what}")

    def err(self, key: str | None, problem: str) -> ConfigError:
        return self.doc.error(self.path if key is None else (*self.path, key), problem)

    def has(self, key: str) -> bool:
        return key in self.data and self.data[key] is not None

    def raw(self, key: str) -> Any:
        if key not in self.data:
            raise self.err(None, f"missing {key!r}")
        return self.data[key]

    def quantity(
        self,
        key: str,
        kind: str,
        default: float | None = None,
        *,
        unit: str | None = None,
        positive: bool = False,
        minimum: float | None = None,
    ) -> float:
        if not self.has(key):
            if default is None:
                raise self.err(None, f"missing {key!r} ({kind})")
            return default
        try:
            value = parse_quantity(self.data[key], kind, where="value", default_unit=unit)
        except ValueError as exc:
            raise self.err(key, str(exc)) from None
        if positive and not value > 0.0:
            raise self.err(key, f"must be > 0 (got {self.data[key]!r})")
        if minimum is not None and value < minimum:
            raise self.err(key, f"must be >= {minimum:g} (got {self.data[key]!r})")
        return value

    def number(self, key: str, default: float, *, lo: float, hi: float) -> float:
        """A plain dimensionless number within [lo, hi]."""
        if not self.has(key):
            return default
        value = self.data[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.err(key, f"must be a plain number (got {value!r})")
        if not (math.isfinite(value) and lo <= value <= hi):
            raise self.err(key, f"must be within [{lo:g}, {hi:g}] (got {value!r})")
        return float(value)

    def integer(self, key: str, default: int | None = None, *, lo: int, hi: int) -> int:
        if not self.has(key):
            if default is None:
                raise self.err(None, f"missing {key!r} (an integer)")
            return default
        value = self.data[key]
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.err(key, f"must be an integer (got {value!r})")
        if not lo <= value <= hi:
            raise self.err(key, f"must be within [{lo}, {hi}] (got {value})")
        return value

    def boolean(self, key: str, default: bool) -> bool:
        if not self.has(key):
            return default
        value = self.data[key]
        if not isinstance(value, bool):
            raise self.err(key, f"must be true or false (got {value!r})")
        return value

    def text(self, key: str, default: str | None = None) -> str:
        if not self.has(key):
            if default is None:
                raise self.err(None, f"missing {key!r} (a string)")
            return default
        value = self.data[key]
        if not isinstance(value, str) or not value:
            raise self.err(key, f"must be a non-empty string (got {value!r})")
        return value

    def choice(self, key: str, choices: tuple[str, ...], default: str | None = None) -> str:
        value = self.text(key, default)
        if value not in choices:
            raise self.err(key, f"must be one of {', '.join(choices)} (got {value!r})")
        return value

    def mapping_names(self, key: str) -> list[str]:
        value = self.raw(key)
        if not isinstance(value, dict) or not value:
            raise self.err(key, f"must be a non-empty mapping of names (got {_kind(value)})")
        for name in value:
            if not isinstance(name, str) or not name.isidentifier():
                raise self.doc.error(
                    (*self.path, key, name),
                    "names must be identifiers (letters, digits, _; not starting with a digit)",
                )
        return [str(n) for n in value]


def _kind(value: object) -> str:
    if value is None:
        return "nothing"
    if isinstance(value, dict):
        return "a mapping"
    if isinstance(value, list):
        return "a list"
    return f"{value!r}"


def _fmt(value: float, kind: str) -> str:
    return f"{math.degrees(value):.4g}°" if kind == "revolute" else f"{value * 1000:.4g} mm"


def _loop(doc: ConfigDocument) -> LoopConfig:
    r = _Reader(
        doc,
        ("loop",),
        ("rate", "status_rate", "telemetry_rate", "spin", "priority", "lock_memory"),
    )
    rate = r.quantity("rate", "frequency", positive=True)
    if rate > 2000.0:
        raise r.err("rate", f"{rate:g} Hz is beyond any servo bus (max 2000 Hz)")
    status = r.quantity("status_rate", "frequency", 5.0, positive=True)
    telemetry = r.quantity("telemetry_rate", "frequency", min(50.0, rate), positive=True)
    if status > rate:
        raise r.err("status_rate", f"{status:g} Hz exceeds the loop rate {rate:g} Hz")
    if telemetry > rate:
        raise r.err("telemetry_rate", f"{telemetry:g} Hz exceeds the loop rate {rate:g} Hz")
    spin = r.quantity("spin", "time", min(0.0005, 0.1 / rate), minimum=0.0)
    if spin > 0.5 / rate:
        raise r.err(
            "spin",
            f"{spin * 1e3:g} ms is more than half the {1e3 / rate:g} ms period; "
            "spin 0.5 ms (or less) is plenty",
        )
    priority: int | None = None  # auto
    if r.has("priority") and r.raw("priority") != "auto":
        priority = r.integer("priority", 0, lo=0, hi=99)
    lock = r.boolean("lock_memory", False)
    return LoopConfig(rate, status, telemetry, spin, priority, lock)


def _bus(doc: ConfigDocument, name: str) -> BusConfig:
    r = _Reader(
        doc,
        ("buses", name),
        ("backend", "port", "baud", "protocol", "latency", "timeout", "family", "echo"),
    )
    backend = cast(Backend, r.choice("backend", _BACKENDS))
    family_default = "feetech" if backend == "feetech" else "dynamixel"
    family = r.choice("family", ("dynamixel", "feetech"), family_default)
    if backend != "sim" and family != backend:
        raise r.err("family", f"a {backend} bus carries {backend} servos (got {family!r})")
    port = r.text("port", "sim://" + name if backend == "sim" else None)
    baud = r.integer("baud", 1_000_000, lo=9600, hi=4_500_000)
    allowed = _FEETECH_BAUDS if family == "feetech" else _DXL_BAUDS
    if baud not in allowed:
        raise r.err("baud", f"{family} servos take one of {allowed} (got {baud})")
    if family == "feetech":
        protocol = 0.0
        if r.has("protocol") and r.raw("protocol") not in (0, 0.0):
            raise r.err("protocol", "Feetech SCS/STS buses have protocol 0 (or omit it)")
    else:
        value = r.raw("protocol") if r.has("protocol") else 2.0
        if value not in (1, 1.0, 2, 2.0):
            raise r.err("protocol", f"Dynamixel protocol must be 1.0 or 2.0 (got {value!r})")
        protocol = float(value)
    latency = r.quantity("latency", "time", 0.001, minimum=0.0)
    timeout = r.quantity("timeout", "time", 0.004, positive=True)
    if backend != "sim" and timeout <= latency:  # the drivers refuse it at bring-up: say so here
        raise r.err(
            "timeout",
            f"{timeout * 1e3:g} ms does not exceed the adapter's latency {latency * 1e3:g} ms: "
            f"every reply would arrive after it; raise `timeout` to at least "
            f"{(latency + 0.002) * 1e3:g} ms, or set the adapter's latency timer to 1 ms "
            "(docs/drivers.md) and `latency` with it",
        )
    echo = r.boolean("echo", False)  # an adapter that returns its own TX (docs/configuration.md)
    return BusConfig(name, backend, port, baud, protocol, latency, timeout, family, echo)  # type: ignore[arg-type]


def _servo(doc: ConfigDocument, name: str, buses: Mapping[str, BusConfig]) -> ServoConfig:
    r = _Reader(doc, ("servos", name), ("bus", "id", "model"))
    if r.has("bus"):
        bus = r.text("bus")
    elif len(buses) == 1:
        bus = next(iter(buses))
    else:
        raise r.err(None, f"missing 'bus' (one of {', '.join(buses)})")
    if bus not in buses:
        raise r.err("bus", f"no bus {bus!r}; buses are: {', '.join(buses)}")
    hi = 253 if buses[bus].family == "feetech" else 252
    servo_id = r.integer("id", lo=0, hi=hi)
    model = r.text("model")
    try:
        spec = drivers.model_by_name(model)
    except drivers.ConfigurationError:
        known = all_models()
        hint = difflib.get_close_matches(model.upper(), known, n=1, cutoff=0.6)
        what = f"did you mean {hint[0]!r}?" if hint else "`motiond models` lists the known ones"
        raise r.err("model", f"unknown servo model {model!r}; {what}") from None
    feetech = spec.protocol is drivers.Protocol.FEETECH
    if feetech != (buses[bus].family == "feetech"):
        family = buses[bus].family
        raise r.err(
            "model",
            f"{spec.name} is a {'Feetech' if feetech else 'Dynamixel'} servo but bus {bus!r} "
            f"carries {family} servos; put it on a "
            f"{'feetech' if feetech else 'dynamixel'} bus",
        )
    return ServoConfig(name, bus, servo_id, model)


def _limits(doc: ConfigDocument, path: KeyPath, kind: str) -> JointLimits:
    r = _Reader(doc, path, ("min", "max", "velocity", "acceleration", "torque", "force"))
    qk = "angle" if kind == "revolute" else "length"
    vk = "angular_velocity" if kind == "revolute" else "velocity"
    lo = r.quantity("min", qk)
    hi = r.quantity("max", qk)
    if not lo < hi:
        raise r.err(None, f"min {_fmt(lo, kind)} > max {_fmt(hi, kind)}; swap them")
    if kind == "revolute" and hi - lo > 4.0 * math.pi:
        raise r.err(None, "a revolute joint's range must be at most 720°")
    vel = r.quantity("velocity", vk, positive=True)
    if kind == "revolute":
        acc = r.quantity("acceleration", "angular_acceleration", positive=True)
        effort = r.quantity("torque", "torque", positive=True)
        if r.has("force"):
            raise r.err("force", "a revolute joint takes 'torque' [N·m], not 'force'")
    else:  # linear acceleration [m/s²] and force [N] as plain SI numbers
        acc = r.number("acceleration", math.nan, lo=1e-9, hi=1e6)
        effort = r.number("force", math.nan, lo=1e-9, hi=1e6)
        if r.has("torque"):
            raise r.err("torque", "a prismatic joint takes 'force' [N], not 'torque'")
        for key, value in (("acceleration", acc), ("force", effort)):
            if math.isnan(value):
                raise r.err(None, f"missing {key!r} (a plain number in SI units)")
    return JointLimits(lo, hi, vel, acc, effort)


def _joint(doc: ConfigDocument, name: str, servos: Mapping[str, ServoConfig]) -> JointConfig:
    path: KeyPath = ("joints", name)
    r = _Reader(
        doc,
        path,
        (
            "servo",
            "kind",
            "offset",
            "direction",
            "gear_ratio",
            "limits",
            "margin",
            "home",
            "stiffness",
        ),
    )
    kind = r.choice("kind", ("revolute", "prismatic"), "revolute")
    servo: str | None = None
    if r.has("servo"):
        servo = r.text("servo")
        if servo not in servos:
            raise r.err("servo", f"no servo {servo!r}; servos are: {', '.join(servos)}")
    direction = r.integer("direction", 1, lo=-1, hi=1)
    if direction == 0:
        raise r.err("direction", "must be +1 or -1 (got 0)")
    gear = r.number("gear_ratio", 1.0, lo=1e-3, hi=1e4)
    if not r.has("limits"):
        raise r.err(None, "missing 'limits' (min, max, velocity, acceleration, torque)")
    limits = _limits(doc, (*path, "limits"), kind)
    qk = "angle" if kind == "revolute" else "length"
    margin = r.quantity("margin", qk, 0.0, minimum=0.0)
    if 2.0 * margin >= limits.upper - limits.lower:
        raise r.err("margin", f"{_fmt(margin, kind)} on each side leaves no range")
    home = r.quantity("home", qk, min(max(0.0, limits.lower + margin), limits.upper - margin))
    if not limits.lower + margin <= home <= limits.upper - margin:
        raise r.err(
            "home",
            f"{_fmt(home, kind)} is outside the soft limits "
            f"[{_fmt(limits.lower + margin, kind)}, {_fmt(limits.upper - margin, kind)}]",
        )
    offset = r.quantity("offset", "angle", 0.0)
    if servo is None and any(r.has(k) for k in ("offset", "gear_ratio", "direction", "stiffness")):
        raise r.err(
            None, "a virtual joint (no servo) takes no offset, direction, gear_ratio or stiffness"
        )
    stiffness = None
    if r.has("stiffness"):
        unit = "N·m/rad" if kind == "revolute" else "N/m"
        stiffness = r.number("stiffness", 0.0, lo=-math.inf, hi=1e6)
        if stiffness <= 0.0:
            raise r.err("stiffness", f"must be > 0 {unit} (got {r.data['stiffness']!r})")
    return JointConfig(name, servo, offset, direction, gear, limits, margin, kind, home, stiffness)  # type: ignore[arg-type]


def _feedforward(doc: ConfigDocument) -> FeedforwardConfig:
    if "feedforward" not in doc.data:
        return FeedforwardConfig()
    r = _Reader(doc, ("feedforward",), ("enabled", "max_offset", "ramp"))
    default = FeedforwardConfig()
    enabled = default.enabled
    if r.has("enabled"):
        value = r.data["enabled"]
        if not isinstance(value, bool):
            raise r.err("enabled", f"must be true or false (got {value!r})")
        enabled = value
    max_offset = r.quantity("max_offset", "angle", default.max_offset, positive=True)
    ramp = r.quantity("ramp", "time", default.ramp, minimum=0.0)
    return FeedforwardConfig(enabled, max_offset, ramp)


def _payloads(doc: ConfigDocument) -> tuple[PayloadConfig, ...]:
    payloads = load_payloads(doc)
    if payloads and "kinematics" not in doc.data:
        raise doc.error(
            ("payload",), "needs a kinematics: section (the frames a payload is fixed to)"
        )
    return payloads


_LINEAR_ACCELERATION = {"m/s^2": 1.0, "m/s2": 1.0, "mm/s^2": 1e-3, "mm/s2": 1e-3}


def _linear_acceleration(r: _Reader, key: str, default: float) -> float:
    """A linear acceleration [m/s²]: a plain number, or a string in m/s^2 or mm/s^2."""
    if not r.has(key):
        return default
    value = r.data[key]
    if isinstance(value, str):
        number, _, unit = value.strip().partition(" ")
        scale = _LINEAR_ACCELERATION.get(unit.strip())
        try:
            parsed = float(number) * scale if scale is not None else math.nan
        except ValueError:
            parsed = math.nan
        if not math.isfinite(parsed):
            raise r.err(key, f"{value!r} is not an acceleration (write e.g. 1 m/s^2 or 500 mm/s^2)")
        value = parsed
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise r.err(key, f"must be an acceleration in m/s^2 (got {value!r})")
    if not value > 0.0:
        raise r.err(key, f"must be > 0 (got {r.data[key]!r})")
    return float(value)


def _tracking(doc: ConfigDocument) -> TrackingConfig:
    if "tracking" not in doc.data:
        return TrackingConfig()
    r = _Reader(
        doc,
        ("tracking",),
        (
            "max_speed",
            "max_acceleration",
            "max_angular_speed",
            "max_angular_acceleration",
            "tolerance",
            "angular_tolerance",
        ),
    )
    d = TrackingConfig()
    speed = r.quantity("max_speed", "velocity", d.max_speed, positive=True)
    if speed > 5.0:
        raise r.err("max_speed", f"{speed:g} m/s is beyond any servo rig here (max 5 m/s)")
    return TrackingConfig(
        speed,
        _linear_acceleration(r, "max_acceleration", d.max_acceleration),
        r.quantity("max_angular_speed", "angular_velocity", d.max_angular_speed, positive=True),
        r.quantity(
            "max_angular_acceleration",
            "angular_acceleration",
            d.max_angular_acceleration,
            positive=True,
        ),
        r.quantity("tolerance", "length", d.tolerance, positive=True),
        r.quantity("angular_tolerance", "angle", d.angular_tolerance, positive=True),
    )


def _safety(doc: ConfigDocument) -> SafetyConfig:
    if "safety" not in doc.data:
        return SafetyConfig()
    r = _Reader(
        doc,
        ("safety",),
        (
            "temperature",
            "voltage",
            "derate_floor",
            "stale_after",
            "reboot",
        ),
    )
    d = SafetyConfig()
    t_derate, t_shut = d.temperature_derate, d.temperature_shutdown
    if r.has("temperature"):
        t = _Reader(doc, ("safety", "temperature"), ("derate", "shutdown"))
        t_derate = t.quantity("derate", "temperature", d.temperature_derate)
        t_shut = t.quantity("shutdown", "temperature", d.temperature_shutdown)
        if not t_derate < t_shut:
            raise t.err(None, f"derate {t_derate:g} °C must be below shutdown {t_shut:g} °C")
    v_derate, v_low, v_high = d.voltage_low_derate, d.voltage_low_shutdown, d.voltage_high_shutdown
    if r.has("voltage"):
        v = _Reader(
            doc, ("safety", "voltage"), ("derate_below", "shutdown_below", "shutdown_above")
        )
        v_derate = v.quantity("derate_below", "voltage", d.voltage_low_derate, positive=True)
        v_low = v.quantity("shutdown_below", "voltage", d.voltage_low_shutdown, positive=True)
        v_high = v.quantity("shutdown_above", "voltage", d.voltage_high_shutdown, positive=True)
        if not v_low < v_derate < v_high:
            raise v.err(
                None,
                f"need shutdown_below {v_low:g} V < derate_below {v_derate:g} V "
                f"< shutdown_above {v_high:g} V",
            )
    floor = r.number("derate_floor", d.derate_floor, lo=0.0, hi=1.0)
    stale = r.quantity("stale_after", "time", d.stale_after, positive=True)
    attempts, window = d.reboot_attempts, d.reboot_window
    if r.has("reboot"):
        b = _Reader(doc, ("safety", "reboot"), ("attempts", "window", "settle"))
        attempts = b.integer("attempts", d.reboot_attempts, lo=0, hi=10)
        window = b.quantity("window", "time", d.reboot_window, positive=True)
        settle = b.quantity("settle", "time", d.reboot_settle, positive=True)
    else:
        settle = d.reboot_settle
    return SafetyConfig(
        t_derate, t_shut, v_derate, v_low, v_high, floor, stale, attempts, window, settle
    )


def _shutdown(doc: ConfigDocument, joints: Mapping[str, JointConfig]) -> ShutdownConfig:
    if "shutdown" not in doc.data:
        return ShutdownConfig()
    r = _Reader(doc, ("shutdown",), ("park", "park_duration", "then", "timeout"))
    park: dict[str, float] = {}
    if r.has("park"):
        p = _Reader(doc, ("shutdown", "park"), tuple(joints))
        for name, joint in joints.items():
            if not p.has(name):
                continue
            qk = "angle" if joint.kind == "revolute" else "length"
            q = p.quantity(name, qk)
            if not joint.soft_lower <= q <= joint.soft_upper:
                raise p.err(
                    name,
                    f"{_fmt(q, joint.kind)} is outside the joint's soft limits "
                    f"[{_fmt(joint.soft_lower, joint.kind)}, {_fmt(joint.soft_upper, joint.kind)}]",
                )
            park[name] = q
    duration = r.quantity("park_duration", "time", 2.0, positive=True)
    then = r.choice("then", ("torque_off", "hold"), "torque_off")
    timeout = r.quantity("timeout", "time", max(5.0, duration + 1.0), positive=True)
    if timeout <= duration:
        raise r.err("timeout", f"{timeout:g} s must exceed park_duration {duration:g} s")
    return ShutdownConfig(park, duration, then, timeout)  # type: ignore[arg-type]


def _watchdog(doc: ConfigDocument) -> WatchdogConfig:
    if "watchdog" not in doc.data:
        return WatchdogConfig()
    r = _Reader(doc, ("watchdog",), ("bus_watchdog", "port_retry"))
    bwd = r.quantity("bus_watchdog", "time", 0.1, minimum=0.0)
    if bwd > 2.54:
        raise r.err("bus_watchdog", f"{bwd:g} s exceeds the servos' maximum 2.54 s")
    if 0.0 < bwd < 0.02:
        raise r.err("bus_watchdog", f"{bwd * 1000:g} ms is below one 20 ms unit; use 0 or ≥ 20 ms")
    return WatchdogConfig(bwd, r.quantity("port_retry", "time", 0.5, positive=True))


def _api(doc: ConfigDocument) -> ApiConfig:
    if "api" not in doc.data:
        return ApiConfig()
    keys = ("socket", "host", "port", "token_env", "allow_origins", "dashboard", "zenoh")
    r = _Reader(doc, ("api",), keys)
    host = r.text("host") if r.has("host") else None
    port = r.integer("port", lo=0, hi=65535) if r.has("port") else None
    if (host is None) != (port is None):
        raise r.err(None, "give both 'host' and 'port' for TCP, or neither")
    socket = r.text("socket") if r.has("socket") else None
    origins = _origins(r) if r.has("allow_origins") else ()
    token_env = r.text("token_env", "MOTIOND_TOKEN")
    zenoh = _zenoh(doc) if r.has("zenoh") else None
    return ApiConfig(socket, host, port, token_env, origins, r.boolean("dashboard", False), zenoh)


def _zenoh(doc: ConfigDocument) -> ZenohConfig | None:
    """``api.zenoh``: the Zenoh session (docs/zenoh.md); refused where the extra is missing, and
    at an endpoint that would carry the rig in plain text beyond loopback (unless
    ``plaintext_lan: true``)."""
    keys = (
        "enabled", "listen", "connect", "command_timeout", "max_queries", "tls", "plaintext_lan"
    )  # fmt: skip
    r = _Reader(doc, ("api", "zenoh"), keys)
    if not r.boolean("enabled", True):
        return None
    missing = zenoh_missing()
    if missing is not None:
        raise r.err(None, missing)
    default = ZenohConfig()
    listen = _endpoints(r, "listen") if r.has("listen") else default.listen
    connect = _endpoints(r, "connect") if r.has("connect") else ()
    if not listen and not connect:
        raise r.err(
            "listen",
            f"the session has nowhere to listen or connect: give listen: [tcp/127.0.0.1:"
            f"{DEFAULT_PORT}] or a connect: endpoint",
        )
    timeout = r.quantity("command_timeout", "time", default.command_timeout, positive=True)
    queries = r.integer("max_queries", default.max_queries, lo=1, hi=1024)
    tls = _zenoh_tls(doc) if r.has("tls") else None
    plaintext_lan = r.boolean("plaintext_lan", False)
    breach = security_problem(listen, connect, tls is not None, plaintext_lan)
    if breach is not None:
        key, index, problem = breach
        raise doc.error((*r.path, key) if index is None else (*r.path, key, index), problem)
    if tls is not None:
        try:
            check_server_tls(tls, client_role=tls.mtls or bool(connect))
        except TLSFileError as exc:
            where = (
                " (a relative path is the config folder's)" if exc.problem == NO_SUCH_FILE else ""
            )
            raise doc.error(
                (*r.path, "tls", exc.field), f"{exc.path} {exc.problem}{where}"
            ) from None
    return ZenohConfig(listen, connect, timeout, queries, tls, plaintext_lan)


def _zenoh_tls(doc: ConfigDocument) -> ZenohTLS:
    """``api.zenoh.tls``: the CA, the rig's certificate and key (paths relative to the config's
    folder) and ``mtls`` (default true: a peer must present a certificate the CA signed)."""
    t = _Reader(doc, ("api", "zenoh", "tls"), ("ca", "cert", "key", "mtls"))
    folder = Path.cwd() if doc.file.startswith("<") else Path(doc.file).resolve().parent
    paths = {}
    for field in ("ca", "cert", "key"):
        path = Path(t.text(field)).expanduser()
        paths[field] = str(path if path.is_absolute() else folder / path)
    return ZenohTLS(paths["ca"], paths["cert"], paths["key"], t.boolean("mtls", True))


def _endpoints(r: _Reader, key: str) -> tuple[str, ...]:
    items = r.raw(key)
    if not isinstance(items, list):
        raise r.err(key, f"must be a list of endpoints like tcp/127.0.0.1:{DEFAULT_PORT}")
    for i, item in enumerate(items):
        problem = endpoint_problem(item)
        if problem is not None:
            raise r.doc.error((*r.path, key, i), problem)
    if len(set(items)) != len(items):
        raise r.err(key, "lists an endpoint twice")
    return tuple(items)


def _origins(r: _Reader) -> tuple[str, ...]:
    """``api.allow_origins``: web origins ``scheme://host[:port]`` trusted to command the rig."""
    items = r.raw("allow_origins")
    if not isinstance(items, list):
        raise r.err("allow_origins", f"must be a list of origins (got {items!r})")
    origins = []
    for i, item in enumerate(items):
        try:
            url = urllib.parse.urlsplit(item) if isinstance(item, str) else None
            _ = None if url is None else url.port  # a port out of 0–65535 raises
        except ValueError:
            url = None
        if (
            url is None
            or url.scheme not in ("http", "https")
            or not url.hostname
            or url.path not in ("", "/")
            or url.query
            or url.fragment
            or url.username is not None
        ):
            raise r.err(
                "allow_origins",
                f"item {i} must be an origin like http://dash.local:3000 (scheme, host, optional "
                f"port; no path), got {item!r}",
            )
        origins.append(item.rstrip("/"))
    return tuple(origins)


def load_rig(
    text: str,
    file: str = "<config>",
    *,
    check_sections: Callable[[RigConfig], None] | None = None,
) -> RigConfig:
    """Parse and validate a rig config.

    Args:
        text: the YAML source.
        file: the name errors are reported under.
        check_sections: validates the delegated sections (kinematics, behaviour, clips) against
            the rest, raising :class:`ConfigError`; the daemon passes the other layers' loaders.

    Raises:
        ConfigError: the first problem found, naming file, line and key.
    """
    doc = load_yaml_text(text, file)
    if doc.data is None:
        raise ConfigError(file, 0, "(top level)", "the file is empty; start from configs/luxo.yaml")
    top = _Reader(doc, (), TOP_LEVEL_KEYS)
    name = top.text("name")
    if not name.replace("-", "_").isidentifier():
        raise top.err("name", f"must be letters, digits, - or _ (got {name!r})")
    loop = _loop(doc) if "loop" in doc.data else top.err(None, "missing 'loop' (rate)")
    if isinstance(loop, ConfigError):
        raise loop
    buses = {n: _bus(doc, n) for n in top.mapping_names("buses")}
    servos = {n: _servo(doc, n, buses) for n in top.mapping_names("servos")}
    seen: dict[tuple[str, int], str] = {}
    for s in servos.values():
        other = seen.setdefault((s.bus, s.id), s.name)
        if other != s.name:
            raise doc.error(
                ("servos", s.name, "id"),
                f"ID {s.id} is already used by servo {other!r} on bus {s.bus!r}; IDs on a bus "
                "must be unique",
            )
    joints = {n: _joint(doc, n, servos) for n in top.mapping_names("joints")}
    users: dict[str, str] = {}
    for j in joints.values():
        if j.servo is None:
            continue
        other = users.setdefault(j.servo, j.name)
        if other != j.name:
            raise doc.error(
                ("joints", j.name, "servo"), f"servo {j.servo!r} already drives joint {other!r}"
            )
    for s in servos.values():
        if s.name not in users:
            raise doc.error(("servos", s.name), "drives no joint; map it in joints: or remove it")
    rig = RigConfig(
        file=file,
        name=name,
        loop=loop,
        buses=buses,
        servos=servos,
        joints=joints,
        safety=_safety(doc),
        shutdown=_shutdown(doc, joints),
        watchdog=_watchdog(doc),
        api=_api(doc),
        document=doc,
        kinematics=doc.sub(("kinematics",)) if "kinematics" in doc.data else None,
        behaviour=doc.sub(("behaviour",)) if "behaviour" in doc.data else None,
        clips=doc.sub(("clips",)) if "clips" in doc.data else None,
        feedforward=_feedforward(doc),
        payloads=_payloads(doc),
        tracking=_tracking(doc),
        calibration=_calibration(doc, file),
    )
    if check_sections is not None:
        check_sections(rig)
    return rig


def _calibration(doc: ConfigDocument, file: str) -> str | None:
    """``calibration: FILE`` (relative to the config's folder), or None (the default path)."""
    if "calibration" not in doc.data:
        return None
    value = doc.data["calibration"]
    if not isinstance(value, str) or not value.strip():
        raise doc.error(
            ("calibration",),
            f"must be the path of the rig's calibration file (got {value!r}); leave it out "
            "for the default, $XDG_STATE_HOME/motiond/<rig>.calibration.yaml",
        )
    path = Path(value).expanduser()
    if not path.is_absolute() and not file.startswith("<"):
        path = Path(file).resolve().parent / path
    return str(path)


def load_rig_file(
    path: str | Path, *, check_sections: Callable[[RigConfig], None] | None = None
) -> RigConfig:
    """Read and validate the rig config at ``path`` (see :func:`load_rig`).

    Raises:
        ConfigError: also when the file cannot be read.
    """
    p = Path(path)
    return load_rig(read_config_file(p), str(p), check_sections=check_sections)
