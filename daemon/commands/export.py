"""``motiond export``: a clip's joint trajectory (JOINT.OUT) and every link's pose along it
(FRAME → MOTION.OUT) as files other tools read (thesis ch. 4; formats in
:mod:`motiond.controllers.motion.trajectory_io`).

``motiond export CONFIG CLIP|FILE [--joints OUT.csv] [--poses OUT.csv|OUT.json] [--step S]``

* ``CLIP`` is a clip of the config (planned as the daemon plans it: a Cartesian clip by IK at
  load); a ``FILE`` (``.yaml`` clip or ``.csv`` joint trajectory, e.g. a recorded run) is
  loaded against the config's joints and kinematics the same way.
* ``--joints`` writes ``t,<joint>,...`` (SI units) — every joint of the trajectory, Luxo's
  virtual base translations included when the clip moves them; with neither ``--joints`` nor
  ``--poses`` the joint CSV goes to standard output.
* ``--poses`` writes ``t,link,x,y,z,qw,qx,qy,qz`` (``.csv``) or the JSON columns (``.json``)
  for every frame of the kinematics.
* ``--step`` resamples (``"5 ms"`` or seconds); default: a planned clip's own samples, every
  10 ms for a keyframe clip.

Exit codes (:mod:`motiond.daemon.exit_codes`): 0 written, 2 refused input (a config, clip or
CSV error, naming file:line), 70 internal error.
"""

from __future__ import annotations

import argparse

__all__ = ["register"]

DEFAULT_STEP = 0.01  # [s] sampling of a keyframe clip that has no samples of its own


def _export(args: argparse.Namespace) -> int:
    import contextlib
    import sys
    from pathlib import Path

    import numpy as np

    from motiond.controllers.config_source import ConfigError, parse_quantity
    from motiond.controllers.motion.clip_format import plan_clip_text
    from motiond.controllers.motion.trajectory_io import (
        JointTrajectory,
        TrajectoryClip,
        format_joint_csv,
        format_poses_csv,
        format_poses_json,
        link_poses,
    )
    from motiond.daemon import exit_codes
    from motiond.daemon.behaviour import home_pose, joint_limits, load_behaviour
    from motiond.daemon.rig_loader import load_rig_file, read_config_file
    from motiond.daemon.rigs import ConfigNotFound, resolve_config

    def refuse(message: str) -> int:
        print(f"motiond export: {message}", file=sys.stderr)
        return exit_codes.REFUSED

    try:
        step = None
        if args.step is not None:
            value: object = args.step
            with contextlib.suppress(ValueError):  # a bare number is seconds
                value = float(args.step)
            step = parse_quantity(value, "time", where="--step", default_unit="s")
            if not 1e-4 <= step <= 10.0:
                return refuse(f"--step must be within 0.1 ms and 10 s (got {step:g} s)")
        for out, suffixes in ((args.joints, (".csv",)), (args.poses, (".csv", ".json"))):
            if out is not None and Path(out).suffix not in suffixes:
                return refuse(f"{out}: write {' or '.join(suffixes)}")
        config = resolve_config(args.config)
        rig = load_rig_file(config)
        behaviour = load_behaviour(rig)
        model = behaviour.model
        if args.clip in behaviour.clips:
            clip = behaviour.clips[args.clip]
        elif Path(args.clip).suffix in (".csv", ".yaml", ".yml"):
            base = home_pose(rig, model) if model is not None else None
            text = read_config_file(args.clip)
            # A joint CSV (a recorded run) is exported as it is — what happened needs no limit
            # check; it is checked when it is played as a clip.  A YAML clip is planned.
            limits = None if Path(args.clip).suffix == ".csv" else joint_limits(rig)
            clip = plan_clip_text(text, args.clip, model, limits, base)
        else:
            names = ", ".join(behaviour.clips) or "none"
            return refuse(
                f"{rig.file}: no clip {args.clip!r} (clips: {names}); or give a .yaml clip or "
                "a .csv joint trajectory file"
            )
    except ConfigNotFound as exc:
        return refuse(str(exc))
    except (ConfigError, ValueError) as exc:
        return refuse(str(exc))
    if isinstance(clip, TrajectoryClip):
        trajectory = clip.trajectory if step is None else clip.trajectory.resampled(step)
    else:
        dt = DEFAULT_STEP if step is None else step
        t = np.linspace(0.0, clip.duration, max(2, int(np.ceil(clip.duration / dt - 1e-9)) + 1))
        trajectory = JointTrajectory(clip.joint_names, t, clip.sample_grid(t)[0])
    written = []
    if args.joints is not None or args.poses is None:
        text = format_joint_csv(trajectory)
        if args.joints is None:
            sys.stdout.write(text)
        else:
            Path(args.joints).write_text(text, encoding="utf-8")
            written.append(args.joints)
    if args.poses is not None:
        if model is None:
            return refuse(f"{rig.file}: --poses needs the rig's kinematics: section")
        positions, orientations = link_poses(model, trajectory, home_pose(rig, model))
        frames = model.frame_names
        if args.poses.endswith(".json"):
            text = format_poses_json(
                trajectory.times, frames, positions, orientations, rig=rig.name, clip=clip.name
            )
        else:
            text = format_poses_csv(trajectory.times, frames, positions, orientations)
        Path(args.poses).write_text(text, encoding="utf-8")
        written.append(args.poses)
    if written:
        print(
            f"{clip.name}: {trajectory.times.size} samples over {clip.duration:.3f} s "
            f"({', '.join(trajectory.names)}) → {', '.join(written)}",
            file=sys.stderr,
        )
    return exit_codes.OK


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add ``export`` to the ``motiond`` command line."""
    p = sub.add_parser(
        "export",
        help="write a clip's joint trajectory and link poses (CSV / JSON) for other tools",
        description=(
            "Write a clip's joint trajectory (t,<joint>,... in SI units) and every link's pose "
            "along it (CSV t,link,x,y,z,qw,qx,qy,qz or JSON) for other tools. CLIP is a clip of "
            "the config, or a .yaml clip or .csv joint trajectory file loaded against it."
        ),
    )
    p.add_argument("config", help="path to a rig YAML, or the name of a bundled rig")
    p.add_argument("clip", help="a clip of the config, or a .yaml clip / .csv trajectory file")
    p.add_argument("--joints", metavar="OUT.csv", help="write the joint trajectory here")
    p.add_argument("--poses", metavar="OUT.csv|OUT.json", help="write every link's pose here")
    p.add_argument("--step", metavar="S", help="resample every S (seconds, or '5 ms')")
    p.set_defaults(handler=_export)
