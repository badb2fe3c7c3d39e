"""The rig's buses as one group: joint ↔ servo mapping, and one I/O thread per bus when several.

With one bus the loop thread does the I/O itself (no hand-off cost).  With several, each bus
has a worker thread; a group read or write starts every bus at once and waits for all, so the
tick costs the slowest bus, not the sum.  A bus whose port is lost is reported by name and
skipped until :meth:`BusGroup.reopen` succeeds.

Nothing non-finite reaches a servo: every group write passes :meth:`BusGroup._finite_goals`
(the one guard of the write path, vectorised on preallocated masks; one ``isfinite`` per bus
when all is well).  A servo whose goal angle or goal current is NaN or ±inf — whatever produced
it: a motion, the feedforward, a conversion — is sent its last finite goal instead (its present
angle if it never had one) with no goal current, and its joint is flagged in
:attr:`BusGroup.nonfinite` for the loop to raise the fault and cancel the motion.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence

import numpy as np
import numpy.typing as npt

from motiond.daemon.hardware import BusLost, BusReading, ServoBus
from motiond.daemon.rig_config import JointConfig, RigConfig

__all__ = ["BusGroup"]

FloatArray = npt.NDArray[np.float64]


class _Worker:
    """A thread that runs one job at a time for one bus."""

    def __init__(self, name: str) -> None:
        self._job: Callable[[], None] | None = None
        self._error: BaseException | None = None
        self._go = threading.Event()
        self._done = threading.Event()
        self._stop = False
        self._thread = threading.Thread(target=self._run, name=f"bus-{name}", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while True:
            self._go.wait()
            self._go.clear()
            if self._stop:
                return
            job = self._job
            try:
                if job is not None:
                    job()
            except BaseException as exc:  # handed to the loop thread in wait()
                self._error = exc
            self._done.set()

    def start(self, job: Callable[[], None]) -> None:
        self._job = job
        self._error = None
        self._done.clear()
        self._go.set()

    def wait(self) -> None:
        self._done.wait()
        if self._error is not None:
            raise self._error

    def close(self) -> None:
        self._stop = True
        self._go.set()
        self._thread.join(timeout=1.0)


class _Bus:
    """One bus with its buffers and its joints' positions in the loop's joint order."""

    def __init__(self, bus: ServoBus, joint_idx: Sequence[int], joints: Sequence[JointConfig]):
        self.bus = bus
        n = len(joint_idx)
        self.idx = np.array(joint_idx, dtype=np.intp)
        self.reading = BusReading(n)
        self.goal = np.zeros(n)
        self.current = np.zeros(n)
        self.active = np.zeros(n, dtype=np.bool_)
        self.direction = np.array([float(j.direction) for j in joints])
        self.gear = np.array([j.gear_ratio for j in joints])
        self.offset = np.array([j.offset for j in joints])
        self.has_current = np.array(bus.current_control, dtype=np.bool_)
        self.stiffness = np.array(bus.stiffness, dtype=np.float64)
        kt = np.array(bus.torque_constant, dtype=np.float64)
        self.inv_kt = np.divide(1.0, kt, out=np.zeros(n), where=kt > 0)
        self.tmp = np.zeros(n)
        self.finite = np.zeros(n, dtype=np.bool_)
        self.finite_current = np.zeros(n, dtype=np.bool_)
        self.held = np.full(n, np.nan)
        """The last finite goal written to each servo [rad at the shaft] (NaN: none yet)."""
        self.lost = False
        self.use_current = bool(np.any(self.has_current))


class BusGroup:
    """All buses of a rig.

    Args:
        rig: the config (joint order = ``rig.actuated()``).
        buses: one opened, armed :class:`ServoBus` per config bus, by name; each bus's
            :attr:`ServoBus.ids` must follow the order of ``rig.joints_on(name)``.
    """

    def __init__(self, rig: RigConfig, buses: dict[str, ServoBus]) -> None:
        joints = rig.actuated()
        order = {j.name: i for i, j in enumerate(joints)}
        self._buses: dict[str, _Bus] = {}
        self._owner: list[tuple[_Bus, int]] = [None] * len(joints)  # type: ignore[list-item]
        for name, bus in buses.items():
            on = rig.joints_on(name)
            ids = tuple(rig.servos[j.servo].id for j in on if j.servo is not None)
            if tuple(bus.ids) != ids:
                raise ValueError(f"bus {name}: servo IDs {bus.ids} must be {ids} (joint order)")
            b = _Bus(bus, [order[j.name] for j in on], on)
            self._buses[name] = b
            for k, i in enumerate(b.idx):
                self._owner[int(i)] = (b, k)
        self.names = tuple(self._buses)
        self.nonfinite = np.zeros(len(joints), dtype=np.bool_)
        """Per loop joint: its goal or goal current in the last write was not finite (it was
        sent its last finite goal instead); see :meth:`_finite_goals`."""
        self.nonfinite_any = False
        """True when any entry of :attr:`nonfinite` is set."""
        self._workers = {n: _Worker(n) for n in self._buses} if len(self._buses) > 1 else {}

    def offset_effort_bounds(self, n: int, max_offset: float) -> npt.NDArray[np.float64]:
        """Per loop joint (``n`` of them): the largest effort [N·m or N] whose goal offset
        τ_servo/K stays within ``max_offset`` [rad at the shaft], i.e. ``K·gear·max_offset``
        (τ_servo = τ/gear); inf where the servo takes a goal current or its K is unknown."""
        out = np.full(n, np.inf)
        for b in self._buses.values():
            bound = b.stiffness * b.gear * max_offset
            bound[b.has_current | ~np.isfinite(b.stiffness)] = np.inf
            out[b.idx] = bound
        return out

    def joint_indices(self, bus: str) -> npt.NDArray[np.intp]:
        """Loop indices of the joints on ``bus``."""
        return self._buses[bus].idx

    def _each(self, job: Callable[[_Bus], None]) -> list[str]:
        """Run ``job`` on every bus not lost (in parallel when several); names newly lost."""
        lost: list[str] = []
        live = [(n, b) for n, b in self._buses.items() if not b.lost]
        if self._workers:
            for n, b in live:
                self._workers[n].start(lambda b=b: job(b))  # type: ignore[misc]
            for n, b in live:
                try:
                    self._workers[n].wait()
                except BusLost:
                    b.lost = True
                    lost.append(n)
        else:
            for n, b in live:
                try:
                    job(b)
                except BusLost:
                    b.lost = True
                    lost.append(n)
        return lost

    def read(self, t: float, slow: bool) -> list[str]:
        """Group-read every bus (stamped ``t`` [s]); returns the buses lost now."""
        return self._each(lambda b: b.bus.read(b.reading, t, slow))

    def gather(
        self, q: FloatArray, qd: FloatArray, effort: FloatArray, age: FloatArray, t: float
    ) -> None:
        """Servo-space position/velocity/effort and data age [s] into loop-order arrays."""
        for b in self._buses.values():
            r = b.reading
            q[b.idx] = r.position
            qd[b.idx] = r.velocity
            effort[b.idx] = r.effort
            np.subtract(t, r.stamp, out=b.tmp)
            age[b.idx] = b.tmp

    def gather_status(
        self,
        temperature: FloatArray,
        voltage: FloatArray,
        hw: npt.NDArray[np.int64],
        stamp: FloatArray,
    ) -> None:
        """Temperature [°C], voltage [V], hardware-error bits and the time of the health read
        [s] into loop-order arrays."""
        for b in self._buses.values():
            r = b.reading
            temperature[b.idx] = r.temperature
            voltage[b.idx] = r.voltage
            hw[b.idx] = r.hardware_error
            stamp[b.idx] = r.status_stamp

    def write(
        self, command: FloatArray, effort: FloatArray, status: npt.NDArray[np.int64]
    ) -> list[str]:
        """Joint commands [rad or m] and feedforward [N·m or N] → servo goals; write every bus.

        Servos with current control get the feedforward as a goal current (τ/Kt); the others as a
        stiffness-compensated position offset (τ/K).  Only joints with status 0 (ok) or 1
        (stale: holding its last command) are written.
        """

        def job(b: _Bus) -> None:
            np.less_equal(status[b.idx], 1, out=b.active)
            # θ = dir·q·gear + offset; τ_servo = dir·τ/gear
            np.multiply(command[b.idx], b.direction, out=b.goal)
            b.goal *= b.gear
            b.goal += b.offset
            np.multiply(effort[b.idx], b.direction, out=b.tmp)
            b.tmp /= b.gear
            if b.use_current:
                np.multiply(b.tmp, b.inv_kt, out=b.current)
            # Offset τ/K for servos without current control.
            np.divide(b.tmp, b.stiffness, out=b.tmp, where=~b.has_current)
            np.copyto(b.tmp, 0.0, where=b.has_current)
            b.goal += b.tmp
            self._finite_goals(b)
            b.bus.write(b.goal, b.current if b.use_current else None, b.active)

        if self.nonfinite_any:  # cleared once per tick only when the last one had any
            self.nonfinite.fill(False)
            self.nonfinite_any = False
        return self._each(job)

    def _finite_goals(self, b: _Bus) -> None:
        """The guard of the write path: a non-finite goal angle or current never reaches a
        servo.  Such a servo gets its last finite goal (its present angle if it never had one,
        not written at all when that is not finite either) and no goal current; its joint is
        flagged in :attr:`nonfinite`.  Then the servos' finite goals are remembered.  Every
        goal is checked, the inactive servos' too (the drivers send every goal of the bus)."""
        np.isfinite(b.goal, out=b.finite)
        if b.use_current:
            np.isfinite(b.current, out=b.finite_current)
            b.finite &= b.finite_current
        if not b.finite.all():
            bad = np.flatnonzero(~b.finite)  # allocates: only on the faulty path
            fallback = np.where(np.isfinite(b.held[bad]), b.held[bad], b.reading.position[bad])
            b.goal[bad] = fallback
            b.current[bad] = 0.0
            unknown = bad[~np.isfinite(fallback)]
            b.active[unknown] = False  # no finite goal known: the servo keeps its own
            b.goal[unknown] = 0.0  # never sent (inactive); keeps the packet finite
            self.nonfinite[b.idx[bad]] = True
            self.nonfinite_any = True
            np.copyto(b.held, b.goal, where=b.active)
            return
        np.copyto(b.held, b.goal, where=b.active)

    def held_position(self, index: int) -> float:
        """Loop joint ``index``: the last finite goal its servo was sent, as a joint position
        [rad or m] (its present position if it was never sent one; NaN if neither is known)."""
        b, k = self._owner[index]
        theta = b.held[k] if np.isfinite(b.held[k]) else b.reading.position[k]
        return float(b.direction[k] * (theta - b.offset[k]) / b.gear[k])

    def torque(self, index: int | None, enable: bool, *, ignore_errors: bool = False) -> None:
        """Torque on/off for loop joint ``index`` (None: every servo of every live bus)."""
        targets = (
            [(b, None) for b in self._buses.values() if not b.lost]
            if index is None
            else [self._owner[index]]
        )
        for b, k in targets:
            if b.lost:
                continue
            try:
                b.bus.torque(k, enable)
            except BusLost:
                b.lost = True
                if not ignore_errors:
                    raise
            except RuntimeError:
                if not ignore_errors:
                    raise

    def reboot(self, index: int) -> None:
        """Reboot the servo of loop joint ``index``."""
        b, k = self._owner[index]
        try:
            b.bus.reboot(k)
        except BusLost:
            b.lost = True
            raise

    def hold_at_present(self, index: int) -> None:
        """Write the goal of joint ``index``'s servo := its present angle (before torque on)."""
        b, k = self._owner[index]
        present = float(b.reading.position[k])
        if not np.isfinite(present):  # goal := present needs a present angle
            raise RuntimeError(
                f"servo {b.bus.ids[k]} on bus {b.bus.name}: its present position is not finite "
                f"({present}); not armed — check the servo and its bus, then reset"
            )
        b.goal[k] = present
        b.current.fill(0.0)
        b.active.fill(False)
        b.active[k] = True
        self._finite_goals(b)
        try:
            b.bus.write(b.goal, b.current if b.use_current else None, b.active)
        except BusLost:
            b.lost = True
            raise

    def keep_holding(self) -> None:
        """Leave torque on after exit: disarm the Bus Watchdog so the servos keep their goal."""
        for b in self._buses.values():
            if not b.lost:
                b.bus.configure(0.0)

    def reopen(self, bus: str, t: float, bus_watchdog: float) -> None:
        """Close, reopen, verify and configure ``bus``, and read it. Raises on failure."""
        b = self._buses[bus]
        b.bus.close()
        b.bus.open()
        b.bus.verify()
        b.bus.configure(bus_watchdog)
        b.bus.read(b.reading, t, True)
        b.lost = False

    def counters(self) -> dict[str, dict[str, object]]:
        """Per bus: lost flag and cumulative failed reads per servo ID."""
        return {
            n: {
                "lost": b.lost,
                "bus_errors": {
                    str(sid): int(e) for sid, e in zip(b.bus.ids, b.reading.bus_errors, strict=True)
                },
            }
            for n, b in self._buses.items()
        }

    def close(self) -> None:
        """Stop the workers and close every port."""
        for w in self._workers.values():
            w.close()
        for b in self._buses.values():
            b.bus.close()
