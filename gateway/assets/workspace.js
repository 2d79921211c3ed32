// The workspace from above (workspace frame, REP 103: x right, y away from
// the person, drawn up): territories around their approach levels, every
// robot at its position, the selected one's goal and the path it travelled.
//
// Positions are in millimetres of the workspace; marks and labels are sized
// in screen pixels (so that they stay legible however large the view is
// drawn) and laid out again whenever the view changes size. Labels never
// overlap: each territory's box is made to hold its name (a name too wide
// for the room between its neighbours is drawn smaller, then shortened),
// and level and robot names are put, one after the other, at the first
// place around their mark that is free of every label already placed (and,
// when there is one, of every mark), inside the view.

const SVG = 'http://www.w3.org/2000/svg';
const MM = 1000;
const PATH_S = 30; // how much travelled path is drawn

/** Sizes in screen pixels. */
const PX = {
  territoryName: 13, territoryNameMin: 9, levelName: 11, robotName: 12, person: 11,
  level: 7, robot: 10, selected: 14, goal: 8, pad: 6, gap: 3,
};

function el(name, attrs = {}, parent = null) {
  const e = document.createElementNS(SVG, name);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v);
  if (parent) parent.appendChild(e);
  return e;
}

const xy = (p) => [p[0] * MM, -p[1] * MM];

/** Axis-aligned boxes: { x, y, w, h }. */
const hits = (a, b, gap = 0) => a.x < b.x + b.w + gap && b.x < a.x + a.w + gap && a.y < b.y + b.h + gap && b.y < a.y + a.h + gap;
const holds = (outer, b) => b.x >= outer.x && b.y >= outer.y && b.x + b.w <= outer.x + outer.w && b.y + b.h <= outer.y + outer.h;

export class WorkspaceView {
  constructor(svg, onPick) {
    this.svg = svg;
    this.onPick = onPick;
    this.territories = [];
    this.robots = new Map();
    this.selected = null;
    this.path = [];
    this.dirty = true;
    this.sizes = new Map(); // text measurements, by class, size and text
    this.spots = new Map(); // robot -> the place its name had last time
    // Labels are sized in pixels: a new size is a new layout. (The width
    // is kept from here: reading it while drawing would lay the page out.)
    this.width = 0;
    new ResizeObserver(([entry]) => {
      this.width = entry.contentRect.width;
      this.dirty = true;
    }).observe(svg);
  }

