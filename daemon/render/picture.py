"""PNG and animated GIF of a motion, drawn without a display: matplotlib (Agg, mplot3d) and
Pillow (the ``render`` extra: ``pip install 'motiond[render]'``).

The rig is drawn from the forward kinematics of each frame (:attr:`RenderMotion.origins`): every
named frame is a dot (orange), the link to the frame it hangs from a segment (blue), and the
leaves — the tool, a finger tip, Luxo's shade — a red dot; the floor (z = 0) is a grey grid.
Virtual joints (Luxo's base translations) are no links: the rig's base floats where they put it.
The camera (:class:`Camera`) looks at a box holding every frame over the whole motion, so a
base that moves (Luxo's virtual base joints) moves in the picture.

* :func:`render_png` — the rig at one time, or a strip of key frames, over the joint plots
  with the drawn times marked;
* :func:`render_gif` — the motion played at ``fps`` frames per second of motion time.

Each drawn view keeps its projection (:class:`ViewProjection`): world point → the pixel it lands
on in the written image — what the tests check the picture against.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.transforms import Transform
from mpl_toolkits.mplot3d import Axes3D  # registers the "3d" projection
from PIL import Image

from motiond.daemon.render.motion import RenderMotion, skeleton

__all__ = [
    "GIF_MAX_FRAMES",
    "JOINT_COLOUR",
    "LEAF_COLOUR",
    "LINK_COLOUR",
    "Camera",
    "Picture",
    "ViewProjection",
    "camera_for",
    "render_gif",
    "render_png",
]

Array = npt.NDArray[np.float64]

LINK_COLOUR = "#1f4e79"
JOINT_COLOUR = "#f28e2b"
LEAF_COLOUR = "#e00000"
"""The leaves' (tool's) colour: nothing else in a picture is this red."""

PLOT_COLOURS = ("#1f77b4", "#2ca02c", "#9467bd", "#ff7f0e", "#17becf", "#8c564b", "#7f7f7f")
"""Joint plot lines (no red: red is the tool's)."""

GIF_MAX_FRAMES = 600
"""The most frames a GIF gets; a longer motion is drawn at a lower frame rate (and says so)."""

DPI = 100


@dataclass(frozen=True)
class Camera:
    """Where the 3-D views look from and what they hold.

    Attributes:
        elev: elevation above the floor [deg].
        azim: azimuth around the vertical [deg].
        lower, upper: the corners of the box drawn [m] (a cube: equal scales).
    """

    elev: float
    azim: float
    lower: tuple[float, float, float]
    upper: tuple[float, float, float]


def camera_for(motion: RenderMotion, elev: float = 22.0, azim: float = -58.0) -> Camera:
    """A camera holding every frame of ``motion`` at every sample, and the floor under it."""
    pts = motion.origins.reshape(-1, 3)
    lo = np.minimum(pts.min(axis=0), [0.0, 0.0, 0.0])
    hi = np.maximum(pts.max(axis=0), [0.0, 0.0, 0.0])
    centre = (lo + hi) / 2.0
    half = max(float(np.max(hi - lo)) / 2.0 * 1.1, 0.05)
    lower = centre - half
    lower[2] = min(float(lo[2]), 0.0)  # the floor at the bottom
    upper = lower + 2.0 * half
    lx, ly, lz = (float(v) for v in lower)
    ux, uy, uz = (float(v) for v in upper)
    return Camera(elev, azim, (lx, ly, lz), (ux, uy, uz))


@dataclass(frozen=True)
class ViewProjection:
    """One drawn 3-D view's camera, as it was when the image was written.

    Attributes:
        t: the motion time drawn [s].
        matrix: mplot3d's world → projected-view matrix (4 × 4).
        to_display: the axes' data → display (pixel) transform, frozen.
        height: the image height [px] (display y is counted from the bottom).
    """

    t: float
    matrix: Array
    to_display: Transform
    height: int

    def pixel_of(self, points: npt.ArrayLike) -> Array:
        """World points (N, 3) [m] → their pixels (N, 2): column, row from the image's top left."""
        p = np.atleast_2d(np.asarray(points, dtype=np.float64))
        h = np.column_stack([p, np.ones(len(p))]) @ self.matrix.T
        xy = h[:, :2] / h[:, 3:4]
        d = np.asarray(self.to_display.transform(xy), dtype=np.float64)
        return np.column_stack([d[:, 0], self.height - d[:, 1]])


@dataclass(frozen=True)
class Picture:
    """What was written.

    Attributes:
        path: the file.
        size: (width, height) [px].
        views: the 3-D views drawn (a GIF: the first frame's; every frame has the same camera).
        frames: images in the file (1 for a PNG).
        fps: a GIF's frame rate [frames per second of motion time].
    """

    path: str
    size: tuple[int, int]
    views: tuple[ViewProjection, ...]
    frames: int = 1
    fps: float = 0.0


class _RigView:
    """The rig drawn in one 3-D axes; :meth:`show` moves it to a time."""

    def __init__(self, ax: Axes3D, motion: RenderMotion, camera: Camera, axes: bool = True) -> None:
        self.ax = ax
        self.motion = motion
        drawing = skeleton(motion.model)
        self.segments = drawing.segments
        self.leaves = list(drawing.leaves)
        self.inner = list(drawing.joints)
        ax.computed_zorder = False  # drawn in the order given: the tool stays on top
        ax.view_init(elev=camera.elev, azim=camera.azim)
        ax.set_xlim(camera.lower[0], camera.upper[0])
        ax.set_ylim(camera.lower[1], camera.upper[1])
        ax.set_zlim(camera.lower[2], camera.upper[2])
        ax.set_box_aspect((1.0, 1.0, 1.0))
        if axes:
            ax.set_xlabel("x [m]", fontsize=7)
            ax.set_ylabel("y [m]", fontsize=7)
            ax.set_zlabel("z [m]", fontsize=7)
            ax.tick_params(labelsize=6)
        else:  # mplot3d's panes and ticks are most of a frame's drawing time
            ax.set_axis_off()
        self.grid_step = self._floor(camera)
        self.links = [
            ax.plot([], [], [], color=LINK_COLOUR, linewidth=3.0, solid_capstyle="round")[0]
            for _ in self.segments
        ]
        self.dots = ax.plot([], [], [], "o", color=JOINT_COLOUR, markersize=4.5)[0]
        self.tips = ax.plot(
            [], [], [], "o", color=LEAF_COLOUR, markersize=7.0, markeredgewidth=0.0
        )[0]
        self.tips.set_zorder(10)

    def _floor(self, camera: Camera) -> float:
        """The floor's grid (z = 0) at a round step; returns the step [m]."""
        (x0, y0, _), (x1, y1, _) = camera.lower, camera.upper
        span = max(x1 - x0, y1 - y0)
        step = min(
            (s for s in (0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0) if span / s <= 10), default=2.0
        )
        for x in np.arange(math.ceil(x0 / step), math.floor(x1 / step) + 1) * step:
            self.ax.plot([x, x], [y0, y1], [0.0, 0.0], color="#d0d0d0", linewidth=0.6)
        for y in np.arange(math.ceil(y0 / step), math.floor(y1 / step) + 1) * step:
            self.ax.plot([x0, x1], [y, y], [0.0, 0.0], color="#d0d0d0", linewidth=0.6)
        return step

    def show(self, t: float) -> None:
        o = self.motion.origins_at(t)
        for line, (p, i) in zip(self.links, self.segments, strict=True):
            seg = o[[p, i]]
            line.set_data_3d(seg[:, 0], seg[:, 1], seg[:, 2])
        inner = self.inner
        self.dots.set_data_3d(o[inner, 0], o[inner, 1], o[inner, 2])
        self.tips.set_data_3d(o[self.leaves, 0], o[self.leaves, 1], o[self.leaves, 2])

    def projection(self, t: float, height: int) -> ViewProjection:
        """The camera as drawn now (call after the canvas was drawn)."""
        return ViewProjection(
            t, np.array(self.ax.get_proj(), dtype=np.float64), self.ax.transData.frozen(), height
        )


def _plots(ax: Axes, motion: RenderMotion, times: Sequence[float]) -> None:
    """The joints' positions over time (degrees / millimetres), the drawn times marked."""
    for k, name in enumerate(motion.joints):
        values = motion.series["position"][name]
        revolute = motion.kinds[k] == "revolute"
        scale, unit = (180.0 / math.pi, "°") if revolute else (1000.0, "mm")
        colour = PLOT_COLOURS[k % len(PLOT_COLOURS)]
        ax.plot(motion.times, values * scale, color=colour, linewidth=1.2, label=f"{name} [{unit}]")
    for t in times:
        ax.axvline(t, color="#555555", linewidth=0.8, linestyle="--")
    for mark in motion.marks:
        ax.axvline(mark.t, color="#bbbbbb", linewidth=0.6, linestyle=":")
    ax.set_xlim(0.0, max(motion.duration, 1e-3))
    ax.set_xlabel("t [s]", fontsize=8)
    ax.set_ylabel("position", fontsize=8)
    ax.tick_params(labelsize=7)
    ax.grid(True, linewidth=0.4, color="#e0e0e0")
    if motion.joints:
        ax.legend(fontsize=7, loc="upper right", ncol=min(4, len(motion.joints)))


def _check_size(size: tuple[int, int]) -> tuple[int, int]:
    w, h = (int(v) for v in size)
    if not (120 <= w <= 4000 and 120 <= h <= 4000):
        raise ValueError(f"a picture of {w}×{h} px: give a size within 120–4000 px each way")
    return w, h


def render_png(
    motion: RenderMotion,
    path: str | os.PathLike[str],
    *,
    at: float | None = None,
    frames: int = 5,
    size: tuple[int, int] | None = None,
    camera: Camera | None = None,
) -> Picture:
    """Write a PNG of ``motion``: the rig at time ``at`` [s], or (``at`` None) a strip of
    ``frames`` key frames evenly spread over it, above the joints' plots.

    Raises:
        ValueError: ``at`` outside the motion, a bad ``frames`` or size.
    """
    if at is not None and not (0.0 <= at <= motion.duration + 1e-9):
        raise ValueError(f"--at {at:g} s is outside the motion (0 to {motion.duration:.3f} s)")
    if not 1 <= frames <= 12:
        raise ValueError(f"--frames {frames}: draw 1 to 12 key frames")
    times = [float(at)] if at is not None else list(np.linspace(0.0, motion.duration, frames))
    n = len(times)
    w, h = _check_size(size or ((560 if n == 1 else 300 * n), 680 if n == 1 else 560))
    camera = camera or camera_for(motion)
    fig = Figure(figsize=(w / DPI, h / DPI), dpi=DPI)
    canvas = FigureCanvasAgg(fig)
    grid = fig.add_gridspec(2, n, height_ratios=(2.2, 1.0), hspace=0.25, wspace=0.05)
    views = []
    for k, t in enumerate(times):
        ax = fig.add_subplot(grid[0, k], projection="3d")
        assert isinstance(ax, Axes3D)
        view = _RigView(ax, motion, camera)
        view.show(t)
        ax.set_title(f"t = {t:.2f} s", fontsize=9)
        views.append(view)
    _plots(fig.add_subplot(grid[1, :]), motion, times)
    fig.suptitle(motion.title, fontsize=10)
    canvas.draw()  # type: ignore[no-untyped-call]  # matplotlib's Agg canvas is untyped
    projections = tuple(v.projection(t, h) for v, t in zip(views, times, strict=True))
    fig.savefig(os.fspath(path), dpi=DPI, format="png")
    return Picture(os.fspath(path), (w, h), projections)


def render_gif(
    motion: RenderMotion,
    path: str | os.PathLike[str],
    *,
    fps: float = 20.0,
    size: tuple[int, int] | None = None,
    camera: Camera | None = None,
) -> Picture:
    """Write an animated GIF of ``motion`` at ``fps`` frames per second of motion time (the
    GIF plays in real time; at most :data:`GIF_MAX_FRAMES` frames — a longer motion gets a
    lower rate, :attr:`Picture.fps` says which).

    Raises:
        ValueError: a bad ``fps`` or size.
    """
    if not (math.isfinite(fps) and 1.0 <= fps <= 50.0):
        raise ValueError(f"--fps {fps:g}: give 1 to 50 frames per second")
    count = max(1, math.floor(motion.duration * fps + 1e-9) + 1)
    if count > GIF_MAX_FRAMES:
        fps = (GIF_MAX_FRAMES - 1) / motion.duration
        count = GIF_MAX_FRAMES
    w, h = _check_size(size or (480, 480))
    camera = camera or camera_for(motion)
    fig = Figure(figsize=(w / DPI, h / DPI), dpi=DPI)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_subplot(projection="3d")
    assert isinstance(ax, Axes3D)
    fig.subplots_adjust(left=0.02, right=0.98, bottom=0.04, top=0.9)
    view = _RigView(ax, motion, camera, axes=False)
    fig.suptitle(motion.title, fontsize=9)
    fig.text(0.98, 0.02, f"floor grid {view.grid_step * 1000:g} mm", fontsize=8, ha="right")
    clock = fig.text(0.02, 0.02, "", fontsize=9, family="monospace")
    images: list[Image.Image] = []
    palette: Image.Image | None = None
    projection: ViewProjection | None = None
    for k in range(count):
        t = min(k / fps, motion.duration)
        view.show(t)
        clock.set_text(f"t = {t:5.2f} s")
        canvas.draw()  # type: ignore[no-untyped-call]
        if projection is None:
            projection = view.projection(t, h)
        rgba = np.asarray(canvas.buffer_rgba())  # type: ignore[no-untyped-call]
        rgb = Image.fromarray(rgba[..., :3].copy())
        if palette is None:  # one palette for every frame: the first frame's colours
            palette = rgb.quantize(colors=64)
            images.append(palette)
        else:
            images.append(rgb.quantize(palette=palette, dither=Image.Dither.NONE))
    assert projection is not None
    ms = max(20, round(1000.0 / fps))
    images[0].save(
        os.fspath(path),
        format="GIF",
        save_all=True,
        append_images=images[1:],
        duration=ms,
        loop=0,
        disposal=1,
    )
    return Picture(os.fspath(path), (w, h), (projection,), frames=len(images), fps=fps)
