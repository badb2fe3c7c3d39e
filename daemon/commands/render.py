"""``motiond render``: a picture of a clip, a plan or a recording, without a display
(docs/render.md; the drawing in :mod:`motiond.daemon.render`).

``motiond render CONFIG CLIP -o OUT.{html,png,gif}`` — a clip of the config, or a ``.yaml``
clip / ``.csv`` joint trajectory file planned against it as the daemon plans it;
``motiond render CONFIG --recording RUN.jsonl -o OUT`` — a telemetry recording
(``motionctl record RUN.jsonl``); ``motiond render CONFIG --plan FRAME X Y Z -o OUT`` — a path
of FRAME to the point around the rig's obstacles, planned off line from the home pose by the
daemon's own planner.

* ``.html`` — one self-contained page: a 3-D replay (play, pause, scrub) and the joint plots;
* ``.png`` — the rig at ``--at T``, or a strip of ``--frames N`` key frames, over the plots;
* ``.gif`` — the motion, animated at ``--fps`` (real time).

PNG and GIF need matplotlib and Pillow (``pip install 'motiond[render]'``); HTML needs nothing
more than motiond.

Exit codes (:mod:`motiond.daemon.exit_codes`): 0 written, 2 refused (a config, clip, recording or
plan that does not load, a bad argument, an output that cannot be written, the render extra
missing for PNG/GIF), 70 internal error.
"""

from __future__ import annotations

import argparse

__all__ = ["OUTPUTS", "register"]

OUTPUTS = (".html", ".png", ".gif")
"""The output kinds, by the output's extension."""

RENDER_EXTRA = (
    "PNG and GIF are drawn with matplotlib and Pillow, which are not installed: "
    "pip install 'motiond[render]' (HTML needs nothing more)"
)


def _seconds(text: str, what: str) -> float:
    import contextlib

    from motiond.controllers.config_source import parse_quantity

    value: object = text
    with contextlib.suppress(ValueError):  # a bare number is seconds
        value = float(text)
    return parse_quantity(value, "time", where=what, default_unit="s")


def _size(text: str) -> tuple[int, int]:
    w, sep, h = text.lower().partition("x")
    if not sep or not w.isdigit() or not h.isdigit():
        raise ValueError(f"--size {text!r}: give WIDTHxHEIGHT in pixels, e.g. 640x480")
    return int(w), int(h)


