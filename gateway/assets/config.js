// The configuration editor: thresholds, the gesture area and the
// territories of GET /api/v1/config, saved as a merge patch with If-Match;
// the API's 422 names the invalid field and its message is shown beside it.

import { ApiProblem, write } from './api.js';

/** The scalar and vector fields edited, by dotted path. */
const FIELDS = [
  ['Thresholds', [
    ['node.recognition.emergency_force_n', 'emergency force F_th (N)'],
    ['node.recognition.emergency_force_rate_n_per_s', 'emergency rate dF_th (N/s)'],
    ['node.recognition.contact_threshold_n', 'touch starts above (N)'],
    ['node.recognition.release_threshold_n', 'touch ends below (N)'],
    ['node.recognition.command_force_n', 'command force (N)'],
  ]],
  ['Gesture area and following', [
    ['node.recognition.definite_area.center_m', 'gesture area centre x, y, z (m)'],
    ['node.recognition.definite_area.radius_m', 'gesture area radius (m)'],
    ['node.recognition.stroke.min_length_m', 'shortest stroke (m)'],
    ['node.recognition.following.gain_mps_per_n', 'following gain (m/s per N)'],
    ['node.recognition.following.max_speed_mps', 'following top speed (m/s)'],
  ]],
];

function get(doc, path) {
  return path.split('.').reduce((o, k) => (o == null ? undefined : o[k]), doc);
}

function set(doc, path, value) {
  const keys = path.split('.');
  let o = doc;
  for (const k of keys.slice(0, -1)) o = o[k] ??= {};
  o[keys[keys.length - 1]] = value;
}

const show = (v) => (Array.isArray(v) ? v.join(', ') : String(v));

function parse(text, like) {
  if (Array.isArray(like)) {
    const parts = text.split(',').map((s) => Number(s.trim()));
    if (parts.length !== like.length || parts.some((n) => !Number.isFinite(n))) {
      throw new Error(`${like.length} numbers separated by commas`);
    }
    return parts;
  }
  if (typeof like === 'number') {
    const n = Number(text.trim());
    if (text.trim() === '' || !Number.isFinite(n)) throw new Error('a number');
    return n;
  }
  return text.trim();
}

export class ConfigEditor {
  constructor({ form, fields, message, version, reload, onSaved }) {
    this.form = form;
    this.fields = fields;
    this.message = message;
    this.version = version;
    this.onSaved = onSaved;
    this.doc = null;
    this.etag = null;
    fields.classList.add('config-fields-root');
    form.addEventListener('submit', (e) => { e.preventDefault(); this.save(); });
    form.addEventListener('input', () => { this.dirty = true; });
    reload.addEventListener('click', () => this.onReload && this.onReload());
  }

  /** A configuration read from the API; kept while the person is editing. */
  load(doc, etag, force = false) {
    if (this.dirty && !force) {
      this.note('the configuration changed elsewhere: reload to see it (your edit is kept)', 'error');
      return;
    }
    this.doc = doc;
    this.etag = etag;
    this.dirty = false;
    this.version.textContent = etag ? `(version ${etag.replaceAll('"', '')})` : '';
    this.build();
  }

  input(path, label, value, parent) {
    const wrap = document.createElement('label');
    wrap.className = 'field';
    wrap.dataset.path = path;
    const span = document.createElement('span');
    span.textContent = label;
    const input = document.createElement('input');
    input.value = show(value);
    input.dataset.path = path;
    input.dataset.initial = input.value;
    input.name = path;
    input.inputMode = Array.isArray(value) || typeof value === 'number' ? 'decimal' : 'text';
    const problem = document.createElement('span');
    problem.className = 'problem';
    problem.setAttribute('aria-live', 'polite');
    wrap.append(span, input, problem);
    parent.appendChild(wrap);
    return input;
  }

  build() {
    const root = this.fields;
    root.replaceChildren();
    this.inputs = new Map();
    this.likes = new Map();
    for (const [title, fields] of FIELDS) {
      const group = document.createElement('fieldset');
      const legend = document.createElement('legend');
      legend.textContent = title;
      const grid = document.createElement('div');
      grid.className = 'config-fields';
      group.append(legend, grid);
      for (const [path, label] of fields) {
        const v = get(this.doc, path);
        if (v === undefined) continue;
        this.inputs.set(path, this.input(path, label, v, grid));
        this.likes.set(path, v);
      }
      root.appendChild(group);
    }
    // The territories, each level's position.
    const terr = document.createElement('fieldset');
    terr.dataset.path = 'workspace.territories';
    const legend = document.createElement('legend');
    legend.textContent = 'Territories (left-right order by x; levels from far to near)';
    const problem = document.createElement('p');
    problem.className = 'section-problem';
    terr.append(legend, problem);
    (this.doc.workspace.territories || []).forEach((t, i) => {
      const grid = document.createElement('div');
      grid.className = 'config-fields territory-fields';
      const base = `workspace.territories[${i}]`;
      this.inputs.set(`${base}.name`, this.input(`${base}.name`, `territory ${i + 1} name`, t.name, grid));
      this.inputs.set(`${base}.entry_level`, this.input(`${base}.entry_level`, 'entry level', t.entry_level, grid));
      t.levels.forEach((l, j) => {
        const p = `${base}.levels[${j}]`;
        this.inputs.set(`${p}.name`, this.input(`${p}.name`, `level ${j + 1} name`, l.name, grid));
        this.inputs.set(`${p}.position_m`, this.input(`${p}.position_m`, `${l.name}: position x, y, z (m)`, l.position_m, grid));
      });
      terr.appendChild(grid);
    });
    root.appendChild(terr);
  }

