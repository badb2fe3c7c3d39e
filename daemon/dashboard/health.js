// Servo health: per joint its status, temperature against the rig's derate and shutdown points
// (GET /v1/safety), supply voltage, Hardware Error bits (from the active faults), data age and
// derating — a row that needs attention has class `alarm` — and the active faults.

function cell(row, text, cls = '') {
  const td = document.createElement('td');
  td.textContent = text;
  if (cls) td.className = cls;
  row.appendChild(td);
  return td;
}

function fixed(v, digits, unit) {
  return v === null || v === undefined || !Number.isFinite(v) ? '–' : `${v.toFixed(digits)} ${unit}`;
}

/** Hardware Error Status bits as text: hex and the bits set (their meaning depends on the
 * servo family: see its e-Manual). */
export function errorBits(bits) {
  if (bits === null || bits === undefined) return '';
  const set = [];
  for (let b = 0; b < 8; b += 1) if (bits & (1 << b)) set.push(b);
  return `0x${bits.toString(16).padStart(2, '0')}${set.length ? ` (bit ${set.join(', ')})` : ''}`;
}

export class ServoHealth {
  /**
   * @param {HTMLTableSectionElement} body #servos tbody
   * @param {HTMLUListElement} faultList #faults
   * @param {string[]} joints the rig's joints
   * @param {object|null} safety GET /v1/safety (null: thresholds unknown)
   */
  constructor(body, faultList, joints, safety) {
    this.body = body;
    this.faultList = faultList;
    this.safety = safety;
    this.rows = {};
    body.textContent = '';
    for (const name of joints) {
      const tr = document.createElement('tr');
      tr.dataset.joint = name;
      cell(tr, name, 'name');
      this.rows[name] = {
        tr,
        status: cell(tr, '–'),
        temperature: cell(tr, '–', 'temperature'),
        voltage: cell(tr, '–'),
        errors: cell(tr, ''),
        age: cell(tr, '–'),
        derate: cell(tr, '–'),
      };
      body.appendChild(tr);
    }
  }

  /** Update from one snapshot. */
  update(status) {
    const s = this.safety;
    const bitsOf = {};
    const why = {};
    for (const f of status.faults || []) {
      if (f.joint) {
        if (f.hardware_error !== undefined && f.hardware_error !== null) bitsOf[f.joint] = f.hardware_error;
        (why[f.joint] = why[f.joint] || []).push(f.fault || f.status || 'fault');
      }
    }
    for (const [name, row] of Object.entries(this.rows)) {
      const j = (status.joints || {})[name];
      const alarms = [];
      if (!j) {
        row.status.textContent = 'no data';
        alarms.push('no data');
      } else {
        row.status.textContent = j.status;
        // 'off' is torque off, asked for: shown muted, not an alarm; every other non-ok status is.
        row.tr.classList.toggle('off', j.status === 'off');
        if (j.status !== 'ok' && j.status !== 'off') alarms.push(`status ${j.status}`);
        const t = j.temperature;
        row.temperature.textContent = s ? `${fixed(t, 0, '°C')} / ${s.temperature_derate.toFixed(0)}` : fixed(t, 0, '°C');
        row.temperature.classList.remove('warm', 'hot');
        if (s && Number.isFinite(t)) {
          if (t >= s.temperature_shutdown) {
            row.temperature.classList.add('hot');
            alarms.push(`temperature ${t} °C ≥ shutdown ${s.temperature_shutdown} °C`);
          } else if (t >= s.temperature_derate) {
            row.temperature.classList.add('warm');
            alarms.push(`temperature ${t} °C ≥ derate point ${s.temperature_derate} °C`);
          }
        }
        const v = j.voltage;
        row.voltage.textContent = fixed(v, 2, 'V');
        if (s && Number.isFinite(v) && (v < s.voltage_low_derate || v >= s.voltage_high_shutdown)) {
          alarms.push(`voltage ${v} V outside [${s.voltage_low_derate}, ${s.voltage_high_shutdown}) V`);
        }
        row.age.textContent = Number.isFinite(j.age) ? `${(j.age * 1000).toFixed(1)} ms` : '–';
        if (s && Number.isFinite(j.age) && j.age > s.stale_after) alarms.push(`data ${(j.age * 1000).toFixed(0)} ms old`);
        row.derate.textContent = Number.isFinite(j.derate) ? j.derate.toFixed(2) : '–';
        if (Number.isFinite(j.derate) && j.derate < 1) alarms.push(`derated to ${j.derate.toFixed(2)}`);
      }
      row.errors.textContent = errorBits(bitsOf[name]);
      if (bitsOf[name]) alarms.push(`hardware error ${errorBits(bitsOf[name])}`);
      if (why[name]) alarms.push(...why[name]);
      row.tr.classList.toggle('alarm', alarms.length > 0);
      row.tr.title = alarms.join('; ');
    }
    this.faultList.textContent = '';
    const faults = status.faults || [];
    if (faults.length === 0) {
      const li = document.createElement('li');
      li.className = 'muted';
      li.textContent = 'none';
      this.faultList.appendChild(li);
    }
    for (const f of faults) {
      const li = document.createElement('li');
      li.className = 'alarm';
      const parts = Object.entries(f).map(([k, v]) => `${k}: ${k === 'hardware_error' ? errorBits(v) : v}`);
      li.textContent = parts.join(', ');
      this.faultList.appendChild(li);
    }
  }
}
