"""A rig's configuration as typed values: buses, servos, joints, safety, shutdown, watchdog, API.

The loader in :mod:`motiond.daemon.rig_loader` builds these from YAML; the ``kinematics:``,
``behaviour:`` and ``clips:`` sections are kept as :class:`ConfigDocument` sub-documents and
handed to their own loaders (local control, global control, motion), so their errors still name
the file and line.

Joint ↔ servo mapping (all SI): a joint's ``offset``, ``direction`` and ``gear_ratio`` are its
:class:`motiond.drivers.JointCalibration` (:attr:`JointConfig.calibration`), the one convention
the drivers apply: with ``θ`` the servo's shaft angle from its model's centre,
``q = direction · (θ − offset) / gear_ratio``; for effort ``τ_joint = direction · τ_servo ·
gear_ratio`` (power is conserved through the gear); a joint's position-loop stiffness is its
servo's times ``gear_ratio²``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Literal

from motiond.controllers.config_source import ConfigDocument
from motiond.daemon.zenoh_config import ZenohConfig
from motiond.drivers import JointCalibration

__all__ = [
    "ApiConfig",
    "Backend",
    "BusConfig",
    "FeedforwardConfig",
    "JointConfig",
    "JointLimits",
    "LoopConfig",
    "PayloadConfig",
    "RigConfig",
    "SafetyConfig",
    "ServoConfig",
    "ShutdownConfig",
    "TrackingConfig",
    "WatchdogConfig",
]

Backend = Literal["dynamixel", "feetech", "sim"]


@dataclass(frozen=True)
class LoopConfig:
    """Control loop timing.

    Attributes:
        rate: control rate [Hz].
        status_rate: rate of the slow read (temperature, voltage, hardware error) [Hz].
        telemetry_rate: rate at which snapshots are published to clients [Hz] (≤ ``rate``).
        spin: the loop busy-waits this long before each deadline instead of sleeping, for a
            release within microseconds (costs ``spin × rate`` of a core) [s]; 0: plain sleep.
        priority: SCHED_FIFO priority of the loop thread (1–99; 0: normal scheduling; None:
            ``auto`` — 50 where the system allows it, else normal); needs CAP_SYS_NICE or an
            RLIMIT_RTPRIO (see docs/operations.md).
        lock_memory: lock the daemon's memory in RAM (``mlockall``) so no page fault stalls a
            tick.
    """

    rate: float
    status_rate: float = 5.0
    telemetry_rate: float = 50.0
    spin: float = 0.0005
    priority: int | None = None
    lock_memory: bool = False

    @property
    def period(self) -> float:
        """The tick period [s]."""
        return 1.0 / self.rate


@dataclass(frozen=True)
class BusConfig:
    """One serial bus (one USB adapter).

    Attributes:
        name: the bus's key in ``buses:``.
        backend: ``dynamixel``, ``feetech`` or ``sim`` (the simulator; ``--sim`` forces it).
        port: the serial device (``/dev/ttyUSB0``); ignored by the simulator.
        baud: baud rate [bit/s].
        protocol: Dynamixel protocol version (1.0 or 2.0), or 0 for Feetech SCS/STS.
        latency: the adapter's USB latency timer [s] (FTDI default 16 ms; set 1 ms).
        timeout: per-transaction reply timeout budget [s].
        family: servo family simulated by a ``sim`` bus (``dynamixel`` or ``feetech``).
        echo: the adapter returns its own TX on RX (half-duplex, TX and RX tied): the drivers
            read each echo back and check it; a ``sim`` bus simulates such an adapter.
    """

    name: str
    backend: Backend
    port: str
    baud: int
    protocol: float
    latency: float = 0.001
    timeout: float = 0.004
    family: Literal["dynamixel", "feetech"] = "dynamixel"
    echo: bool = False


@dataclass(frozen=True)
class ServoConfig:
    """One servo on a bus.

    Attributes:
        name: the servo's key in ``servos:``.
        bus: the bus it is wired to.
        id: its bus ID (0–252 Dynamixel, 0–253 Feetech).
        model: the model name as the drivers know it (``XL330-M288``, ``STS3215``).
    """

    name: str
    bus: str
    id: int
    model: str


@dataclass(frozen=True)
class JointLimits:
    """Hard limits of a joint (in joint space).

    Attributes:
        lower: lowest position [rad or m].
        upper: highest position [rad or m].
        velocity: largest speed [rad/s or m/s].
        acceleration: largest acceleration [rad/s² or m/s²].
        torque: largest effort the loop may command [N·m or N].
    """

    lower: float
    upper: float
    velocity: float
    acceleration: float
    torque: float


@dataclass(frozen=True)
class JointConfig:
    """A joint driven by a servo (or a virtual one, ``servo`` None).

    Attributes:
        name: the joint's key in ``joints:`` (and in ``kinematics:``).
        servo: the servo driving it, or None for a virtual joint (no actuator).
        offset: servo shaft angle at joint zero [rad], from the model's centre position.
        direction: +1 or −1.
        gear_ratio: servo turns per joint turn (> 0).
        limits: hard limits.
        margin: soft-limit margin inside the hard limits [rad or m].
        kind: ``revolute`` or ``prismatic``.
        home: the joint's rest position [rad or m] (inside the soft limits).
        stiffness: calibrated position-loop stiffness at the joint [N·m/rad or N/m] (the
            torque that deflects the joint by one radian under the servo's position loop), or
            None → derived by the drivers from the servo model and its P gain.
        homing_offset: the raw Homing Offset the rig's calibration file records motiond wrote
            to the servo (``motiond calibrate --write-servo``), or None (see
            :mod:`motiond.daemon.rig_calibration`).
    """

    name: str
    servo: str | None
    offset: float
    direction: int
    gear_ratio: float
    limits: JointLimits
    margin: float
    kind: Literal["revolute", "prismatic"] = "revolute"
    home: float = 0.0
    stiffness: float | None = None
    homing_offset: int | None = None

    @property
    def soft_lower(self) -> float:
        """The lowest commandable position [rad or m]."""
        return self.limits.lower + self.margin

    @property
    def soft_upper(self) -> float:
        """The highest commandable position [rad or m]."""
        return self.limits.upper - self.margin

    @property
    def calibration(self) -> JointCalibration:
        """Its shaft ↔ joint mapping as the drivers apply it (offset, direction, gear ratio)."""
        return JointCalibration(self.offset, self.direction, self.gear_ratio)

    def joint_from_servo(self, theta: float) -> float:
        """Joint position [rad or m] for servo angle ``theta`` [rad]."""
        return self.calibration.joint_from_servo(theta)

    def servo_from_joint(self, q: float) -> float:
        """Servo angle [rad] for joint position ``q`` [rad or m]."""
        return self.calibration.servo_from_joint(q)


@dataclass(frozen=True)
class SafetyConfig:
    """Derating and shutdown thresholds, fault budgets.

    Attributes:
        temperature_derate: above this the joint's torque limit shrinks linearly [°C].
        temperature_shutdown: at or above this the joint is disabled (torque off) [°C].
        voltage_low_derate: below this torque limits shrink linearly [V].
        voltage_low_shutdown: at or below this the rig stops (park is skipped) [V].
        voltage_high_shutdown: at or above this the rig stops [V].
        derate_floor: the smallest derating factor before shutdown (0–1).
        stale_after: data older than this holds the joint at its last goal [s].
        reboot_attempts: reboots tried per joint within ``reboot_window`` before disabling it.
        reboot_window: the window of the reboot budget [s].
        reboot_settle: time a rebooted servo gets before it is checked and re-armed [s].
    """

    temperature_derate: float = 60.0
    temperature_shutdown: float = 70.0
    voltage_low_derate: float = 4.5
    voltage_low_shutdown: float = 4.0
    voltage_high_shutdown: float = 6.0
    derate_floor: float = 0.3
    stale_after: float = 0.05
    reboot_attempts: int = 2
    reboot_window: float = 10.0
    reboot_settle: float = 0.1


@dataclass(frozen=True)
class ShutdownConfig:
    """What every exit path does.

    Attributes:
        park: the park pose per joint [rad or m] (joints not named stay where they are).
        park_duration: time to reach the park pose [s].
        then: ``torque_off`` (relax) or ``hold`` (stay stiff at the park pose).
        timeout: the bound on the whole shutdown [s]; past it torque goes off regardless.
    """

    park: Mapping[str, float] = field(default_factory=dict)
    park_duration: float = 2.0
    then: Literal["torque_off", "hold"] = "torque_off"
    timeout: float = 5.0


@dataclass(frozen=True)
class WatchdogConfig:
    """Watchdogs outside the process.

    Attributes:
        bus_watchdog: the servos' own Bus Watchdog [s] (Dynamixel X, 20 ms units; 0 = off):
            if the daemon dies (SIGKILL) the servos stop after this long without a packet.
        port_retry: interval between attempts to reopen a lost port [s].
    """

    bus_watchdog: float = 0.1
    port_retry: float = 0.5


@dataclass(frozen=True)
class FeedforwardConfig:
    """How the inverse-dynamics feedforward reaches the servos.

    Off unless the config enables it: on position-mode servos τ_ff goes out as goal offsets
    τ/K, and a rig should only get them once its K (derived or ``stiffness:``) is trusted.

    Attributes:
        enabled: send τ_ff to the servos (False: it is still computed, but the servos'
            position loops carry every load).
        max_offset: the largest goal offset τ_servo/K a servo without current control gets,
            at its shaft [rad]; the joint's effort is clipped to ``±K·gear_ratio·max_offset``
            before it is sent (and reported), so a wrong model or a wrong K cannot push a goal
            far from the reference.
        ramp: a joint's feedforward fades in over this long after it is armed (torque-on,
            re-arm after a reboot or a lost port), so the goal never leaps [s].
    """

    enabled: bool = False
    max_offset: float = math.radians(10.0)
    ramp: float = 0.5


@dataclass(frozen=True)
class PayloadConfig:
    """A body rigidly held at a frame of the kinematic model (``payload:``; see
    :mod:`motiond.daemon.payload`).

    Attributes:
        frame: the ``kinematics:`` frame (a joint's link frame or an extra frame) it is fixed to.
        mass: [kg] (≥ 0).
        com: its centre of mass in the frame's coordinates [m].
        tensor: its inertia tensor about the centre of mass, in the frame's axes [kg·m²]
            (all zero: a point mass).
        path: the config key path of its entry (for messages).
    """

    frame: str
    mass: float
    com: tuple[float, float, float] = (0.0, 0.0, 0.0)
    tensor: tuple[
        tuple[float, float, float], tuple[float, float, float], tuple[float, float, float]
    ] = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    path: tuple[str | int, ...] = field(default=("payload",), compare=False)


@dataclass(frozen=True)
class TrackingConfig:
    """Bounds of Cartesian tracking (a Pose without duration, ``ik.track``).

    Attributes:
        max_speed: speed bound of the tracked frame's commanded point [m/s].
        max_acceleration: its acceleration bound [m/s²].
        max_angular_speed: angular speed bound of its commanded orientation [rad/s].
        max_angular_acceleration: angular acceleration bound [rad/s²].
        tolerance: the target counts as reached within this distance [m] (once settled).
        angular_tolerance: … and within this angle [rad], when an orientation is asked for.
    """

    max_speed: float = 0.2
    max_acceleration: float = 1.0
    max_angular_speed: float = 2.0
    max_angular_acceleration: float = 10.0
    tolerance: float = 0.001
    angular_tolerance: float = math.radians(1.0)


@dataclass(frozen=True)
class ApiConfig:
    """Where the API listens (the API server reads it).

    Attributes:
        socket: Unix socket path (mode 0660); None: ``$XDG_RUNTIME_DIR/motiond/<rig>.sock``, else
            ``/run/motiond/<rig>.sock``.
        host: optional TCP host (``127.0.0.1``; any other address needs a token).
        port: TCP port, with ``host``.
        token_env: environment variable holding the bearer token for non-loopback binds.
        allow_origins: web origins (``http://dash.local:3000``) whose pages may command the rig
            and open streams, beyond the daemon's own pages.
        dashboard: serve the browser dashboard on TCP and print its URL (as ``--dashboard``):
            ``host``/``port`` if given, else 127.0.0.1 on a free port; a token of this run
            unless ``token_env`` holds one.
        zenoh: the Zenoh session (``api.zenoh``: :mod:`motiond.daemon.zenoh_config`), or None
            (off, the default).
    """

    socket: str | None = None
    host: str | None = None
    port: int | None = None
    token_env: str = "MOTIOND_TOKEN"
    allow_origins: tuple[str, ...] = ()
    dashboard: bool = False
    zenoh: ZenohConfig | None = None


@dataclass(frozen=True)
class RigConfig:
    """A whole rig config, validated.

    Attributes:
        file: where it came from.
        name: the rig's name.
        loop: loop timing.
        buses: buses by name (order of the file).
        servos: servos by name.
        joints: joints by name (actuated and virtual), in file order.
        safety: thresholds and budgets.
        shutdown: exit behaviour.
        watchdog: watchdogs.
        api: where the API listens.
        document: the whole parsed file (positions for later messages).
        kinematics: the ``kinematics:`` section for the local-control loader (None if absent).
        behaviour: the ``behaviour:`` section for the global-control loader (None if absent).
        clips: the ``clips:`` section for the motion loader (None if absent).
        feedforward: how τ_ff is applied.
        payloads: bodies held at frames of the kinematic model (``payload:``); the daemon's
            model (feedforward, IK, the ``--sim`` physics) includes them.
        tracking: bounds of Cartesian tracking.
        calibration: the calibration file the config names (``calibration: FILE``, resolved
            against the config's folder), or None: the rig's default path
            (:func:`motiond.daemon.calibration_file.default_calibration_path`).
    """

    file: str
    name: str
    loop: LoopConfig
    buses: Mapping[str, BusConfig]
    servos: Mapping[str, ServoConfig]
    joints: Mapping[str, JointConfig]
    safety: SafetyConfig
    shutdown: ShutdownConfig
    watchdog: WatchdogConfig
    api: ApiConfig
    document: ConfigDocument = field(repr=False, compare=False)
    kinematics: ConfigDocument | None = field(default=None, repr=False, compare=False)
    behaviour: ConfigDocument | None = field(default=None, repr=False, compare=False)
    clips: ConfigDocument | None = field(default=None, repr=False, compare=False)
    feedforward: FeedforwardConfig = field(default_factory=FeedforwardConfig)
    payloads: tuple[PayloadConfig, ...] = ()
    tracking: TrackingConfig = field(default_factory=TrackingConfig)
    calibration: str | None = None

    def actuated(self) -> tuple[JointConfig, ...]:
        """The joints driven by a servo, in file order."""
        return tuple(j for j in self.joints.values() if j.servo is not None)

    def joints_on(self, bus: str) -> tuple[JointConfig, ...]:
        """The actuated joints whose servo is on ``bus``."""
        return tuple(
            j for j in self.actuated() if j.servo is not None and self.servos[j.servo].bus == bus
        )

    def with_sim(self) -> RigConfig:
        """This rig with every bus switched to the simulator (``--sim``), keeping its family."""
        buses = {
            name: BusConfig(
                b.name,
                "sim",
                b.port,
                b.baud,
                b.protocol,
                b.latency,
                b.timeout,
                b.family,
                b.echo,
            )
            for name, b in self.buses.items()
        }
        return RigConfig(
            self.file,
            self.name,
            self.loop,
            buses,
            self.servos,
            self.joints,
            self.safety,
            self.shutdown,
            self.watchdog,
            self.api,
            self.document,
            self.kinematics,
            self.behaviour,
            self.clips,
            self.feedforward,
            self.payloads,
            self.tracking,
            self.calibration,
        )
