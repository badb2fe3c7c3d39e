"""A motion as one self-contained HTML file: a 3-D replay with play, pause and scrub, and the
joint plots — no network, no server: open it from a disk, attach it to a bug report.

The page holds, in one file:

* the motion as JSON (``<script type="application/json" id="motion">``, :func:`motion_json`):
  the sample times [s], every DOF of the model at each sample [rad | m] (``q``, with
  ``dof_names``), every named frame's world position from the project's forward kinematics
  (``origins`` [m], so the page does no kinematics of its own), the drawing (``segments``,
  ``joints``, ``leaves``: :func:`~motiond.daemon.render.motion.skeleton`), the plotted series
  (``position``; a recording's ``goal``, ``effort``, ``feedforward``) and the marks
  (transitions, faults);
* three.js (the core and OrbitControls) and uPlot from the dashboard's vendored copies
  (``daemon/dashboard/vendor/``, their licences in its README), inlined as ``data:`` modules of
  an import map — the only change to their text is the core's relative import, renamed to the
  import map's ``three/core``.

Nothing in the page refers to another host: the tests check that every ``src``/``href``/import
map entry is a ``data:`` URL or in the page itself.
"""

from __future__ import annotations

import base64
import html
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from motiond.daemon.render.motion import RenderMotion, skeleton

__all__ = ["VENDOR", "VendorMissing", "motion_json", "page_html", "vendor_modules"]

VENDOR = Path(__file__).resolve().parent.parent / "dashboard" / "vendor"
"""The dashboard's vendored browser libraries (three.js, uPlot)."""

_MODULES = {
    "three/core": "three/build/three.core.js",
    "three": "three/build/three.module.js",
    "three/addons/controls/OrbitControls.js": "three/examples/jsm/controls/OrbitControls.js",
    "uplot": "uplot/dist/uPlot.esm.js",
}
"""Import-map specifier → vendored file."""

_CORE_IMPORT = "from './three.core.js'"


class VendorMissing(RuntimeError):
    """A vendored library file is missing (a broken install)."""


def _vendor_text(relative: str) -> str:
    path = VENDOR / relative
    try:
        return path.read_text(encoding="utf-8")
    except OSError as exc:
        raise VendorMissing(
            f"{path}: {exc.strerror or exc}; the dashboard's vendored libraries are part of "
            "motiond's package — reinstall motiond"
        ) from None


def vendor_modules() -> dict[str, str]:
    """Import-map specifier → module source, as inlined (three.module.js's import of the core
    renamed to ``three/core``)."""
    out = {spec: _vendor_text(rel) for spec, rel in _MODULES.items()}
    if _CORE_IMPORT not in out["three"]:
        raise VendorMissing(
            f"{VENDOR / _MODULES['three']}: no {_CORE_IMPORT!r} — a three.js whose layout "
            "motiond render does not know; update daemon/render/page.py with the vendor folder"
        )
    out["three"] = out["three"].replace(_CORE_IMPORT, "from 'three/core'")
    return out


def _numbers(a: Any, digits: int | None = None) -> Any:
    """Nested lists of floats; NaN/inf → None; rounded to ``digits`` when given."""
    values = np.asarray(a, dtype=np.float64)
    if digits is not None:
        values = np.round(values, digits)
    out = values.tolist()

    def clean(v: Any) -> Any:
        if isinstance(v, list):
            return [clean(x) for x in v]
        return v if math.isfinite(v) else None

    return clean(out)


def motion_json(motion: RenderMotion) -> dict[str, Any]:
    """The motion as the page embeds it (see the module docs)."""
    drawing = skeleton(motion.model)
    pts = motion.origins.reshape(-1, 3)
    return {
        "rig": motion.rig,
        "title": motion.title,
        "source": motion.source,
        "units": {"t": "s", "q": "rad | m", "origins": "m", "effort": "N·m | N"},
        "t": _numbers(motion.times),
        "dof_names": list(motion.model.dof_names),
        "q": _numbers(motion.q),
        "frames": list(motion.model.frame_names),
        "origins": _numbers(motion.origins, 6),
        "segments": [list(s) for s in drawing.segments],
        "joints_drawn": list(drawing.joints),
        "leaves": list(drawing.leaves),
        "bounds": [_numbers(pts.min(axis=0)), _numbers(pts.max(axis=0))],
        "joints": list(motion.joints),
        "kinds": list(motion.kinds),
        "series": {
            quantity: {name: _numbers(values) for name, values in per_joint.items()}
            for quantity, per_joint in motion.series.items()
        },
        "marks": [{"t": m.t, "kind": m.kind, "text": m.text} for m in motion.marks],
    }


