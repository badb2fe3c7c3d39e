// Controls: the rig's client events as buttons, goto sliders within the joints' limits, torque
// on/off, hold, reset and E-stop — each one POST of the public API. What the API answers (a 409
// with the loop's reason, a 422, the daemon gone) is shown to the user, never swallowed.

import { ApiError, post } from './api.js';

const DEG = 180 / Math.PI;

/** Show `text` in the message bar: `kind` 'error' stays until the next message, 'ok' fades. */
export function say(text, kind = 'ok') {
  const bar = document.getElementById('message');
  bar.textContent = text;
  bar.className = kind;
  bar.hidden = false;
  clearTimeout(say.timer);
  if (kind === 'ok') say.timer = setTimeout(() => (bar.hidden = true), 4000);
}

/** Run a POST from a button: say what was answered. */
export async function act(what, path, body) {
  try {
    const answer = await post(path, body);
    say(`${what}: ${answer.reason || 'accepted'}`, 'ok');
    return answer;
  } catch (err) {
    if (err instanceof ApiError && (err.status === 409 || err.status === 422)) say(`${what} refused — ${err.reason}`, 'error');
    else if (err instanceof ApiError) say(`${what}: ${err.error || `HTTP ${err.status}`} — ${err.reason}`, 'error');
    else say(`${what}: no answer from the daemon (${err.message}) — is it running?`, 'error');
    return null;
  }
}

function display(joint, value) {
  return joint.kind === 'prismatic' ? `${(value * 1000).toFixed(1)} mm` : `${(value * DEG).toFixed(1)}°`;
}

export class Controls {
  /**
   * @param {object} info GET /v1/info
   */
  constructor(info) {
    this.info = info;
    this.sliders = {};
    this.present = {};
    this.touched = false;
    const events = document.getElementById('events');
    events.textContent = '';
    for (const label of info.events) {
      const b = document.createElement('button');
      b.type = 'button';
      b.dataset.event = label;
      b.textContent = label;
      b.title = `POST /v1/event {"label": "${label}"}`;
      b.addEventListener('click', () => act(`event ${label}`, '/v1/event', { label }));
      events.appendChild(b);
    }
    if (info.events.length === 0) events.textContent = 'the rig takes no client events';
    const box = document.getElementById('goto-joints');
    box.textContent = '';
    for (const j of info.joints) {
      const row = document.createElement('label');
      row.className = 'slider';
      const name = document.createElement('span');
      name.textContent = j.name;
      const input = document.createElement('input');
      input.type = 'range';
      input.dataset.joint = j.name;
      input.min = String(j.lower);
      input.max = String(j.upper);
      input.step = String((j.upper - j.lower) / 1000);
      input.value = String(Math.min(j.upper, Math.max(j.lower, 0)));
      const out = document.createElement('output');
      out.textContent = display(j, Number(input.value));
      input.addEventListener('input', () => {
        this.touched = true;
        out.textContent = display(j, Number(input.value));
      });
      const limits = document.createElement('small');
      limits.className = 'muted';
      limits.textContent = `${display(j, j.lower)} … ${display(j, j.upper)}`;
      row.append(name, input, out, limits);
      box.appendChild(row);
      this.sliders[j.name] = { input, out, joint: j };
    }
    document.getElementById('goto-send').addEventListener('click', () => this.gotoSend());
    document.getElementById('goto-here').addEventListener('click', () => this.fromPresent(true));
    const simple = {
      'torque-on': ['torque on', '/v1/torque', { enable: true }],
      'torque-off': ['torque off', '/v1/torque', { enable: false }],
      hold: ['hold', '/v1/hold', {}],
      reset: ['reset', '/v1/reset', {}],
      estop: ['E-STOP', '/v1/estop', {}],
    };
    for (const [id, [what, path, body]] of Object.entries(simple)) {
      document.getElementById(id).addEventListener('click', () => act(what, path, body));
    }
  }

  /** Remember the present pose; the sliders follow it until the user moves one. */
  update(status) {
    for (const [name, s] of Object.entries(status.joints || {})) {
      if (Number.isFinite(s.position)) this.present[name] = s.position;
    }
    if (!this.touched) this.fromPresent(false);
  }

  fromPresent(explicit) {
    for (const [name, { input, out, joint }] of Object.entries(this.sliders)) {
      const v = this.present[name];
      if (!Number.isFinite(v)) continue;
      input.value = String(Math.min(joint.upper, Math.max(joint.lower, v)));
      out.textContent = display(joint, Number(input.value));
    }
    if (explicit) this.touched = false;
  }

  async gotoSend() {
    const positions = {};
    for (const [name, { input }] of Object.entries(this.sliders)) positions[name] = Number(input.value);
    const raw = document.getElementById('goto-duration').value;
    const body = { positions };
    if (raw !== '') body.duration = Number(raw);
    const answer = await act('goto', '/v1/goto', body);
    if (answer) this.touched = false;
  }
}
