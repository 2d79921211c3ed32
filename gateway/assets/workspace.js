// The workspace from above (workspace frame, REP 103: x right, y away from
// the person, drawn up): territories around their approach levels, every
// robot at its position, the selected one's goal and the path it travelled.

const SVG = 'http://www.w3.org/2000/svg';
const MM = 1000;
const PATH_S = 30; // how much travelled path is drawn

function el(name, attrs = {}, parent = null) {
  const e = document.createElementNS(SVG, name);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v);
  if (parent) parent.appendChild(e);
  return e;
}

const xy = (p) => [p[0] * MM, -p[1] * MM];

export class WorkspaceView {
  constructor(svg, onPick) {
    this.svg = svg;
    this.onPick = onPick;
    this.territories = [];
    this.robots = new Map();
    this.selected = null;
    this.path = [];
    this.dirty = true;
  }

  setWorkspace(ws) {
    this.territories = ws.territories || [];
    const pts = this.territories.flatMap((t) => t.levels.map((l) => l.position_m));
    const xs = pts.map((p) => p[0]);
    const ys = pts.map((p) => p[1]);
    const margin = 0.15;
    let [x0, x1, y0, y1] = pts.length
      ? [Math.min(...xs) - margin, Math.max(...xs) + margin, Math.min(...ys) - margin - 0.08, Math.max(...ys) + margin]
      : [-0.5, 0.5, 0, 1];
    let w = (x1 - x0) * MM;
    let h = (y1 - y0) * MM;
    if (w / h > 4 / 3) h = (w * 3) / 4; else w = (h * 4) / 3;
    const cx = ((x0 + x1) / 2) * MM;
    const cy = (-(y0 + y1) / 2) * MM;
    this.box = [cx - w / 2, cy - h / 2, w, h];
    this.svg.setAttribute('viewBox', this.box.map((v) => v.toFixed(0)).join(' '));
    this.dirty = true;
  }

  /** Every robot's view (GET /api/v1/robots entries). */
  setRobots(robots) {
    this.robots = robots;
    this.dirty = true;
  }

  select(id) {
    if (id !== this.selected) this.path = [];
    this.selected = id;
    this.dirty = true;
  }

  /** A live state of the selected robot: extends its path. */
  state(s) {
    const last = this.path[this.path.length - 1];
    if (!last || Math.hypot(last.p[0] - s.position_m[0], last.p[1] - s.position_m[1]) > 0.002) {
      this.path.push({ t: s.t_s, p: s.position_m });
    }
    while (this.path.length && this.path[0].t < s.t_s - PATH_S) this.path.shift();
    this.dirty = true;
  }

  render() {
    if (!this.dirty || !this.box) return;
    this.dirty = false;
    const svg = this.svg;
    svg.replaceChildren();
    const sel = this.robots.get(this.selected);
    for (const t of this.territories) {
      const ps = t.levels.map((l) => xy(l.position_m));
      const xs = ps.map((p) => p[0]);
      const ys = ps.map((p) => p[1]);
      const pad = 60;
      const x = Math.min(...xs) - pad;
      const y = Math.min(...ys) - pad;
      el('rect', {
        class: `territory${sel && sel.territory === t.name ? ' here' : ''}`,
        x, y, width: Math.max(...xs) - x + pad, height: Math.max(...ys) - y + pad, rx: 20,
      }, svg);
      el('text', { class: 'tname', x: x + 8, y: y + 28 }, svg).textContent = t.name;
      for (const l of t.levels) {
        const [px, py] = xy(l.position_m);
        const c = el('circle', { class: `level${l.name === t.entry_level ? ' entry' : ''}`, cx: px, cy: py, r: 14 }, svg);
        c.dataset.territory = t.name;
        c.dataset.level = l.name;
        const title = el('title', {}, c);
        title.textContent = `${t.name} / ${l.name}: send a goal`;
        c.addEventListener('click', () => this.onPick(t.name, l.name));
        el('text', { class: 'name', x: px + 20, y: py + 7 }, svg).textContent = l.name;
      }
    }
    const [bx, by, bw, bh] = this.box;
    el('text', { class: 'person', x: bx + bw / 2 - 90, y: by + bh - 12 }, svg).textContent = '▼ the people (−y)';

    if (this.path.length > 1) {
      el('polyline', { class: 'path', points: this.path.map((q) => xy(q.p).join(',')).join(' ') }, svg);
    }
    for (const [id, r] of this.robots) {
      const pos = r.state && r.state.pose && r.state.pose.position_m;
      if (!pos) continue;
      const [px, py] = xy(pos);
      if (id === this.selected) {
        const g = r.state.goal && r.state.goal.pose.position_m;
        if (g) {
          const [gx, gy] = xy(g);
          el('line', { class: 'goal-line', x1: px, y1: py, x2: gx, y2: gy }, svg);
          el('path', { class: 'goal-mark', d: `M${gx - 16},${gy - 16} L${gx + 16},${gy + 16} M${gx - 16},${gy + 16} L${gx + 16},${gy - 16}` }, svg);
        }
      }
      const classes = ['robot', r.online ? 'online' : '', id === this.selected ? 'selected' : '', r.state.emergency ? 'emergency' : ''];
      const size = id === this.selected ? 22 : 15;
      el('rect', { class: classes.join(' '), x: px - size / 2, y: py - size / 2, width: size, height: size, rx: 3 }, svg);
      el('text', { class: 'rname', x: px + size, y: py - size / 2 }, svg).textContent = id;
    }
  }
}