def _data_url(source: str) -> str:
    return "data:text/javascript;base64," + base64.b64encode(source.encode()).decode("ascii")


def _script_json(value: Any) -> str:
    """JSON safe inside a ``<script>`` element (no ``</`` or ``<!--`` in it)."""
    text = json.dumps(value, allow_nan=False, separators=(",", ":"), ensure_ascii=False)
    return text.replace("<", "\\u003c")


def page_html(motion: RenderMotion) -> str:
    """The self-contained page of ``motion``."""
    modules = vendor_modules()
    imports = {spec: _data_url(src) for spec, src in modules.items()}
    css = _vendor_text("uplot/dist/uPlot.min.css")
    return (
        _TEMPLATE.replace("@@TITLE@@", html.escape(motion.title))
        .replace("@@UPLOT_CSS@@", css.replace("</", "<\\/"))
        .replace("@@IMPORTMAP@@", _script_json({"imports": imports}))
        .replace("@@MOTION@@", _script_json(motion_json(motion)))
        .replace("@@APP@@", _APP)
    )


_TEMPLATE = """<!doctype html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<meta name="generator" content="motiond render">
<title>@@TITLE@@</title>
<style>@@UPLOT_CSS@@</style>
<style>
body { font: 14px system-ui, sans-serif; margin: 0; color: #222; background: #fafafa; }
header { padding: 8px 12px; background: #1f4e79; color: #fff; }
header h1 { font-size: 16px; margin: 0; font-weight: 600; }
main { display: flex; flex-wrap: wrap; gap: 8px; padding: 8px; }
#view { flex: 1 1 420px; min-width: 280px; height: 60vh; min-height: 260px; background: #fff;
        border: 1px solid #ddd; position: relative; }
#side { flex: 1 1 420px; min-width: 280px; }
#controls { display: flex; align-items: center; gap: 8px; padding: 6px 8px; box-sizing: border-box;
            width: 100%; }
#controls input[type=range] { flex: 1; }
#clock { font-family: monospace; min-width: 9em; }
#marks { max-height: 20vh; overflow: auto; font-size: 12px; margin: 0; padding-left: 18px; }
#marks li { cursor: pointer; }
.plot { background: #fff; border: 1px solid #ddd; margin-bottom: 6px; }
</style>
<script type="importmap">@@IMPORTMAP@@</script>
</head>
<body>
<header><h1>@@TITLE@@</h1></header>
<div id="controls">
  <button id="play" type="button">Pause</button>
  <input id="scrub" type="range" min="0" max="1000" value="0" aria-label="time">
  <span id="clock">t = 0.00 s</span>
  <label>speed <select id="speed"><option>0.25</option><option>0.5</option>
  <option selected>1</option><option>2</option></select></label>
</div>
<main>
  <div id="view"></div>
  <div id="side"><div id="plots"></div><ol id="marks"></ol></div>
</main>
<script type="application/json" id="motion">@@MOTION@@</script>
<script type="module">@@APP@@</script>
</body>
</html>
"""

