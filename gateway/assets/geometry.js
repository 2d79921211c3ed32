// The shell from the configuration (node.armor.surfaces): an intersection
// of boxes, half-spaces, spheres and infinite cylinders (paper eq. 6), in
// the armor frame (REP 103: x right, y away from the person, z up), metres.
// Only what the views need: inside tests, the silhouettes seen from above
// and from the front, and the surface point under the mouse.

const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
const sub = (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
const add = (a, b) => [a[0] + b[0], a[1] + b[1], a[2] + b[2]];
const scale = (a, k) => [a[0] * k, a[1] * k, a[2] * k];
const norm = (a) => Math.sqrt(dot(a, a));
const unit = (a) => { const n = norm(a); return n > 0 ? scale(a, 1 / n) : a; };
const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];

export { dot, sub, add, scale, norm, unit, cross };

/** Which plane each view shows: the armor axes drawn right and up. */
export const VIEWS = {
  top: { right: 0, up: 1, depth: 2, toward: +1 }, // seen from +z
  side: { right: 0, up: 2, depth: 1, toward: -1 }, // seen from -y: the person's side
};

function insideOne(s, p, eps) {
  switch (s.kind) {
    case 'box':
      return [0, 1, 2].every((i) => p[i] >= s.min_m[i] - eps && p[i] <= s.max_m[i] + eps);
    case 'plane':
      return dot(unit(s.normal), p) <= s.offset_m + eps;
    case 'sphere':
      return norm(sub(p, s.center_m)) <= s.radius_m + eps;
    case 'cylinder': {
      const a = unit(s.axis);
      const d = sub(p, s.point_m);
      const radial = sub(d, scale(a, dot(d, a)));
      return norm(radial) <= s.radius_m + eps;
    }
    default:
      return true;
  }
}

export class Shell {
  constructor(armor) {
    this.surfaces = armor.surfaces || [];
    this.interior = armor.center_of_mass_m || [0, 0, 0];
    // A bounding box: the boxes' and spheres', else half a metre around.
    let lo = [-0.5, -0.5, -0.5].map((v, i) => v + this.interior[i]);
    let hi = [0.5, 0.5, 0.5].map((v, i) => v + this.interior[i]);
    for (const s of this.surfaces) {
      if (s.kind === 'box') {
        lo = lo.map((v, i) => Math.max(v, s.min_m[i]));
        hi = hi.map((v, i) => Math.min(v, s.max_m[i]));
      } else if (s.kind === 'sphere') {
        lo = lo.map((v, i) => Math.max(v, s.center_m[i] - s.radius_m));
        hi = hi.map((v, i) => Math.min(v, s.center_m[i] + s.radius_m));
      }
    }
    this.lo = lo;
    this.hi = hi;
    this.outlines = { top: this.silhouette('top'), side: this.silhouette('side') };
  }

  inside(p, eps = 1e-7) {
    return this.surfaces.every((s) => insideOne(s, p, eps));
  }

  point(view, a, b, depth) {
    const v = VIEWS[view];
    const p = [0, 0, 0];
    p[v.right] = a;
    p[v.up] = b;
    p[v.depth] = depth;
    return p;
  }

  /** The depth range of the shell along the view's line of sight at (a, b), or null. */
  column(view, a, b, steps = 48, exact = true) {
    const d = VIEWS[view].depth;
    const lo = this.lo[d];
    const hi = this.hi[d];
    let first = null;
    let last = null;
    for (let k = 0; k <= steps; k++) {
      const t = lo + ((hi - lo) * k) / steps;
      if (this.inside(this.point(view, a, b, t))) {
        if (first === null) first = t;
        last = t;
      }
    }
    if (first === null) return null;
    if (!exact) return [first, last];
    const refine = (inside, outside) => {
      for (let i = 0; i < 30; i++) {
        const m = (inside + outside) / 2;
        if (this.inside(this.point(view, a, b, m))) inside = m; else outside = m;
      }
      return inside;
    };
    const step = (hi - lo) / steps;
    return [refine(first, first - step), refine(last, last + step)];
  }

  /**
   * The surface point the viewer sees at (a, b): the top of the shell from
   * above, its front face from the front. Null off the shell.
   */
  surfaceAt(view, a, b) {
    const c = this.column(view, a, b);
    if (!c) return null;
    const v = VIEWS[view];
    return this.point(view, a, b, v.toward > 0 ? c[1] : c[0]);
  }

  /** The silhouette as a polygon of (a, b) in the view's plane. */
  silhouette(view, n = 96) {
    const v = VIEWS[view];
    const ca = this.interior[v.right];
    const cb = this.interior[v.up];
    const reach = Math.hypot(this.hi[v.right] - this.lo[v.right], this.hi[v.up] - this.lo[v.up]) + 0.01;
    const any = (a, b) => this.column(view, a, b, 24, false) !== null;
    const out = [];
    for (let k = 0; k < n; k++) {
      const th = (2 * Math.PI * k) / n;
      const [ux, uy] = [Math.cos(th), Math.sin(th)];
      let inR = 0;
      let outR = reach;
      for (let i = 0; i < 24; i++) {
        const m = (inR + outR) / 2;
        if (any(ca + ux * m, cb + uy * m)) inR = m; else outR = m;
      }
      out.push([ca + ux * inR, cb + uy * inR]);
    }
    return out;
  }

  /**
   * Where a push along `dir` through the interior point `p` enters the
   * shell: the surface point behind p, against the push.
   */
  entry(p, dir) {
    const d = unit(dir);
    if (!this.inside(p)) return null;
    let inS = 0;
    let outS = 1.5;
    for (let i = 0; i < 40; i++) {
      const m = (inS + outS) / 2;
      if (this.inside(sub(p, scale(d, m)))) inS = m; else outS = m;
    }
    return sub(p, scale(d, inS));
  }

  /** The midpoint of the shell's depth along the view's line of sight at (a, b). */
  middle(view, a, b) {
    const c = this.column(view, a, b);
    return c ? this.point(view, a, b, (c[0] + c[1]) / 2) : null;
  }
}

/** Points of the gesture area's rim (a disc), armor frame. */
export function areaRim(area, n = 64) {
  const nrm = unit(area.normal);
  const u = unit(sub(area.u_axis, scale(nrm, dot(area.u_axis, nrm))));
  const v = cross(nrm, u);
  const out = [];
  for (let k = 0; k < n; k++) {
    const th = (2 * Math.PI * k) / n;
    out.push(add(area.center_m, add(scale(u, area.radius_m * Math.cos(th)), scale(v, area.radius_m * Math.sin(th)))));
  }
  return out;
}
