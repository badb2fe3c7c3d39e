"""What the dashboard draws from the rig's files rather than from the loop: the rig's URDF (as
``motiond urdf`` writes it), its behaviour machines' states and transitions (to lay out as
diagrams), and a clip's sampled joint trajectory (as ``motiond export`` samples it, the virtual
joints included — Luxo's base translations).

Nothing here touches the loop or the servos: a :class:`RigViews` is built once from the loaded
config and behaviour (``runner.run`` hands it to the service) and the API reads it from its own
threads. The URDF is built on first use and kept.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass

import numpy as np

from motiond.controllers.local import load_kinematics
from motiond.controllers.local.urdf_out import urdf_text
from motiond.controllers.motion.clip import KeyframeClip
from motiond.controllers.motion.trajectory_io import JointTrajectory, TrajectoryClip
from motiond.daemon.behaviour import RigBehaviour
from motiond.daemon.rig_config import RigConfig, SafetyConfig
from motiond.daemon.urdf_file import urdf_path_of, urdf_text_of
from motiond.daemon.urdf_meshes import MeshFile, serve_meshes

__all__ = [
    "DEFAULT_CLIP_STEP",
    "MAX_RATE_HZ",
    "MAX_TRAJECTORY_SAMPLES",
    "MIN_RATE_HZ",
    "TRAJECTORIES_KEPT",
    "MachineView",
    "RigViews",
    "TrajectoryTooLong",
    "TransitionView",
    "clip_joint_trajectory",
]

DEFAULT_CLIP_STEP = 0.01
"""Sampling of a keyframe clip that has no samples of its own [s] (as ``motiond export``)."""
MIN_RATE_HZ = 1.0
"""Slowest sampling rate a client may ask a clip's trajectory at [Hz]."""
MAX_RATE_HZ = 1000.0
"""Fastest sampling rate a client may ask a clip's trajectory at [Hz]."""
MAX_TRAJECTORY_SAMPLES = 20_000
"""Most samples one trajectory answer holds (a 200 s clip at 100 Hz): the answer stays a few
MB at most, however long the clip."""


TRAJECTORIES_KEPT = 32
"""Sampled trajectories a :class:`RigViews` keeps (the oldest is dropped first)."""


class TrajectoryTooLong(ValueError):
    """The clip sampled at the asked rate would exceed :data:`MAX_TRAJECTORY_SAMPLES`.

    Attributes:
        samples: how many samples it would take.
        max_rate_hz: the fastest rate that fits [Hz].
    """

    def __init__(self, clip: str, duration: float, samples: int) -> None:
        self.samples = samples
        self.max_rate_hz = max(0.0, (MAX_TRAJECTORY_SAMPLES - 1) / duration) if duration else 0.0
        super().__init__(
            f"clip {clip!r} ({duration:g} s) would take {samples} samples, more than the "
            f"{MAX_TRAJECTORY_SAMPLES} an answer holds: ask at most "
            f"{math.floor(self.max_rate_hz * 1000) / 1000:g} Hz"
        )


@dataclass(frozen=True)
class TransitionView:
    """One transition of a machine, as the diagram draws it.

    Attributes:
        source, target: states (leaves: ``On.Dim`` inside a composite state).
        label: the transition as written (``Idle -> Nodding on nod: ...``), which is also the
            ``label`` of the transition log's entries when it fires.
        event: what it synchronises on (a client event, ``finished(nod)``...), or None.
        where: its ``file:line`` in the rig config.
    """

    source: str
    target: str
    label: str
    event: str | None
    where: str


@dataclass(frozen=True)
class MachineView:
    """One machine of the behaviour network: its states and transitions.

    Attributes:
        name: the machine's name (a key of ``status.esm.states``).
        initial: the state it starts in.
        states: its states in declaration order (leaves of composite states).
        final: its final states.
        transitions: every transition, each once (a transition leaving a composite state
            once per leaf inside it, as the loop fires it).
    """

    name: str
    initial: str
    states: tuple[str, ...]
    final: tuple[str, ...]
    transitions: tuple[TransitionView, ...]


def clip_joint_trajectory(
    clip: KeyframeClip, step: float | None = None
) -> tuple[JointTrajectory, float]:
    """A clip's joint trajectory as ``motiond export`` samples it.

    Args:
        clip: a keyframe clip (a planned
            Cartesian clip is a :class:`TrajectoryClip`: every column of its trajectory, virtual
            joints included).
        step: sampling step [s]; None: a planned clip's own samples, every
            :data:`DEFAULT_CLIP_STEP` for a keyframe clip.

    Returns:
        (the trajectory, the clip's duration [s]).
    """
    if isinstance(clip, TrajectoryClip):
        trajectory = clip.trajectory if step is None else clip.trajectory.resampled(step)
        return trajectory, float(clip.duration)
    duration = float(clip.duration)
    dt = DEFAULT_CLIP_STEP if step is None else step
    t = np.linspace(0.0, duration, max(2, int(np.ceil(duration / dt - 1e-9)) + 1))
    return JointTrajectory(tuple(clip.joint_names), t, clip.sample_grid(t)[0]), duration