  setWorkspace(ws) {
    this.territories = ws.territories || [];
    const pts = this.territories.flatMap((t) => t.levels.map((l) => l.position_m));
    const xs = pts.map((p) => p[0]);
    const ys = pts.map((p) => p[1]);
    const margin = 0.15;
    const [x0, x1, y0, y1] = pts.length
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

  /** A text's box (in view units) when drawn at (0, 0): { x, y, w, h } relative to its anchor. */
  measure(cls, size, text) {
    const key = `${cls}|${size.toFixed(3)}|${text}`;
    let m = this.sizes.get(key);
    if (!m) {
      if (this.sizes.size > 2000) this.sizes.clear();
      const t = el('text', { class: cls, x: 0, y: 0, 'font-size': size }, this.svg);
      t.textContent = text;
      const b = t.getBBox();
      t.remove();
      m = { x: b.x, y: b.y, w: b.width, h: b.height };
      this.sizes.set(key, m);
    }
    return m;
  }

  /** Draws a text whose box has its top left corner at (x, y). */
  text(cls, size, text, x, y, parent) {
    const m = this.measure(cls, size, text);
    const t = el('text', { class: cls, x: x - m.x, y: y - m.y, 'font-size': size }, parent);
    t.textContent = text;
    return t;
  }

  render() {
    if (!this.dirty || !this.box) return;
    const width = this.width;
    if (!width) return; // not laid out yet
    this.dirty = false;
    const [bx, by, bw, bh] = this.box;
    const u = bw / width; // view units per screen pixel
    const px = Object.fromEntries(Object.entries(PX).map(([k, v]) => [k, v * u]));
    const view = { x: bx, y: by, w: bw, h: bh };
    const svg = this.svg;
    svg.replaceChildren();
    const sel = this.robots.get(this.selected);
    const labels = []; // boxes of the labels placed
    const marks = []; // boxes of the marks drawn

    // The people's side, at the bottom.
    {
      const text = '▼ the people (−y)';
      const m = this.measure('person', px.person, text);
      const b = { x: bx + (bw - m.w) / 2, y: by + bh - m.h - px.pad, w: m.w, h: m.h };
      this.text('person', px.person, text, b.x, b.y, svg);
      labels.push(b);
    }

    // Each territory's box, holding its levels, their names and its own.
    const layout = this.territories.map((t) => {
      const ps = t.levels.map((l) => xy(l.position_m));
      const xs = ps.map((p) => p[0]);
      const ys = ps.map((p) => p[1]);
      const widest = Math.max(0, ...t.levels.map((l) => this.measure('name', px.levelName, l.name).w));
      const left = Math.min(...xs) - px.level;
      const right = Math.max(...xs) + px.level + px.gap + widest;
      return { t, ps, left, right, top: Math.min(...ys), bottom: Math.max(...ys) };
    });
    // The room of each: the view, and half the way to a neighbour beside it.
    for (const a of layout) {
      a.lo = bx + px.gap;
      a.hi = bx + bw - px.gap;
      for (const b of layout) {
        if (a === b || b.bottom < a.top - 4 * px.level || b.top > a.bottom + 4 * px.level) continue;
        if (b.left >= a.right) a.hi = Math.min(a.hi, (a.right + b.left) / 2 - px.gap);
        else if (b.right <= a.left) a.lo = Math.max(a.lo, (b.right + a.left) / 2 + px.gap);
      }
    }
    for (const a of layout) {
      const room = Math.max(0, a.hi - a.lo);
      // The name at its size, smaller if the room is short, else shortened.
      let size = px.territoryName;
      let name = a.t.name;
      let m = this.measure('tname', size, name);
      const inner = room - 2 * px.pad;
      if (m.w > inner) {
        size = Math.max(px.territoryNameMin, (size * inner) / m.w);
        m = this.measure('tname', size, name);
        while (m.w > inner && name.length > 1) {
          name = `${[...name].slice(0, -2).join('')}…`;
          m = this.measure('tname', size, name);
        }
      }
      const w = Math.min(room, Math.max(a.right - a.left, m.w) + 2 * px.pad);
      const centre = (a.left + a.right) / 2;
      const x = Math.min(Math.max(centre - w / 2, a.lo), a.hi - w);
      const y = a.top - px.level - px.gap - m.h - px.pad;
      const box = { x, y, w, h: a.bottom + px.level + px.pad - y };
      const rect = el('rect', {
        class: `territory${sel && sel.territory === a.t.name ? ' here' : ''}`,
        x: box.x, y: box.y, width: box.w, height: box.h, rx: 3 * px.gap,
      }, svg);
      rect.dataset.territory = a.t.name;
      const tname = this.text('tname', size, name, box.x + (box.w - m.w) / 2, box.y + px.pad, svg);
      tname.dataset.territory = a.t.name;
      if (name !== a.t.name) el('title', {}, tname).textContent = a.t.name;
      labels.push({ x: box.x + (box.w - m.w) / 2, y: box.y + px.pad, w: m.w, h: m.h });
      a.levels = a.t.levels.map((l, i) => {
        const [cx, cy] = a.ps[i];
        const c = el('circle', { class: `level${l.name === a.t.entry_level ? ' entry' : ''}`, cx, cy, r: px.level }, svg);
        c.dataset.territory = a.t.name;
        c.dataset.level = l.name;
        el('title', {}, c).textContent = `${a.t.name} / ${l.name}: send a goal`;
        c.addEventListener('click', () => this.onPick(a.t.name, l.name));
        marks.push({ x: cx - px.level, y: cy - px.level, w: 2 * px.level, h: 2 * px.level });
        return { l, cx, cy };
      });
    }

    // The selected robot's path and goal, then every robot.
    if (this.path.length > 1) {
      el('polyline', { class: 'path', points: this.path.map((q) => xy(q.p).join(',')).join(' ') }, svg);
    }
    const drawn = [];
    for (const [id, r] of this.robots) {
      const pos = r.state && r.state.pose && r.state.pose.position_m;
      if (!pos) continue;
      const [x, y] = xy(pos);
      if (id === this.selected) {
        const g = r.state.goal && r.state.goal.pose.position_m;
        if (g) {
          const [gx, gy] = xy(g);
          const k = px.goal;
          el('line', { class: 'goal-line', x1: x, y1: y, x2: gx, y2: gy }, svg);
          el('path', { class: 'goal-mark', d: `M${gx - k},${gy - k} L${gx + k},${gy + k} M${gx - k},${gy + k} L${gx + k},${gy - k}` }, svg);
          marks.push({ x: gx - k, y: gy - k, w: 2 * k, h: 2 * k });
        }
      }
      const half = (id === this.selected ? px.selected : px.robot) / 2;
      marks.push({ x: x - half, y: y - half, w: 2 * half, h: 2 * half });
      drawn.push({ id, r, x, y, half });
    }
    // The selected robot is drawn last, on top, and named first.
    drawn.sort((a, b) => (a.id === this.selected) - (b.id === this.selected));
    const names = svg.appendChild(document.createElementNS(SVG, 'g'));
    for (const d of drawn) {
      const classes = ['robot', d.r.online ? 'online' : '', d.id === this.selected ? 'selected' : '', d.r.state.emergency ? 'emergency' : ''];
      const rect = el('rect', { class: classes.join(' '), x: d.x - d.half, y: d.y - d.half, width: 2 * d.half, height: 2 * d.half, rx: px.gap }, svg);
      rect.dataset.robot = d.id;
    }
    svg.appendChild(names);

    // Level names: right of their mark if there is room there.
    for (const a of layout) {
      for (const { l, cx, cy } of a.levels) {
        const m = this.measure('name', px.levelName, l.name);
        const spot = this.place(m, { x: cx - px.level, y: cy - px.level, w: 2 * px.level, h: 2 * px.level }, px, view, labels, marks, 1);
        this.text('name', px.levelName, l.name, spot.box.x, spot.box.y, svg);
        labels.push(spot.box);
      }
    }
    // Robot names, the selected robot's first; each where it was if still free.
    for (const d of [...drawn].reverse()) {
      const m = this.measure('rname', px.robotName, d.id);
      const mark = { x: d.x - d.half, y: d.y - d.half, w: 2 * d.half, h: 2 * d.half };
      const spot = this.place(m, mark, px, view, labels, marks, 4, this.spots.get(d.id));
      this.spots.set(d.id, spot.key);
      if (spot.far) {
        // A leader from the mark to its name.
        const tx = Math.min(Math.max(d.x, spot.box.x), spot.box.x + spot.box.w);
        const ty = Math.min(Math.max(d.y, spot.box.y), spot.box.y + spot.box.h);
        el('line', { class: 'leader', x1: d.x, y1: d.y, x2: tx, y2: ty }, names);
      }
      const t = this.text('rname', px.robotName, d.id, spot.box.x, spot.box.y, names);
      t.dataset.robot = d.id;
      labels.push(spot.box);
    }
  }

  /**
   * Where a label of size `m` goes around `mark`: the first of the places
   * around it, ring after ring, inside the view and clear of every label
   * placed (and of every mark, if such a place exists). `prefer` is tried
   * first (the place it had last time).
   */
  place(m, mark, px, view, labels, marks, rings, prefer) {
    const spots = [];
    for (let ring = 0; ring < rings; ring++) {
      const d = px.gap + ring * (m.h + px.gap);
      const left = mark.x - d - m.w;
      const right = mark.x + mark.w + d;
      const above = mark.y - d - m.h;
      const below = mark.y + mark.h + d;
      const midX = mark.x + (mark.w - m.w) / 2;
      const midY = mark.y + (mark.h - m.h) / 2;
      for (const [name, x, y] of [
        ['right', right, midY], ['left', left, midY], ['above', midX, above], ['below', midX, below],
        ['above right', right, above], ['below right', right, below], ['above left', left, above], ['below left', left, below],
      ]) {
        spots.push({ key: `${ring} ${name}`, far: ring > 0, box: { x, y, w: m.w, h: m.h } });
      }
    }
    const order = prefer ? [...spots.filter((s) => s.key === prefer), ...spots] : spots;
    const free = (s, avoidMarks) => holds(view, s.box)
      && !labels.some((b) => hits(s.box, b, px.gap))
      && !(avoidMarks && marks.some((b) => b !== mark && hits(s.box, b)));
    return order.find((s) => free(s, true)) || order.find((s) => free(s, false)) || spots[0];
  }
}
