// The behaviour: each ESM machine (GET /v1/esm/machines) drawn as an SVG diagram with its
// present state highlighted (status.esm.states), and the transition log — transitions with
// why they fired, refused events with why — from GET /v1/esm/live and /v1/stream/behaviour.

const SVG = 'http://www.w3.org/2000/svg';
const LOG_KEEP = 200; // entries the log keeps on the page

function el(name, attrs = {}, parent = null) {
  const node = document.createElementNS(SVG, name);
  for (const [k, v] of Object.entries(attrs)) node.setAttribute(k, String(v));
  if (parent) parent.appendChild(node);
  return node;
}

/**
 * Lay a machine's states out: the initial state on the left, the others on an arc around it
 * (a star suits the usual "idle and its activities"); more than 9 states go on a circle.
 * Returns state → {x, y}.
 */
function layout(machine, width, height) {
  const others = machine.states.filter((s) => s !== machine.initial);
  const at = {};
  const cx = width / 2;
  const cy = height / 2;
  if (others.length <= 9) {
    at[machine.initial] = { x: width * 0.2, y: cy };
    const n = others.length;
    others.forEach((s, k) => {
      const a = n === 1 ? 0 : -Math.PI * 0.42 + (Math.PI * 0.84 * k) / (n - 1);
      at[s] = { x: width * 0.2 + width * 0.62 * Math.cos(a), y: cy + (height * 0.42) * Math.sin(a) };
    });
  } else {
    const all = [machine.initial, ...others];
    all.forEach((s, k) => {
      const a = Math.PI + (2 * Math.PI * k) / all.length;
      at[s] = { x: cx + width * 0.4 * Math.cos(a), y: cy + height * 0.4 * Math.sin(a) };
    });
  }
  return at;
}

function shortName(state) {
  return state.length > 14 ? `${state.slice(0, 13)}…` : state;
}

export class MachineDiagrams {
  constructor(container) {
    this.container = container;
    this.svgs = {};
    this.edges = {}; // machine → "source\u0000target" → path
  }

  /** Draw every machine (the reply of GET /v1/esm/machines). */
  build(machines) {
    this.container.textContent = '';
    for (const m of machines) {
      const width = 560;
      const height = Math.max(200, 46 * Math.min(9, m.states.length - 1) + 40);
      const figure = document.createElement('figure');
      const caption = document.createElement('figcaption');
      caption.textContent = m.name;
      figure.appendChild(caption);
      const svg = el('svg', { viewBox: `0 0 ${width} ${height}`, role: 'img', 'aria-label': `machine ${m.name}` });
      svg.dataset.machine = m.name;
      const defs = el('defs', {}, svg);
      const marker = el('marker', { id: `arrow-${m.name}`, viewBox: '0 0 10 10', refX: 9, refY: 5, markerWidth: 7, markerHeight: 7, orient: 'auto-start-reverse' }, defs);
      el('path', { d: 'M 0 0 L 10 5 L 0 10 z', class: 'arrowhead' }, marker);
      const at = layout(m, width, height);
      const rx = 54;
      const ry = 18;
      // One drawn edge per (source, target): its title lists every transition it stands for.
      const pairs = new Map();
      for (const t of m.transitions) {
        const key = `${t.source}\u0000${t.target}`;
        if (!pairs.has(key)) pairs.set(key, []);
        pairs.get(key).push(t);
      }
      const edges = el('g', { class: 'edges' }, svg);
      this.edges[m.name] = {};
      for (const [key, list] of pairs) {
        const { source, target } = list[0];
        const a = at[source];
        const b = at[target];
        if (!a || !b) continue;
        let d;
        if (source === target) {
          d = `M ${a.x - 12} ${a.y - ry} C ${a.x - 40} ${a.y - 70}, ${a.x + 40} ${a.y - 70}, ${a.x + 12} ${a.y - ry}`;
        } else {
          // Curve to the left of the direction of travel, so A→B and B→A are apart.
          const dx = b.x - a.x;
          const dy = b.y - a.y;
          const len = Math.hypot(dx, dy) || 1;
          const nx = -dy / len;
          const ny = dx / len;
          const bend = 18;
          const mx = (a.x + b.x) / 2 + nx * bend;
          const my = (a.y + b.y) / 2 + ny * bend;
          const trim = (p, q) => {
            // where the line from p's centre toward q leaves p's ellipse
            const ux = q.x - p.x;
            const uy = q.y - p.y;
            const s = 1 / Math.sqrt((ux * ux) / (rx * rx) + (uy * uy) / (ry * ry));
            return { x: p.x + ux * s, y: p.y + uy * s };
          };
          const s0 = trim(a, { x: mx, y: my });
          const s1 = trim(b, { x: mx, y: my });
          d = `M ${s0.x} ${s0.y} Q ${mx} ${my} ${s1.x} ${s1.y}`;
        }
        const path = el('path', { d, class: 'edge', 'marker-end': `url(#arrow-${m.name})` }, edges);
        path.dataset.source = source;
        path.dataset.target = target;
        path.dataset.labels = JSON.stringify(list.map((t) => t.label));
        el('title', {}, path).textContent = list.map((t) => `${t.label}  (${t.where})`).join('\n');
        this.edges[m.name][key] = path;
      }
      const nodes = el('g', { class: 'nodes' }, svg);
      for (const s of m.states) {
        const p = at[s];
        const g = el('g', { class: 'state', transform: `translate(${p.x} ${p.y})` }, nodes);
        g.dataset.state = s;
        if (s === m.initial) g.classList.add('initial');
        if (m.final.includes(s)) g.classList.add('final');
        el('ellipse', { rx, ry }, g);
        const text = el('text', { 'text-anchor': 'middle', 'dominant-baseline': 'central' }, g);
        text.textContent = shortName(s);
        el('title', {}, g).textContent = `${m.name}: ${s}`;
      }
      figure.appendChild(svg);
      this.container.appendChild(figure);
      this.svgs[m.name] = svg;
    }
  }