def _render(args: argparse.Namespace) -> int:
    import os
    import sys
    from pathlib import Path

    from motiond.controllers.config_source import ConfigError, parse_quantity
    from motiond.controllers.motion.base import MotionError
    from motiond.daemon import exit_codes
    from motiond.daemon.behaviour import joint_limits
    from motiond.daemon.recording import RecordingError, read_recording
    from motiond.daemon.render.motion import (
        RenderMotion,
        clip_motion,
        load_scene,
        plan_motion,
        recording_motion,
    )
    from motiond.daemon.rig_loader import load_rig_file, read_config_file
    from motiond.daemon.rigs import ConfigNotFound, resolve_config

    def refuse(message: str) -> int:
        print(f"motiond render: {message}", file=sys.stderr)
        return exit_codes.REFUSED

    out = Path(args.output)
    kind = out.suffix.lower()
    if kind not in OUTPUTS:
        return refuse(f"-o {args.output}: write {', '.join(OUTPUTS)} (by the file's extension)")
    sources = [args.clip is not None, args.recording is not None, args.plan is not None]
    if sum(sources) != 1:
        return refuse(
            "give one of: a CLIP (or clip file), --recording RUN.jsonl, --plan FRAME X Y Z"
        )
    folder = out.parent if str(out.parent) else Path(".")
    if not folder.is_dir():
        return refuse(f"-o {args.output}: no folder {folder}")
    if not os.access(folder, os.W_OK) or (out.exists() and not os.access(out, os.W_OK)):
        return refuse(
            f"-o {args.output}: not writable (permissions of {out if out.exists() else folder})"
        )
    if kind != ".html":
        try:
            from motiond.daemon.render import picture
        except ImportError:
            return refuse(RENDER_EXTRA)
    try:
        step = _seconds(args.step, "--step") if args.step is not None else None
        if step is not None and not 1e-3 <= step <= 10.0:
            return refuse(f"--step must be within 1 ms and 10 s (got {step:g} s)")
        at = _seconds(args.at, "--at") if args.at is not None else None
        size = _size(args.size) if args.size is not None else None
        rig = load_rig_file(resolve_config(args.config))
        scene = load_scene(rig)
        model, home = scene.model, scene.home
        motion: RenderMotion
        if args.recording is not None:
            motion = recording_motion(rig, model, read_recording(args.recording), home)
        elif args.plan is not None:
            frame, *xyz = args.plan
            goal = [
                parse_quantity(v, "length", where=f"--plan {frame} {axis}", default_unit="m")
                for v, axis in zip(xyz, "xyz", strict=True)
            ]
            duration = _seconds(args.duration, "--duration") if args.duration else None
            motion = plan_motion(rig, model, home, frame, goal, scene.obstacles, duration, step)
        elif args.clip in scene.clips:
            motion = clip_motion(rig, model, scene.clips[args.clip], home, step)
        elif Path(args.clip).suffix in (".csv", ".yaml", ".yml"):
            from motiond.controllers.motion.clip_format import plan_clip_text

            limits = joint_limits(rig)
            clip = plan_clip_text(read_config_file(args.clip), args.clip, model, limits, home)
            motion = clip_motion(rig, model, clip, home, step)
        else:
            names = ", ".join(scene.clips) or "none"
            return refuse(
                f"{rig.file}: no clip {args.clip!r} (clips: {names}); or give a .yaml clip or "
                "a .csv joint trajectory file"
            )
    except (ConfigNotFound, ConfigError, RecordingError, MotionError, ValueError) as exc:
        return refuse(str(exc))
    except OSError as exc:
        return refuse(f"{exc.filename or ''}: {exc.strerror or exc}".lstrip(": "))
    try:
        if kind == ".html":
            from motiond.daemon.render.page import page_html

            out.write_text(page_html(motion), encoding="utf-8")
            note = f"{motion.times.size} samples"
        elif kind == ".png":
            pic = picture.render_png(motion, out, at=at, frames=args.frames, size=size)
            note = f"{pic.size[0]}×{pic.size[1]} px, {len(pic.views)} view(s)"
        else:
            pic = picture.render_gif(motion, out, fps=args.fps, size=size)
            note = f"{pic.frames} frames at {pic.fps:.3g} fps, {pic.size[0]}×{pic.size[1]} px"
    except ValueError as exc:
        return refuse(str(exc))
    except OSError as exc:
        return refuse(f"-o {args.output}: {exc.strerror or exc}")
    print(f"{motion.title}: {motion.duration:.2f} s, {note} → {args.output}", file=sys.stderr)
    return exit_codes.OK


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add ``render`` to the ``motiond`` command line."""
    p = sub.add_parser(
        "render",
        help="draw a clip, a plan or a recording: a self-contained HTML replay, a PNG or a GIF",
        description=(
            "Draw a motion without a display: a clip of the config (or a .yaml clip / .csv "
            "trajectory file), a --recording of a run (motionctl record RUN.jsonl) or a --plan "
            "of a frame to a point, as a self-contained HTML page (3-D replay and joint plots), "
            "a PNG (one time, or a strip of key frames) or an animated GIF — by -o's extension."
        ),
    )
    p.add_argument("config", help="path to a rig YAML, or the name of a bundled rig")
    p.add_argument("clip", nargs="?", help="a clip of the config, or a .yaml clip / .csv file")
    p.add_argument("--recording", metavar="RUN.jsonl", help="a telemetry recording to draw")
    p.add_argument(
        "--plan",
        nargs=4,
        metavar=("FRAME", "X", "Y", "Z"),
        help="a path of FRAME to the point x y z [m, or with a unit], planned off line",
    )
    p.add_argument("--duration", help="--plan: the time the path takes (default: the limits')")
    p.add_argument("-o", "--output", required=True, metavar="OUT.html|OUT.png|OUT.gif")
    p.add_argument("--at", metavar="T", help="PNG: the rig at this time (default: key frames)")
    p.add_argument("--frames", type=int, default=5, help="PNG: key frames in the strip (1-12)")
    p.add_argument("--fps", type=float, default=20.0, help="GIF: frames per second (1-50)")
    p.add_argument("--size", metavar="WxH", help="PNG/GIF: the picture's size in pixels")
    p.add_argument("--step", metavar="S", help="sample the clip every S (seconds, or '20 ms')")
    p.set_defaults(handler=_render)