class RigViews:
    """The dashboard's read-only views of one loaded rig.

    Args:
        rig: the validated config.
        behaviour: its loaded behaviour (clips, network, model).
    """

    def __init__(self, rig: RigConfig, behaviour: RigBehaviour) -> None:
        self._rig = rig
        self._behaviour = behaviour
        self._lock = threading.Lock()
        self._urdf: str | None = None
        self._meshes: dict[str, MeshFile] = {}
        self.skipped_meshes: tuple[tuple[str, str], ...] = ()
        self._machines = _machines(behaviour)
        self._trajectories: dict[tuple[str, float | None], tuple[JointTrajectory, float]] = {}

    @property
    def clips(self) -> tuple[str, ...]:
        """The rig's clip names."""
        return tuple(self._behaviour.clips)

    def urdf(self) -> str | None:
        """The rig's URDF, exactly as ``motiond urdf CONFIG`` writes it — or, for a rig whose
        kinematics come from a URDF file that draws its links with meshes, that file with its
        meshes renamed to where :meth:`mesh` serves them (:mod:`motiond.daemon.urdf_meshes`);
        None without a ``kinematics:`` section.

        Raises:
            ValueError: the kinematics (or its URDF file) no longer loads — it did when the
                daemon started, so the file changed on disk since.
        """
        kinematics = self._rig.kinematics
        if kinematics is None:
            return None
        with self._lock:
            if self._urdf is None:
                text = urdf_text_of(kinematics, self._rig.file)
                model = load_kinematics(kinematics, name=self._rig.name, urdf_text=text)
                path = urdf_path_of(kinematics, self._rig.file)
                served = serve_meshes(text, path) if text is not None and path else None
                if served is not None and served.meshes:
                    self._urdf, self._meshes = served.text, served.meshes
                    self.skipped_meshes = served.skipped
                else:
                    self._urdf = urdf_text(model)
            return self._urdf

    def mesh(self, name: str) -> MeshFile | None:
        """The mesh served as ``name`` (``<n>/<file name>``), or None (after :meth:`urdf`)."""
        self.urdf()
        return self._meshes.get(name)

    def machines(self) -> tuple[MachineView, ...]:
        """The behaviour network's machines (empty without ``behaviour:``)."""
        return self._machines

    def safety(self) -> SafetyConfig:
        """The rig's derating and shutdown thresholds (``safety:``)."""
        return self._rig.safety

    def servo_joints(self) -> tuple[str, ...]:
        """The joints a servo drives (the others of a trajectory are virtual)."""
        return tuple(j.name for j in self._rig.actuated())

    def clip_trajectory(
        self, name: str, rate_hz: float | None = None
    ) -> tuple[JointTrajectory, float]:
        """Clip ``name`` sampled at ``rate_hz`` (None: as ``motiond export`` samples it).

        Returns:
            (the trajectory, the clip's duration [s]).

        Raises:
            KeyError: no clip of that name.
            ValueError: ``rate_hz`` outside [:data:`MIN_RATE_HZ`, :data:`MAX_RATE_HZ`].
            TrajectoryTooLong: more than :data:`MAX_TRAJECTORY_SAMPLES` samples.
        """
        clip = self._behaviour.clips[name]
        if rate_hz is not None and not (
            math.isfinite(rate_hz) and MIN_RATE_HZ <= rate_hz <= MAX_RATE_HZ
        ):
            raise ValueError(
                f"rate must be within [{MIN_RATE_HZ:g}, {MAX_RATE_HZ:g}] Hz (got {rate_hz!r})"
            )
        step = None if rate_hz is None else 1.0 / rate_hz
        duration = float(clip.duration)
        if step is None:
            if not isinstance(clip, TrajectoryClip):
                samples = max(2, math.ceil(duration / DEFAULT_CLIP_STEP - 1e-9) + 1)
            else:
                samples = int(clip.trajectory.times.size)
        else:
            samples = max(2, math.ceil(duration / step - 1e-9) + 1)
        if samples > MAX_TRAJECTORY_SAMPLES:
            raise TrajectoryTooLong(name, duration, samples)
        key = (name, rate_hz)
        with self._lock:
            kept = self._trajectories.get(key)
        if kept is None:
            # Sampled once per (clip, rate): every dashboard open asks the same, and the work
            # shares the interpreter with the control loop.
            kept = clip_joint_trajectory(clip, step)
            with self._lock:
                self._trajectories[key] = kept
                while len(self._trajectories) > TRAJECTORIES_KEPT:
                    self._trajectories.pop(next(iter(self._trajectories)))
        return kept


def _machines(behaviour: RigBehaviour) -> tuple[MachineView, ...]:
    network = behaviour.network
    if network is None:
        return ()
    out = []
    for m in network.machines:
        seen: set[tuple[str, str, str]] = set()
        transitions = []
        for t in network.transitions:
            if t.machine != m.index or (t.source, t.target, t.text) in seen:
                continue
            seen.add((t.source, t.target, t.text))
            transitions.append(TransitionView(t.source, t.target, t.text, t.event, str(t.span)))
        out.append(
            MachineView(
                name=m.name,
                initial=m.initial,
                states=tuple(m.states),
                final=tuple(s for s in m.states if s in m.final),
                transitions=tuple(transitions),
            )
        )
    return tuple(out)