  /** Highlight each machine's present state (`states`: machine → state). */
  show(states) {
    for (const [machine, state] of Object.entries(states || {})) {
      const svg = this.svgs[machine];
      if (!svg) continue;
      for (const node of svg.querySelectorAll('[data-state]')) {
        node.classList.toggle('active', node.dataset.state === state);
      }
    }
  }

  /** Mark the edge a transition fired along (the latest stays marked until the next). */
  fired(t) {
    const edges = this.edges[t.machine];
    if (!edges) return;
    for (const path of Object.values(edges)) path.classList.remove('fired');
    const path = edges[`${t.source}\u0000${t.target}`];
    if (path) path.classList.add('fired');
  }
}

function fmtTime(t) {
  return Number.isFinite(t) ? `${t.toFixed(2)} s` : '';
}

export class TransitionLog {
  constructor(list, diagrams) {
    this.list = list;
    this.diagrams = diagrams;
    this.seen = new Set();
  }

  clear() {
    this.list.textContent = '';
    this.seen.clear();
  }

  _add(li, key) {
    if (this.seen.has(key)) return;
    this.seen.add(key);
    this.list.prepend(li);
    while (this.list.children.length > LOG_KEEP) this.list.lastElementChild.remove();
  }

  /** One transition (`machine`, `source`, `target`, `label`, `reason`, `where`, `tick`). */
  transition(t, time) {
    const li = document.createElement('li');
    li.className = 'transition';
    li.dataset.machine = t.machine;
    li.dataset.source = t.source;
    li.dataset.target = t.target;
    li.dataset.label = t.label;
    li.title = t.where || '';
    const head = document.createElement('strong');
    head.textContent = `${t.machine}: ${t.source} → ${t.target}`;
    const when = document.createElement('span');
    when.className = 'muted';
    when.textContent = ` ${fmtTime(time ?? t.time)} tick ${t.tick}`;
    const why = document.createElement('div');
    why.textContent = `${t.label} — ${t.reason}`;
    li.append(head, when, why);
    this._add(li, `t${t.seq ?? `${t.tick}/${t.label}`}`);
    this.diagrams.fired(t);
  }

  /** One refused input: a `rejected` client event or a `dropped` fact, with its reason. */
  refused(kind, input, reason, tick, time) {
    const li = document.createElement('li');
    li.className = `refused ${kind}`;
    li.dataset.kind = kind;
    li.dataset.machine = '';
    li.dataset.source = '';
    li.dataset.target = '';
    li.dataset.label = input;
    const head = document.createElement('strong');
    head.textContent = `${kind === 'rejected' ? 'refused event' : 'dropped'} ${input}`;
    const when = document.createElement('span');
    when.className = 'muted';
    when.textContent = ` ${fmtTime(time)} tick ${tick}`;
    const why = document.createElement('div');
    why.textContent = reason;
    li.append(head, when, why);
    this._add(li, `r${tick}/${kind}/${input}`);
  }

  /** The history from GET /v1/esm/live (oldest first once merged). */
  history(live) {
    const items = [
      ...live.transitions.map((t) => ({ time: t.time, seq: t.seq, kind: 'transition', t })),
      ...live.refused.map((r) => ({ time: r.time, seq: r.seq, kind: r.kind, r })),
    ].sort((x, y) => x.time - y.time || x.seq - y.seq);
    for (const item of items) {
      if (item.kind === 'transition') this.transition(item.t, item.t.time);
      else this.refused(item.r.kind, item.r.input, item.r.reason, item.r.tick, item.r.time);
    }
  }

  /** One message of /v1/stream/behaviour. */
  message(m) {
    if (m.type !== 'event') return;
    if (m.kind === 'transition') {
      for (const t of m.data.transitions || []) this.transition(t, m.time);
    } else if (m.kind === 'rejected') {
      this.refused('rejected', m.data.label ?? m.data.command ?? '?', m.data.reason ?? '', m.tick, m.time);
    } else if (m.kind === 'dropped') {
      this.refused('dropped', m.data.fact ?? m.data.input ?? m.data.label ?? '?', m.data.reason ?? '', m.tick, m.time);
    }
  }
}
