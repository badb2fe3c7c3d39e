"""``motiond urdf``: a rig's URDF (links, joints, limits, inertias, simple shapes) for other
tools — yourdfpy, pinocchio, RViz, MuJoCo (the mapping: :mod:`motiond.controllers.local.urdf_out`).

``motiond urdf CONFIG [-o OUT.urdf]`` writes to standard output without ``-o``.

Exit codes (:mod:`motiond.daemon.exit_codes`): 0 written, 2 refused input (a config error naming
file:line, or a rig without ``kinematics:``), 70 internal error.
"""

from __future__ import annotations

import argparse

__all__ = ["register"]


def _urdf(args: argparse.Namespace) -> int:
    import sys
    from pathlib import Path

    from motiond.controllers.config_source import ConfigError
    from motiond.controllers.local import load_kinematics
    from motiond.controllers.local.urdf_out import urdf_text
    from motiond.daemon import exit_codes
    from motiond.daemon.rig_loader import load_rig_file
    from motiond.daemon.rigs import ConfigNotFound, resolve_config
    from motiond.daemon.urdf_file import urdf_text_of

    def refuse(message: str) -> int:
        print(f"motiond urdf: {message}", file=sys.stderr)
        return exit_codes.REFUSED

    try:
        rig = load_rig_file(resolve_config(args.config))
        if rig.kinematics is None:
            return refuse(
                f"{rig.file}: the rig has no kinematics: section (docs/local-control.md); "
                "a URDF is built from it"
            )
        urdf = urdf_text_of(rig.kinematics, rig.file)
        model = load_kinematics(rig.kinematics, name=rig.name, urdf_text=urdf)
    except (ConfigNotFound, ConfigError, ValueError) as exc:
        return refuse(str(exc))
    text = urdf_text(model)
    if args.output is None:
        sys.stdout.write(text)
    else:
        Path(args.output).write_text(text, encoding="utf-8")
        print(f"{rig.name}: {len(model.joints)} joints → {args.output}", file=sys.stderr)
    return exit_codes.OK


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add ``urdf`` to the ``motiond`` command line."""
    p = sub.add_parser(
        "urdf",
        help="write a rig's URDF (links, joints, limits, inertias) for other tools",
        description=(
            "Write the URDF of a rig's kinematics: links with inertias and simple shapes, "
            "joints with limits and dynamics, extra frames as fixed joints. What URDF cannot "
            "say (virtual joints, springs) is noted in XML comments."
        ),
    )
    p.add_argument("config", help="path to a rig YAML, or the name of a bundled rig")
    p.add_argument("-o", "--output", metavar="OUT.urdf", help="write here (default: stdout)")
    p.set_defaults(handler=_urdf)
