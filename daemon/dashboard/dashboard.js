// The dashboard's entry point: loads the rig's description, builds the panels and feeds them from
// the telemetry and behaviour streams (docs/dashboard.md). Everything goes through the public API.

import { get, stream } from './api.js';
import { MachineDiagrams, TransitionLog } from './behaviour.js';
import { Controls, act, say } from './controls.js';
import { ServoHealth } from './health.js';
import { JointPlots, TimingPlot } from './plots.js';
import { RigView, sampleAt } from './view3d.js';

const TELEMETRY_RATE_HZ = 30;
const PLOT_PERIOD_MS = 100; // plots redraw at most this often
const QUIET_AFTER_MS = 2000; // no snapshot for this long on an open stream: "disconnected"

/** Figures for the benchmark and the browser tests (docs/dashboard.md). */
const stats = {
  framesDrawn: 0, // 3-D frames rendered
  telemetryFrames: 0, // telemetry messages received
  lastTick: -1, // the newest loop tick shown
  firstPaintMs: null, // performance.now() when the rig was first drawn [ms since navigation]
  pose: {}, // joint → position [rad | m] the 3-D view shows now (virtual joints included)
  previewing: false, // the 3-D view shows a clip's preview, not the rig
};
window.motiondDashboard = stats;

const $ = (id) => document.getElementById(id);

function setConnection(ok, why = '') {
  const c = $('connection');
  c.textContent = ok ? 'connected' : 'disconnected';
  c.className = ok ? 'good' : 'bad';
  c.title = why;
  document.body.classList.toggle('offline', !ok);
}

async function optional(path) {
  try {
    return await get(path);
  } catch (err) {
    if (err.status === 404) return null;
    throw err;
  }
}

class ClipPlayer {
  constructor(view, info, joints) {
    this.view = view;
    this.joints = joints; // the URDF's joints
    this.trajectories = {}; // clip → GET /v1/clips/{clip}/trajectory
    this.pending = {}; // clip → its fetch
    this.previewing = false;
    this.speeds = {}; // motion id → speed it was played at from here
    const select = $('clip');
    select.textContent = '';
    for (const name of info.clips) {
      const o = document.createElement('option');
      o.value = name;
      o.textContent = name;
      select.appendChild(o);
    }
    $('clip-play').disabled = info.clips.length === 0;
    $('clip-scrub').disabled = info.clips.length === 0;
    select.addEventListener('change', () => this.preview(0));
    $('clip-scrub').addEventListener('input', () => this.preview(Number($('clip-scrub').value) / 1000));
    $('clip-live').addEventListener('click', () => this.live());
    $('clip-play').addEventListener('click', () => this.play());
  }

  /** The clip's trajectory, fetched once (the promise is kept, so concurrent asks share it). */
  trajectory(name) {
    if (!this.pending[name]) {
      this.pending[name] = get(`/v1/clips/${encodeURIComponent(name)}/trajectory?rate=50`).then(
        (tr) => (this.trajectories[name] = tr),
        (err) => {
          delete this.pending[name];
          throw err;
        },
      );
    }
    return this.pending[name];
  }

  /** Show the selected clip at `fraction` (0–1) of its duration in the 3-D view. */
  async preview(fraction) {
    const name = $('clip').value;
    if (!name) return;
    try {
      const tr = await this.trajectory(name);
      const t = fraction * tr.duration;
      this.previewing = true;
      document.body.classList.add('previewing');
      $('clip-time').textContent = `${t.toFixed(2)} / ${tr.duration.toFixed(2)} s`;
      this.view.pose(sampleAt(tr, t));
      stats.pose = { ...stats.pose, ...sampleAt(tr, t) };
      stats.previewing = true;
      $('view-note').textContent = `preview of ${name} at ${t.toFixed(2)} s (not the rig) — Live or Play to leave it`;
    } catch (err) {
      say(`preview of ${name}: ${err.reason || err.message}`, 'error');
    }
  }

  live() {
    this.previewing = false;
    stats.previewing = false;
    document.body.classList.remove('previewing');
    $('view-note').textContent = 'live: the rig as measured';
    const zero = {};
    for (const name of this.joints) zero[name] = 0;
    this.view.pose(zero); // virtual joints back to the model's base; servo joints follow telemetry
    stats.pose = { ...stats.pose, ...zero };
  }

  async play() {
    const name = $('clip').value;
    const speed = Number($('clip-speed').value) || 1;
    this.live();
    this.trajectory(name).catch(() => null); // for the virtual joints while it plays
    const answer = await act(`play ${name}`, '/v1/play', { clip: name, speed, loop: false });
    if (answer && answer.motion_id !== undefined && answer.motion_id !== null) this.speeds[answer.motion_id] = speed;
  }

  /**
   * The virtual joints of the clips playing now (status.motions), from their trajectories: the
   * loop drives only servo joints, so Luxo's base translations come from the clip's plan.
   */
  virtualPose(status) {
    const pose = {};
    for (const m of status.motions || []) {
      const tr = this.trajectories[m.motion];
      if (!tr) {
        if (this.knownClip(m.motion)) this.trajectory(m.motion).catch(() => null);
        continue;
      }
      if (tr.virtual.length === 0 || !Number.isFinite(m.duration)) continue;
      // End-aligned: a blend-in before the clip starts comes first, the clip ends with the motion.
      const speed = this.speeds[m.id] || 1;
      const t = Math.max(0, tr.duration - (m.duration - m.elapsed) * speed);
      const sample = sampleAt(tr, t);
      for (const j of tr.virtual) pose[j] = sample[j];
    }
    return pose;
  }

  knownClip(name) {
    return [...$('clip').options].some((o) => o.value === name);
  }
}