  clearProblems() {
    for (const e of this.form.querySelectorAll('.problem, .section-problem')) e.textContent = '';
    for (const e of this.form.querySelectorAll('input.invalid')) e.classList.remove('invalid');
  }

  /** Shows a message next to the field it is about (or its section). */
  problemAt(field, text) {
    // The longest edited path that the field starts with, or that starts with it.
    const paths = [...this.form.querySelectorAll('[data-path]')].map((e) => e.dataset.path);
    const dotted = (p) => p.replace(/\[(\d+)\]/g, '.$1');
    const f = dotted(field);
    const match = paths
      .filter((p) => f === dotted(p) || f.startsWith(`${dotted(p)}.`) || f.startsWith(`${dotted(p)}[`))
      .sort((a, b) => b.length - a.length)[0];
    if (!match) return false;
    const holder = this.form.querySelector(`[data-path="${CSS.escape(match)}"]`);
    const input = holder.tagName === 'INPUT' ? holder : holder.querySelector(':scope > input');
    const slot = holder.tagName === 'INPUT' ? holder.parentElement.querySelector('.problem') : holder.querySelector(':scope > .problem, :scope > .section-problem');
    if (input) input.classList.add('invalid');
    if (slot) slot.textContent = text;
    (input || holder).scrollIntoView({ block: 'nearest' });
    return true;
  }

  /** The merge patch of what was edited; throws on a field that does not parse. */
  patch() {
    const patch = {};
    let territories = false;
    let bad = false;
    const next = structuredClone(this.doc.workspace.territories);
    for (const [path, input] of this.inputs) {
      if (input.value === input.dataset.initial) continue;
      try {
        if (path.startsWith('workspace.territories[')) {
          territories = true;
          const [, i, rest] = path.match(/^workspace\.territories\[(\d+)\]\.(.*)$/);
          const lv = rest.match(/^levels\[(\d+)\]\.(.*)$/);
          const target = lv ? next[Number(i)].levels[Number(lv[1])] : next[Number(i)];
          const key = lv ? lv[2] : rest;
          target[key] = parse(input.value, target[key]);
        } else {
          set(patch, path, parse(input.value, this.likes.get(path)));
        }
      } catch (e) {
        bad = true;
        input.classList.add('invalid');
        input.parentElement.querySelector('.problem').textContent = `expected ${e.message}`;
      }
    }
    if (bad) return null;
    if (territories) patch.workspace = { territories: next };
    return patch;
  }

  async save() {
    this.clearProblems();
    const patch = this.patch();
    if (!patch) {
      this.note('fix the marked fields', 'error');
      return;
    }
    if (Object.keys(patch).length === 0) {
      this.note('nothing changed', '');
      return;
    }
    this.note('saving…', '');
    try {
      const { body, etag } = await write('PATCH', '/api/v1/config', patch, { 'if-match': this.etag });
      const acks = Object.entries(body.acknowledged || {});
      const refused = acks.filter(([, r]) => !r.accepted);
      this.dirty = false;
      this.note(
        `saved as version ${body.version}; ` +
          (acks.length ? `${acks.length - refused.length} of ${acks.length} robots applied it` : 'no robot online') +
          refused.map(([id, r]) => `; ${id}: ${r.reason}`).join(''),
        refused.length ? 'error' : 'ok',
      );
      this.etag = etag;
      if (this.onSaved) this.onSaved();
    } catch (e) {
      if (!(e instanceof ApiProblem)) throw e;
      if (e.status === 422) {
        const field = e.problem.field || (e.problem.detail || '').split(':')[0];
        // The detail repeats the field ("field: field: message"): shown once.
        let text = e.problem.detail || '';
        while (field && text.startsWith(`${field}: `)) text = text.slice(field.length + 2);
        const placed = this.problemAt(field, text);
        this.note(placed ? 'not saved: see the marked field' : `not saved: ${e.problem.detail}`, 'error');
      } else if (e.status === 412) {
        this.note('not saved: someone changed the configuration meanwhile; reload and edit again', 'error');
      } else {
        this.note(`not saved: ${e.message}`, 'error');
      }
    }
  }

  note(text, kind) {
    this.message.textContent = text;
    this.message.className = `msg ${kind}`;
  }
}
