// Plots over time (uPlot): per joint goal and present position, effort and feedforward torque,
// and the loop's timing, from the telemetry stream's snapshots.

import uPlot from './vendor/uplot/dist/uPlot.esm.js';

export const COLOURS = ['#1f77b4', '#d62728', '#2ca02c', '#9467bd', '#ff7f0e', '#17becf', '#8c564b', '#e377c2'];

/** The last `size` values of several columns, the first being time [s]. */
class Ring {
  constructor(columns, size) {
    this.size = size;
    this.columns = Array.from({ length: columns }, () => []);
  }

  push(row) {
    row.forEach((v, k) => {
      const col = this.columns[k];
      col.push(v === null || v === undefined || !Number.isFinite(v) ? null : v);
      if (col.length > this.size) col.shift();
    });
  }

  data() {
    return this.columns;
  }
}

function plotWidth(el) {
  return Math.max(200, el.clientWidth || 300);
}

/** A uPlot in `el` that follows its width; `series` after the time axis. */
function makePlot(el, series, axes, height) {
  const opts = {
    width: plotWidth(el),
    height,
    legend: { live: false },
    cursor: { drag: { x: false, y: false } },
    scales: { x: { time: false } },
    series: [{ label: 't [s]' }, ...series],
    axes: [{ label: 'time [s]' }, ...axes],
  };
  const plot = new uPlot(opts, Array.from({ length: series.length + 1 }, () => []), el);
  new ResizeObserver(() => plot.setSize({ width: plotWidth(el), height })).observe(el);
  return plot;
}

const KEEP = 600; // samples kept per plot (20 s at the page's 30 Hz telemetry)

export class JointPlots {
  /**
   * @param {HTMLElement} positionsEl #plot-joints
   * @param {HTMLElement} effortsEl #plot-effort
   * @param {{name: string, kind: string}[]} joints the rig's joints
   */
  constructor(positionsEl, effortsEl, joints) {
    this.joints = joints;
    const pos = [];
    const eff = [];
    joints.forEach((j, k) => {
      const stroke = COLOURS[k % COLOURS.length];
      const unit = j.kind === 'prismatic' ? 'm' : 'rad';
      pos.push({ label: `${j.name} present [${unit}]`, stroke, width: 2 });
      pos.push({ label: `${j.name} goal`, stroke, width: 1, dash: [6, 4] });
      eff.push({ label: `${j.name} effort [N·m]`, stroke, width: 2 });
      eff.push({ label: `${j.name} feedforward`, stroke, width: 1, dash: [2, 3] });
    });
    this.positions = new Ring(1 + pos.length, KEEP);
    this.efforts = new Ring(1 + eff.length, KEEP);
    this.positionPlot = makePlot(positionsEl, pos, [{ label: 'position [rad | m]' }], 220);
    this.effortPlot = makePlot(effortsEl, eff, [{ label: 'torque [N·m | N]' }], 180);
    this.dirty = false;
  }

  /** Add one snapshot (GET /v1/status's shape). */
  add(status) {
    const p = [status.time];
    const e = [status.time];
    for (const j of this.joints) {
      const s = status.joints[j.name] || {};
      p.push(s.position, s.goal);
      e.push(s.effort, s.feedforward);
    }
    this.positions.push(p);
    this.efforts.push(e);
    this.dirty = true;
  }

  /** Redraw if anything was added (called once per animation frame). */
  draw() {
    if (!this.dirty) return;
    this.dirty = false;
    this.positionPlot.setData(this.positions.data());
    this.effortPlot.setData(this.efforts.data());
  }
}

export class TimingPlot {
  constructor(el) {
    this.ring = new Ring(5, KEEP);
    this.plot = makePlot(
      el,
      [
        { label: 'jitter p99 [ms]', stroke: COLOURS[1], width: 2 },
        { label: 'jitter max [ms]', stroke: COLOURS[4], width: 1 },
        { label: 'tick p99 [ms]', stroke: COLOURS[0], width: 2 },
        { label: 'bus read p99 [ms]', stroke: COLOURS[2], width: 1 },
      ],
      [{ label: 'ms' }],
      160,
    );
    this.dirty = false;
  }

  add(status) {
    const t = status.timing;
    if (!t) return;
    const stage = (name) => (t.stages_ms && t.stages_ms[name] ? t.stages_ms[name].p99 : null);
    this.ring.push([status.time, t.jitter_ms && t.jitter_ms.p99, t.jitter_ms && t.jitter_ms.max, stage('tick'), stage('read')]);
    this.dirty = true;
  }

  draw() {
    if (!this.dirty) return;
    this.dirty = false;
    this.plot.setData(this.ring.data());
  }
}