async function main() {
  let info;
  try {
    info = await get('/v1/info');
  } catch (err) {
    setConnection(false, err.message);
    say(`cannot read the rig (${err.reason || err.message}); reload once the daemon runs`, 'error');
    return;
  }
  document.title = `${info.name} — motiond dashboard`;
  $('rig-name').textContent = info.name;
  const [safety, machines, urdf] = await Promise.all([
    optional('/v1/safety').catch(() => null),
    optional('/v1/esm/machines').catch(() => null),
    optional('/v1/urdf').catch((err) => {
      say(`the rig's URDF: ${err.reason || err.message}`, 'error');
      return null;
    }),
  ]);

  const view = new RigView($('view3d'), (now) => {
    stats.framesDrawn += 1;
    if (stats.firstPaintMs === null && view.robot) stats.firstPaintMs = now;
  });
  let urdfJoints = [];
  if (!view.available) {
    $('view-note').textContent = 'no 3-D view: this browser has no WebGL';
  } else if (urdf === null) {
    $('view-note').textContent = 'no 3-D view: the rig has no kinematics: section';
  } else {
    urdfJoints = view.load(urdf);
    $('view-note').textContent = 'live: the rig as measured';
  }
  const player = new ClipPlayer(view, info, urdfJoints);
  const controls = new Controls(info);
  const plots = new JointPlots($('plot-joints'), $('plot-effort'), info.joints);
  const timing = new TimingPlot($('plot-timing'));
  const health = new ServoHealth($('servos').tBodies[0], $('faults'), info.joints.map((j) => j.name), safety);
  const diagrams = new MachineDiagrams($('machines'));
  if (machines) diagrams.build(machines.machines);
  else $('machines').textContent = 'the rig runs no behaviour network';
  const log = new TransitionLog($('transition-log'), diagrams);

  let lastMessageAt = 0;
  let telemetryOpen = false;

  let latest = null; // the newest snapshot, drawn at the next animation frame
  let drawn = null;

  /** Every snapshot is recorded (plots keep them all); the page is redrawn once per frame. */
  function record(status) {
    stats.telemetryFrames += 1;
    lastMessageAt = performance.now();
    latest = status;
    plots.add(status);
    timing.add(status);
  }

  function draw(status) {
    stats.lastTick = status.tick;
    const state = $('rig-state');
    state.textContent = status.state;
    state.className = `state ${status.state}`;
    $('tick').textContent = String(status.tick);
    $('torque-state').textContent = status.torque ? 'on' : 'off';
    document.body.classList.toggle('estopped', !!status.estop);
    health.update(status);
    controls.update(status);
    if (status.esm) diagrams.show(status.esm.states);
    if (!player.previewing) {
      const pose = {};
      for (const [name, j] of Object.entries(status.joints)) pose[name] = j.position;
      const virtual = player.virtualPose(status);
      for (const name of urdfJoints) if (!(name in pose) && !(name in virtual)) virtual[name] = 0;
      Object.assign(pose, virtual);
      view.pose(pose);
      stats.pose = pose;
    }
    const t = status.timing;
    if (t) {
      const rows = [
        ['rate', `${t.achieved_rate_hz.toFixed(1)} Hz of ${(1000 / t.period_ms).toFixed(0)}`],
        ['deadline misses', `${t.deadline_misses} in ${t.ticks} ticks`],
        ['jitter p50 / p99 / max', `${t.jitter_ms.p50.toFixed(3)} / ${t.jitter_ms.p99.toFixed(3)} / ${t.jitter_ms.max.toFixed(2)} ms`],
      ];
      for (const [stage, p] of Object.entries(t.stages_ms || {})) rows.push([`${stage} p99`, `${p.p99.toFixed(3)} ms`]);
      for (const [bus, b] of Object.entries(status.buses || {})) {
        const errors = Object.entries(b.bus_errors || {}).filter(([, n]) => n > 0);
        const text = errors.length ? errors.map(([id, n]) => `ID ${id}: ${n}`).join(', ') : 'none';
        rows.push([`bus ${bus}`, b.lost ? `LOST — errors ${text}` : `errors ${text}`]);
      }
      const body = $('timing').tBodies[0];
      body.textContent = '';
      for (const [k, v] of rows) {
        const tr = body.insertRow();
        tr.insertCell().textContent = k;
        tr.insertCell().textContent = v;
      }
    }
  }

  stream(
    `/v1/stream/telemetry?rate=${TELEMETRY_RATE_HZ}`,
    (m) => {
      if (m.type === 'telemetry') record(m.data);
      else if (m.type === 'error') say(`telemetry stream: ${m.reason}`, 'error');
    },
    (open, why) => {
      telemetryOpen = open;
      setConnection(open, why);
    },
  );

  async function loadHistory() {
    const live = await optional('/v1/esm/live?last=50').catch(() => null);
    if (live) log.history(live);
  }
  stream(
    '/v1/stream/behaviour',
    (m) => log.message(m),
    (open) => {
      if (open) loadHistory();
    },
  );

  setInterval(() => {
    const quiet = performance.now() - lastMessageAt > QUIET_AFTER_MS;
    if (telemetryOpen) setConnection(!quiet, quiet ? `no telemetry for ${QUIET_AFTER_MS / 1000} s` : '');
  }, 500);

  let plotted = 0;
  const frame = (now) => {
    if (latest !== drawn) {
      drawn = latest;
      draw(latest);
    }
    if (now - plotted >= PLOT_PERIOD_MS) {
      // The plots redraw at 10 Hz: their canvases cost more than the 3-D view on a small CPU.
      plotted = now;
      plots.draw();
      timing.draw();
    }
    requestAnimationFrame(frame);
  };
  requestAnimationFrame(frame);
}

main().catch((err) => {
  console.error(err);
  say(`the dashboard failed: ${err.message}`, 'error');
});
