"""The rig's buses as one group: scatter/gather between the loop's joint order and each bus, and
one I/O thread per bus when several.

Each bus is a :class:`motiond.drivers.Bus` in joint units: the drivers own the joint ↔ servo
mapping (each joint's offset, direction and gear ratio, :class:`motiond.drivers.JointCalibration`)
and fill this group's preallocated :class:`motiond.drivers.BusState` buffers in place; the group
only scatters commands to the buses and gathers their readings into loop-order arrays.

With one bus the loop thread does the I/O itself (no hand-off cost).  With several, each bus
has a worker thread; a group read or write starts every bus at once and waits for all, so the
tick costs the slowest bus, not the sum.  A bus whose port is lost (the drivers'
:class:`~motiond.drivers.PortLost`, translated to :class:`BusLost` in one place,
:func:`_bus_lost`) is reported by name and skipped until :meth:`BusGroup.reopen` succeeds.
Every other :class:`~motiond.drivers.DriverError` keeps its type.

The torque feedforward goes out as a stiffness-compensated goal offset τ/K, K being each
joint's position-loop stiffness from the drivers (:meth:`motiond.drivers.Bus.position_stiffness`,
``inf`` — no offset — where unknown).  There is no goal-current path: on the supported servos a
goal current is no added torque (Dynamixel X's current-based position mode takes Goal Current as
the *limit* of its position controller's current, so τ_ff/Kt there would cap the joint at its
feedforward), and the loop runs every bus in position mode.

Nothing non-finite reaches a servo: every group write passes :meth:`BusGroup._finite_goals`
(the one guard of the write path, vectorised on preallocated masks; one ``isfinite`` per bus
when all is well).  A servo whose goal is NaN or ±inf — whatever produced it: a motion, the
feedforward, a conversion — is sent its last finite goal instead (its present position if it
never had one), and its joint is flagged in :attr:`BusGroup.nonfinite` for the loop to raise
the fault and cancel the motion.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any

import numpy as np
import numpy.typing as npt

from motiond import drivers
from motiond.daemon.rig_config import JointConfig, RigConfig

__all__ = ["TORQUE_LOST", "WATCHDOG_TRIPPED", "BusGroup", "BusLost"]

FloatArray = npt.NDArray[np.float64]

WATCHDOG_TRIPPED = 0x100
"""Set in the loop's hardware-error bits (above the servos' own 8 bits) when a servo's Bus
Watchdog has tripped (:attr:`motiond.drivers.Fault.WATCHDOG_TRIPPED`): it ignores goals until
cleared, so the loop treats it as a hardware error (reboot and re-arm at the present pose)."""

TORQUE_LOST = 0x200
"""Set in the loop's hardware-error bits when a servo that had torque on came back from a
silence with torque off, unasked (:attr:`motiond.drivers.Fault.TORQUE_LOST`): it reset (its
supply dipped below its logic's reset level, a loose cable) and its RAM is at its defaults.
The loop treats it as a hardware error; many at once are a brown-out (e-stop)."""


class BusLost(RuntimeError):
    """A bus's port is gone; every servo on it is unreachable until it is reopened."""


def _bus_lost(name: str, what: str, exc: drivers.PortLost) -> BusLost:
    """The one place a driver's :class:`~motiond.drivers.PortLost` becomes :class:`BusLost`
    (raised ``from`` it by the caller)."""
    return BusLost(f"bus {name}: {what}: {exc}")


@contextmanager
def _port_lost_is_bus_lost(name: str, what: str) -> Iterator[None]:
    """:func:`_bus_lost` around a block (the paths outside the tick; the tick's read and write
    catch it themselves: a context manager is two objects per call)."""
    try:
        yield
    except drivers.PortLost as exc:
        raise _bus_lost(name, what, exc) from exc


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


_ZERO = np.zeros(())
_ZERO_INT = np.zeros((), dtype=np.int64)
_ONE_INT = np.ones((), dtype=np.int64)
_HOLDING = np.ones((), dtype=np.int64)  # the highest joint status still driven (1: stale)
# numpy operands as 0-d arrays: a Python number would be converted to one at every call
_WATCHDOG_TRIPPED_BIT = drivers.Fault.WATCHDOG_TRIPPED.value
_TORQUE_LOST_BIT = drivers.Fault.TORQUE_LOST.value


class _Rows:
    """One bus's entries of a loop-order array: a view, made once per source array (the loop
    hands the same arrays every tick), where the bus's joints are contiguous in the loop's
    order; else a gathered copy (numpy fancy indexing) each time."""

    def __init__(self, idx: npt.NDArray[np.intp]) -> None:
        lo = int(idx[0]) if len(idx) else 0
        contiguous = bool(np.array_equal(idx, np.arange(lo, lo + len(idx))))
        self._span = slice(lo, lo + len(idx)) if contiguous else None
        self._idx = idx
        self._source: npt.NDArray[Any] | None = None
        self._view: npt.NDArray[Any] | None = None

    def of(self, source: npt.NDArray[Any]) -> npt.NDArray[Any]:
        """The bus's entries of ``source`` (read them; do not keep them past the tick)."""
        if self._span is None:
            return source[self._idx]
        if source is not self._source or self._view is None:
            self._source = source
            self._view = source[self._span]
        return self._view


class _Bus:
    """One bus with its buffers and its joints' positions in the loop's joint order."""

    def __init__(
        self, bus: drivers.Bus, joint_idx: Sequence[int], joints: Sequence[JointConfig]
    ) -> None:
        self.bus = bus
        n = len(joint_idx)
        self.idx = np.array(joint_idx, dtype=np.intp)
        self.state = drivers.BusState.empty(bus.ids)
        self.goal = np.zeros(n)
        self.active = np.zeros(n, dtype=np.bool_)
        self.gear = np.array([j.gear_ratio for j in joints])
        self.stiffness = np.array([bus.position_stiffness(sid) for sid in bus.ids])
        """Per joint: its position-loop stiffness K [N·m/rad or N/m] (inf: no offset)."""
        self.tmp = np.zeros(n)
        self.misses = np.zeros(n, dtype=np.int64)
        """Per servo: state reads in a row it was missing from (0: fresh in the last one)."""
        self.finite = np.zeros(n, dtype=np.bool_)
        self.health_seen = np.full(n, np.nan)
        """Per servo: the drivers' stamp of the health reading last converted [s, bus clock]."""
        self.health_at = np.full(n, np.nan)
        """Per servo: that reading's loop time [s], given once (the same reading keeps it)."""
        self.fresh = np.zeros(n, dtype=np.bool_)
        self.held = np.full(n, np.nan)
        """The last finite goal written to each servo [rad or m, joint units] (NaN: none yet)."""
        self.lost = False
        self.started = False  # its worker runs the job under way
        self.n = n
        self.slots = tuple(range(n))  # servo indices (a loop over them allocates nothing)
        self.command = _Rows(self.idx)
        self.effort = _Rows(self.idx)
        self.status = _Rows(self.idx)


class BusGroup:
    """All buses of a rig.

    Args:
        rig: the config (joint order = ``rig.actuated()``).
        buses: one opened, configured :class:`motiond.drivers.Bus` per config bus, by name;
            each bus's ``ids`` must follow the order of ``rig.joints_on(name)``.
    """

    def __init__(self, rig: RigConfig, buses: dict[str, drivers.Bus]) -> None:
        joints = rig.actuated()
        order = {j.name: i for i, j in enumerate(joints)}
        self._buses: dict[str, _Bus] = {}
        self._owner: list[tuple[_Bus, int]] = [None] * len(joints)  # type: ignore[list-item]
        for name, bus in buses.items():
            on = rig.joints_on(name)
            ids = tuple(rig.servos[j.servo].id for j in on if j.servo is not None)
            if tuple(bus.ids) != ids:
                raise ValueError(f"bus {name}: servo IDs {bus.ids} must be {ids} (joint order)")
            with _port_lost_is_bus_lost(name, "position stiffness"):
                b = _Bus(bus, [order[j.name] for j in on], on)
            self._buses[name] = b
            for k, i in enumerate(b.idx):
                self._owner[int(i)] = (b, k)
        self.names = tuple(self._buses)
        self._bus_list = tuple(self._buses.items())  # (a dict's items() view is an object)
        self._lost_read: list[str] = []
        self._lost_write: list[str] = []
        self._since = np.zeros(())  # [s] 0-d operands, refilled (see _ZERO)
        self._scalar = np.zeros(())
        self.nonfinite = np.zeros(len(joints), dtype=np.bool_)
        """Per loop joint: its goal in the last write was not finite (it was sent its last
        finite goal instead); see :meth:`_finite_goals`."""
        self.nonfinite_any = False
        """True when any entry of :attr:`nonfinite` is set."""
        self.misses = np.zeros(len(joints), dtype=np.int64)
        """Per loop joint: the state reads in a row its servo was missing from (0: fresh in
        the last read), as of :meth:`gather`."""
        self._workers = {n: _Worker(n) for n in self._buses} if len(self._buses) > 1 else {}
        self._t_read = 0.0  # loop time of the last read [s]
        self._read_jobs = {n: self._job(self._read_one, b) for n, b in self._buses.items()}
        self._write_jobs = {n: self._job(self._write_one, b) for n, b in self._buses.items()}
        self._write_bound = self._write_one  # a bound method, made once

    def offset_effort_bounds(self, n: int, max_offset: float) -> npt.NDArray[np.float64]:
        """Per loop joint (``n`` of them): the largest effort [N·m or N] whose goal offset
        stays within ``max_offset`` [rad at the shaft]: the joint offset τ/K is
        ``max_offset/gear`` there, so the bound is ``K·max_offset/gear``; inf where K is
        unknown."""
        out = np.full(n, np.inf)
        for b in self._buses.values():
            bound = b.stiffness * max_offset / b.gear
            bound[~np.isfinite(b.stiffness)] = np.inf
            out[b.idx] = bound
        return out

    def joint_indices(self, bus: str) -> npt.NDArray[np.intp]:
        """Loop indices of the joints on ``bus``."""
        return self._buses[bus].idx

    def _each(
        self,
        job: Callable[[_Bus], None],
        jobs: dict[str, Callable[[], None]] | None = None,
        lost: list[str] | None = None,
    ) -> list[str]:
        """Run ``job`` on every bus not lost (in parallel when several; ``jobs``: the same,
        prebuilt per bus); names the buses newly lost (in ``lost``, emptied first: the
        group's own list for the tick's read or write, refilled at the next one)."""
        if lost is None:
            lost = []
        elif lost:
            lost.clear()
        if self._workers:
            for n, b in self._bus_list:
                if not b.lost:
                    self._workers[n].start(jobs[n] if jobs else self._job(job, b))
                    b.started = True
            for n, b in self._bus_list:
                if not b.started:
                    continue
                b.started = False
                try:
                    self._workers[n].wait()
                except BusLost:
                    b.lost = True
                    lost.append(n)
        else:
            for n, b in self._bus_list:
                if b.lost:
                    continue
                try:
                    job(b)
                except BusLost:
                    b.lost = True
                    lost.append(n)
        return lost

    @staticmethod
    def _job(job: Callable[[_Bus], None], b: _Bus) -> Callable[[], None]:
        """``job`` on ``b``, built once (a tick hands it to the bus's worker, allocating
        nothing)."""
        return lambda: job(b)

    @staticmethod
    def _read_one(b: _Bus) -> None:
        try:
            b.bus.read_state(b.state)
        except drivers.PortLost as exc:
            raise _bus_lost(b.bus.name, "read", exc) from exc
        np.add(b.misses, _ONE_INT, out=b.misses)
        np.putmask(b.misses, b.state.fresh, _ZERO_INT)

    def read(self, t: float, slow: bool) -> list[str]:
        """Group-read every bus at loop time ``t`` [s] into its buffers, in joint units (the
        health read when the drivers' ``health_period`` is due; ``slow`` is the loop's own
        schedule, which they keep at its rate); returns the buses lost now (the group's own
        list, refilled at the next read)."""
        self._t_read = t
        del slow  # the drivers read health every health_period (1/status_rate), on their clock
        return self._each(self._read_one, self._read_jobs, self._lost_read)

    def gather(
        self, q: FloatArray, qd: FloatArray, effort: FloatArray, age: FloatArray, t: float
    ) -> None:
        """Joint position/velocity/effort and data age at loop time ``t`` [s] into loop-order
        arrays (an effort the servo does not measure reads 0).  Ages are the drivers' (time
        since each servo's reading at the end of the read) plus the time since :meth:`read`."""
        self._since.fill(t - self._t_read)
        for _, b in self._bus_list:
            st = b.state
            q[b.idx] = st.position
            qd[b.idx] = st.velocity
            np.copyto(b.tmp, st.torque)
            np.isnan(b.tmp, b.finite)
            np.putmask(b.tmp, b.finite, _ZERO)
            effort[b.idx] = b.tmp
            np.add(st.age, self._since, out=b.tmp)
            age[b.idx] = b.tmp
            self.misses[b.idx] = b.misses

    def gather_status(
        self,
        temperature: FloatArray,
        voltage: FloatArray,
        hw: npt.NDArray[np.int64],
        stamp: FloatArray,
    ) -> None:
        """Temperature [°C], voltage [V], hardware-error bits (with :data:`WATCHDOG_TRIPPED`
        and :data:`TORQUE_LOST`) and the loop time of the health read [s] (the drivers' health
        age before the end of the last :meth:`read`) into loop-order arrays."""
        scalar = self._scalar
        for _, b in self._bus_list:
            st = b.state
            temperature[b.idx] = st.temperature
            voltage[b.idx] = st.voltage
            hw[b.idx] = st.hardware_error
            scalar.fill(st.time)
            np.subtract(scalar, st.health_stamp, out=b.tmp)
            scalar.fill(self._t_read)
            np.subtract(scalar, b.tmp, out=b.tmp)
            # A reading is given its loop time once: converted again at a later read (whose
            # bus-to-loop offset differs by the reads' own timing) the same old reading would
            # move forward and pass for one taken since (the supply wait's test, loop_faults).
            np.not_equal(st.health_stamp, b.health_seen, out=b.fresh)
            np.copyto(b.health_at, b.tmp, where=b.fresh)
            np.copyto(b.health_seen, st.health_stamp, where=b.fresh)
            stamp[b.idx] = b.health_at
            faults = st.faults
            for k in b.slots:
                bits = faults[k]._value_
                if bits & _WATCHDOG_TRIPPED_BIT:
                    hw[b.idx[k]] |= WATCHDOG_TRIPPED
                if bits & _TORQUE_LOST_BIT:
                    hw[b.idx[k]] |= TORQUE_LOST

    def write(
        self, command: FloatArray, effort: FloatArray, status: npt.NDArray[np.int64]
    ) -> list[str]:
        """Joint commands [rad or m] and feedforward [N·m or N] → goal positions q + τ/K
        (a stiffness-compensated offset), one write per bus; returns the buses lost now.

        Every servo of a bus gets a goal (one Sync Write); ``status`` 0 (ok) and 1 (stale:
        holding its last command) mark the joints being driven.
        """
        if self.nonfinite_any:  # cleared once per tick only when the last one had any
            self.nonfinite.fill(False)
            self.nonfinite_any = False
        for _, b in self._bus_list:
            np.less_equal(b.status.of(status), _HOLDING, out=b.active)
            np.copyto(b.goal, b.command.of(command))
            np.divide(b.effort.of(effort), b.stiffness, out=b.tmp)  # τ/K; 0 where K is inf
            np.add(b.goal, b.tmp, out=b.goal)
        return self._each(self._write_bound, self._write_jobs, self._lost_write)

    def _write_one(self, b: _Bus) -> None:
        self._finite_goals(b)
        if not np.count_nonzero(b.active):
            return  # nothing driven on this bus (every joint rebooting, disabled, off or lost)
        try:
            b.bus.write_commands(b.goal)
        except drivers.PortLost as exc:
            raise _bus_lost(b.bus.name, "write", exc) from exc

    def _finite_goals(self, b: _Bus) -> None:
        """The guard of the write path: a non-finite goal never reaches a servo.  Such a servo
        gets its last finite goal (its present position if it never had one, not driven at
        all when that is not finite either); its joint is flagged in :attr:`nonfinite`.  Then
        the servos' finite goals are remembered.  Every goal is checked, the inactive servos'
        too (the drivers send every goal of the bus)."""
        np.isfinite(b.goal, b.finite)
        if np.count_nonzero(b.finite) != b.n:
            bad = np.flatnonzero(~b.finite)  # allocates: only on the faulty path
            fallback = np.where(np.isfinite(b.held[bad]), b.held[bad], b.state.position[bad])
            b.goal[bad] = fallback
            unknown = bad[~np.isfinite(fallback)]
            b.active[unknown] = False  # no finite goal known: the servo keeps its own
            # never driven; the packet must stay finite: its present goal is unknown, so the
            # goal that cannot move it is the one it holds — none is known; 0 is never sent
            # to a driven joint (the bus is skipped when none is driven)
            b.goal[unknown] = 0.0
            self.nonfinite[b.idx[bad]] = True
            self.nonfinite_any = True
        np.putmask(b.held, b.active, b.goal)

    def held_position(self, index: int) -> float:
        """Loop joint ``index``: the last finite goal its servo was sent [rad or m] (its
        present position if it was never sent one; NaN if neither is known)."""
        b, k = self._owner[index]
        return float(b.held[k] if np.isfinite(b.held[k]) else b.state.position[k])

    def torque(self, index: int | None, enable: bool, *, ignore_errors: bool = False) -> None:
        """Torque on (goal := present first, in the drivers) or off for loop joint ``index``
        (None: every servo of every live bus).

        Raises:
            BusLost: its port is gone (the bus is marked lost).
            motiond.drivers.DriverError: the servo did not answer or refused.
        """
        targets = (
            [(b, None) for b in self._buses.values() if not b.lost]
            if index is None
            else [self._owner[index]]
        )
        for b, k in targets:
            if b.lost:
                continue
            ids = None if k is None else [b.bus.ids[k]]
            try:
                with _port_lost_is_bus_lost(b.bus.name, "torque on" if enable else "torque off"):
                    if enable:
                        b.bus.enable_torque(ids)
                    else:
                        b.bus.disable_torque(ids)
            except BusLost:
                b.lost = True
                if not ignore_errors:
                    raise
            except drivers.DriverError:
                if not ignore_errors:
                    raise

    def reboot(self, index: int) -> None:
        """Reboot the servo of loop joint ``index`` (the drivers restore its RAM settings once
        it answers)."""
        b, k = self._owner[index]
        try:
            with _port_lost_is_bus_lost(b.bus.name, "reboot"):
                b.bus.reboot(b.bus.ids[k])
        except BusLost:
            b.lost = True
            raise

    def hold_at_present(self, index: int) -> None:
        """Write the goal of joint ``index``'s servo := its present position (before torque on)."""
        b, k = self._owner[index]
        present = float(b.state.position[k])
        if not np.isfinite(present):  # goal := present needs a present position
            raise RuntimeError(
                f"servo {b.bus.ids[k]} on bus {b.bus.name}: its present position is not finite "
                f"({present}); not armed — check the servo and its bus, then reset"
            )
        b.goal[k] = present
        b.active.fill(False)
        b.active[k] = True
        self._finite_goals(b)
        try:
            with _port_lost_is_bus_lost(b.bus.name, "write"):
                b.bus.write_commands(b.goal)
        except BusLost:
            b.lost = True
            raise

    def keep_holding(self) -> None:
        """Leave torque on after exit: disarm the Bus Watchdog so the servos keep their goal."""
        for b in self._buses.values():
            if not b.lost:
                with _port_lost_is_bus_lost(b.bus.name, "disarm the Bus Watchdog"):
                    b.bus.set_bus_watchdog(None)

    def reopen(self, bus: str, t: float, bus_watchdog: float) -> None:
        """Close, reopen and configure ``bus`` (its Bus Watchdog at ``bus_watchdog`` [s]), and
        read it.

        Raises:
            BusLost: the port is still gone.
            motiond.drivers.DriverError: a servo did not answer or refused its configuration.
        """
        b = self._buses[bus]
        b.bus.close(torque_off=False)
        with _port_lost_is_bus_lost(bus, "reopen"):
            b.bus.open()
            b.bus.configure()
            b.bus.set_bus_watchdog(bus_watchdog)
            b.bus.read_state(b.state, health=True)
        self._t_read = t
        b.lost = False

    def rearm_watchdog(self, bus: str, period: float) -> None:
        """Clear a tripped Bus Watchdog on every servo of ``bus`` and arm it again at
        ``period`` [s] (``watchdog.bus_watchdog``; no reboot: writing 0 clears the trip).

        Raises:
            BusLost: the port is gone.
            motiond.drivers.DriverError: a servo did not take the write.
        """
        with _port_lost_is_bus_lost(bus, "re-arm the Bus Watchdog"):
            self._buses[bus].bus.set_bus_watchdog(period)

    def counters(self) -> dict[str, dict[str, object]]:
        """Per bus: lost flag and cumulative failed reads per servo ID."""
        return {
            n: {
                "lost": b.lost,
                "bus_errors": {
                    str(sid): int(e) for sid, e in zip(b.bus.ids, b.state.missed_reads, strict=True)
                },
            }
            for n, b in self._buses.items()
        }

    def close(self) -> None:
        """Stop the workers and close every port (torque as the loop left it: the shutdown
        turned it off, or a rig that exits holding keeps it)."""
        for w in self._workers.values():
            w.close()
        for b in self._buses.values():
            b.bus.close(torque_off=False)