_APP = r"""
import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';
import uPlot from 'uplot';

const M = JSON.parse(document.getElementById('motion').textContent);
const T = M.t, N = T.length, duration = T[N - 1];
const state = { t: 0, playing: N > 1, speed: 1 };

// --- the 3-D view: the rig from the embedded forward kinematics -------------------------
const view = document.getElementById('view');
const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
renderer.setPixelRatio(window.devicePixelRatio);
view.appendChild(renderer.domElement);
const scene = new THREE.Scene();
scene.background = new THREE.Color(0xffffff);
const [lo, hi] = M.bounds;
const centre = new THREE.Vector3((lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, (lo[2] + hi[2]) / 2);
const span = Math.max(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2], 0.1);
const camera = new THREE.PerspectiveCamera(40, 1, span / 100, span * 100);
camera.up.set(0, 0, 1);
const elev = 22 * Math.PI / 180, azim = -58 * Math.PI / 180, dist = span * 2.6;
camera.position.set(centre.x + dist * Math.cos(elev) * Math.cos(azim),
                    centre.y + dist * Math.cos(elev) * Math.sin(azim),
                    centre.z + dist * Math.sin(elev));
const controls = new OrbitControls(camera, renderer.domElement);
controls.target.copy(centre);
controls.update();
scene.add(new THREE.AmbientLight(0xffffff, 0.7));
const sun = new THREE.DirectionalLight(0xffffff, 1.6);
sun.position.set(1, -1, 2);
scene.add(sun);
const step = [0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1].find(s => span * 1.2 / s <= 10) || 2;
const cells = Math.ceil(span * 1.2 / step);
const grid = new THREE.GridHelper(cells * step, cells, 0xbbbbbb, 0xdddddd);
grid.rotation.x = Math.PI / 2;  // three's grid lies in x-z; the rig's floor is z = 0
grid.position.set(Math.round(centre.x / step) * step, Math.round(centre.y / step) * step, 0);
scene.add(grid);
const radius = span / 90;
const linkMat = new THREE.MeshStandardMaterial({ color: 0x1f4e79, roughness: 0.6 });
const jointMat = new THREE.MeshStandardMaterial({ color: 0xf28e2b, roughness: 0.5 });
const leafMat = new THREE.MeshStandardMaterial({ color: 0xe00000, roughness: 0.5 });
const unitCylinder = new THREE.CylinderGeometry(radius, radius, 1, 16);
const ball = new THREE.SphereGeometry(radius * 1.7, 20, 12);
const mesh = (geometry, material) => {
  const m = new THREE.Mesh(geometry, material);
  scene.add(m);
  return m;
};
const links = M.segments.map(() => mesh(unitCylinder, linkMat));
const dots = M.joints_drawn.map(() => mesh(ball, jointMat));
const tips = M.leaves.map(() => mesh(ball, leafMat));
tips.forEach(m => m.scale.setScalar(1.3));
const yAxis = new THREE.Vector3(0, 1, 0), a = new THREE.Vector3(), b = new THREE.Vector3();

function sampleAt(t) {  // the sample at or before t, and the fraction to the next
  let lo = 0, hi = N - 1;
  if (t <= T[0]) return [0, 0];
  if (t >= T[N - 1]) return [N - 1, 0];
  while (hi - lo > 1) { const mid = (lo + hi) >> 1; if (T[mid] <= t) lo = mid; else hi = mid; }
  return [lo, (t - T[lo]) / (T[lo + 1] - T[lo])];
}
function origin(f, k, u, out) {
  const p = M.origins[k][f];
  if (u === 0 || k + 1 >= N) return out.set(p[0], p[1], p[2]);
  const q = M.origins[k + 1][f];
  return out.set(p[0] + u * (q[0] - p[0]), p[1] + u * (q[1] - p[1]), p[2] + u * (q[2] - p[2]));
}
function pose(t) {
  const [k, u] = sampleAt(t);
  M.segments.forEach(([p, i], s) => {
    origin(p, k, u, a); origin(i, k, u, b);
    const m = links[s], len = a.distanceTo(b);
    m.visible = len > 1e-9;
    if (!m.visible) return;
    m.position.copy(a).add(b).multiplyScalar(0.5);
    m.scale.set(1, len, 1);
    m.quaternion.setFromUnitVectors(yAxis, b.clone().sub(a).normalize());
  });
  M.joints_drawn.forEach((f, j) => origin(f, k, u, dots[j].position));
  M.leaves.forEach((f, j) => origin(f, k, u, tips[j].position));
}
function resize() {
  const w = view.clientWidth, h = view.clientHeight;
  renderer.setSize(w, h);
  camera.aspect = w / h;
  camera.updateProjectionMatrix();
}
window.addEventListener('resize', () => { resize(); plots.forEach(fitPlot); });

// --- plots: one per quantity, a line per joint, the present time marked -----------------
const colours = ['#1f77b4', '#2ca02c', '#9467bd', '#ff7f0e', '#17becf', '#8c564b', '#7f7f7f'];
const scaleOf = k => M.kinds[k] === 'prismatic' ? [1000, 'mm'] : [180 / Math.PI, '°'];
const effortUnit = k => M.kinds[k] === 'prismatic' ? 'N' : 'N·m';
const plots = [];
const plotBox = document.getElementById('plots');
function fitPlot(u) { u.setSize({ width: plotBox.clientWidth || 400, height: 170 }); }
for (const [quantity, perJoint] of Object.entries(M.series)) {
  const effort = quantity === 'effort' || quantity === 'feedforward';
  const data = [T];
  const series = [{ label: 't [s]' }];
  M.joints.forEach((name, k) => {
    const [scale, unit] = effort ? [1, effortUnit(k)] : scaleOf(k);
    data.push(perJoint[name].map(v => v === null ? null : v * scale));
    series.push({ label: `${name} [${unit}]`, stroke: colours[k % colours.length], width: 1.5 });
  });
  const div = document.createElement('div');
  div.className = 'plot';
  plotBox.appendChild(div);
  const cursor = u => {
    const x = u.valToPos(state.t, 'x', true), ctx = u.ctx;
    ctx.save(); ctx.strokeStyle = '#555'; ctx.lineWidth = 1;
    ctx.beginPath(); ctx.moveTo(x, u.bbox.top); ctx.lineTo(x, u.bbox.top + u.bbox.height);
    ctx.stroke(); ctx.restore();
  };
  const u = new uPlot({
    title: quantity, width: 400, height: 170, series,
    scales: { x: { time: false } }, legend: { live: false },
    hooks: { draw: [cursor] },
  }, data, div);
  u.over.addEventListener('click', e => { setTime(u.posToVal(e.offsetX, 'x')); });
  plots.push(u);
}

// --- marks (transitions, faults), controls, playback -----------------------------------
const marks = document.getElementById('marks');
for (const m of M.marks) {
  const li = document.createElement('li');
  li.textContent = `${m.t.toFixed(2)} s  ${m.text}`;
  li.addEventListener('click', () => setTime(m.t));
  marks.appendChild(li);
}
const play = document.getElementById('play'), scrub = document.getElementById('scrub');
const clock = document.getElementById('clock');
function setTime(t, fromScrub) {
  state.t = Math.min(Math.max(t, 0), duration);
  if (!fromScrub) scrub.value = String(duration > 0 ? Math.round(1000 * state.t / duration) : 0);
  clock.textContent = `t = ${state.t.toFixed(2)} / ${duration.toFixed(2)} s`;
  pose(state.t);
  plots.forEach(u => u.redraw(false));
}
function setPlaying(on) {
  state.playing = on && N > 1;
  play.textContent = state.playing ? 'Pause' : 'Play';
}
play.addEventListener('click', () => setPlaying(!state.playing));
scrub.addEventListener('input', () => {
  setPlaying(false);
  setTime(duration * scrub.value / 1000, true);
});
document.getElementById('speed').addEventListener('change', e => {
  state.speed = Number(e.target.value);
});
let last = null;
function frame(now) {
  if (state.playing && last !== null) {
    let t = state.t + state.speed * (now - last) / 1000;
    if (t > duration) t = 0;  // loop
    setTime(t);
  }
  last = now;
  controls.update();
  renderer.render(scene, camera);
  requestAnimationFrame(frame);
}
resize();
plots.forEach(fitPlot);
setTime(0);
setPlaying(state.playing);
requestAnimationFrame(frame);
window.motiondRender = { ready: true, setTime, setPlaying, state };
"""
