// The configuration editor, built from the schema the gateway serves: the
// JSON Schema of GET /api/v1/config is `components.schemas.SharedConfig` of
// /api/v1/openapi.json, and every field shown here takes its name, its label
// (the property's description, which gives its unit as the name's suffix
// does) and its range from there; nothing of the configuration is written
// in this file but which sections are edited. A value is checked against its
// bounds before it is sent; an edit is saved as a merge patch with If-Match,
// and the API's 422 (which names the field) is shown beside the field.

import { ApiProblem, getJSON, write } from './api.js';

/** The sections edited, by dotted path in the configuration. */
const SECTIONS = ['node.recognition', 'workspace.territories'];

let schemaRead = null;

/** The configuration's schema, read once from the OpenAPI document. */
function configSchema() {
  schemaRead ??= getJSON('/api/v1/openapi.json').then(({ body }) => {
    const root = body.components?.schemas?.SharedConfig;
    if (!root) throw new Error('the OpenAPI document has no SharedConfig schema');
    return { doc: body, root };
  });
  schemaRead.catch(() => { schemaRead = null; }); // asked again on reload
  return schemaRead;
}

/** A schema with its `$ref` followed (the document is inline, but may not stay so). */
function deref(doc, s) {
  for (let i = 0; s && s.$ref && i < 32; i++) {
    s = s.$ref.replace(/^#\//, '').split('/').reduce((o, k) => (o == null ? undefined : o[k.replaceAll('~1', '/').replaceAll('~0', '~')]), doc);
  }
  return s;
}

// ---- paths: `a.b[2].c` <-> ['a', 'b', 2, 'c']

function keys(path) {
  return path.split('.').flatMap((part) => {
    const [name, ...idx] = part.split('[');
    return [name, ...idx.map((i) => Number(i.replace(']', '')))];
  });
}

function get(doc, path) {
  return keys(path).reduce((o, k) => (o == null ? undefined : o[k]), doc);
}

function set(doc, path, value) {
  const ks = keys(path);
  let o = doc;
  for (const k of ks.slice(0, -1)) o = o[k] ??= {};
  o[ks[ks.length - 1]] = value;
}

// ---- what a schema node is, and its range

const isNumber = (s) => s && (s.type === 'number' || s.type === 'integer');

/** 'number', 'vector', 'text', 'object', 'list', or null: not edited here. */
function kindOf(doc, s) {
  s = deref(doc, s);
  if (!s) return null;
  if (isNumber(s)) return 'number';
  if (s.type === 'string') return 'text';
  if (s.type === 'object' && s.properties) return 'object';
  if (s.type === 'array') {
    const items = deref(doc, s.items);
    if (isNumber(items) && Number.isInteger(s.minItems) && s.minItems === s.maxItems) return 'vector';
    // A list of objects, when every field of its items can be edited
    // (not the stroke templates: polylines).
    if (kindOf(doc, items) === 'object' && editable(doc, items)) return 'list';
  }
  return null;
}

function editable(doc, object) {
  return Object.values(object.properties).every((p) => kindOf(doc, p) !== null);
}

/** The bounds of a number's schema (OpenAPI 3.1, or 3.0's boolean flags). */
function bounds(s) {
  const b = { lo: -Infinity, loOpen: true, hi: Infinity, hiOpen: true, integer: s.type === 'integer' };
  if (typeof s.exclusiveMinimum === 'number') Object.assign(b, { lo: s.exclusiveMinimum, loOpen: true });
  else if (typeof s.minimum === 'number') Object.assign(b, { lo: s.minimum, loOpen: s.exclusiveMinimum === true });
  if (typeof s.exclusiveMaximum === 'number') Object.assign(b, { hi: s.exclusiveMaximum, hiOpen: true });
  else if (typeof s.maximum === 'number') Object.assign(b, { hi: s.maximum, hiOpen: s.exclusiveMaximum === true });
  return b;
}

const num = (v) => (v === Infinity ? '∞' : v === -Infinity ? '−∞' : String(v));

/** `(0, 150]`, `[-2, 2]`, ... */
function interval(b) {
  return `${b.loOpen ? '(' : '['}${num(b.lo)}, ${num(b.hi)}${b.hiOpen ? ')' : ']'}`;
}

/** What a number breaks of its bounds, in words; null when it is within them. */
function breaks(b, v) {
  if (!Number.isFinite(v)) return 'must be a finite number';
  if (b.integer && !Number.isInteger(v)) return `must be a whole number, got ${v}`;
  if (b.loOpen ? v <= b.lo : v < b.lo) return `must be ${b.loOpen ? 'above' : 'at least'} ${num(b.lo)}, got ${v} (range ${interval(b)})`;
  if (b.hiOpen ? v >= b.hi : v > b.hi) return `must be ${b.hiOpen ? 'below' : 'at most'} ${num(b.hi)}, got ${v} (range ${interval(b)})`;
  return null;
}

/** The range shown beside a field. */
function rangeText(doc, kind, s) {
  if (kind === 'number') return interval(bounds(s));
  if (kind === 'vector') return `${s.minItems} numbers, each in ${interval(bounds(deref(doc, s.items)))}`;
  if (kind === 'text') {
    if (s.enum) return `one of ${s.enum.join(', ')}`;
    const lo = s.minLength ?? 0;
    return s.maxLength !== undefined ? `${lo} to ${s.maxLength} characters` : `at least ${lo} characters`;
  }
  return '';
}

const show = (v) => (Array.isArray(v) ? v.join(', ') : v == null ? '' : String(v));

/** The value of a field's text, checked against its schema; throws the problem in words. */
function parse(doc, kind, s, text) {
  const t = text.trim();
  if (kind === 'number') {
    if (t === '') throw new Error('a number is needed');
    const v = Number(t);
    if (Number.isNaN(v)) throw new Error(`"${t}" is not a number`);
    const problem = breaks(bounds(s), v);
    if (problem) throw new Error(problem);
    return v;
  }
  if (kind === 'vector') {
    const parts = t.split(/[\s,]+/).filter(Boolean);
    if (parts.length !== s.minItems) throw new Error(`${s.minItems} numbers separated by commas are needed, got ${parts.length}`);
    const b = bounds(deref(doc, s.items));
    return parts.map((p, i) => {
      const v = Number(p);
      if (Number.isNaN(v)) throw new Error(`number ${i + 1}, "${p}", is not a number`);
      const problem = breaks(b, v);
      if (problem) throw new Error(`number ${i + 1} ${problem}`);
      return v;
    });
  }
  // Text: kept as typed, within its length and its choices.
  const n = [...text].length;
  if (s.enum && !s.enum.includes(text)) throw new Error(`must be one of ${s.enum.join(', ')}`);
  if (n < (s.minLength ?? 0) || (s.maxLength !== undefined && n > s.maxLength)) {
    throw new Error(`must have ${rangeText(doc, kind, s)}, has ${n}`);
  }
  return text;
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
    this.inputs = new Map(); // path -> { input, kind, schema }
    form.addEventListener('submit', (e) => { e.preventDefault(); this.save(); });
    form.addEventListener('input', () => { this.dirty = true; });
    reload.addEventListener('click', () => this.onReload && this.onReload());
  }

  /** A configuration read from the API; kept while the person is editing. */
  async load(doc, etag, force = false) {
    if (this.dirty && !force) {
      this.note('the configuration changed elsewhere: reload to see it (your edit is kept)', 'error');
      return;
    }
    let schema;
    try {
      schema = await configSchema();
    } catch (e) {
      this.note(`the configuration's schema could not be read (${e.message}): reload to try again`, 'error');
      return;
    }
    this.schema = schema;
    this.doc = doc;
    this.etag = etag;
    this.dirty = false;
    this.version.textContent = etag ? `(version ${etag.replaceAll('"', '')})` : '';
    this.build();
    if (force) this.note('', '');
  }

  /** The schema of a dotted path of the configuration, or undefined. */
  schemaAt(path) {
    const { doc, root } = this.schema;
    return keys(path).reduce((s, k) => {
      s = deref(doc, s);
      if (!s) return undefined;
      return typeof k === 'number' ? s.items : s.properties?.[k];
    }, root);
  }

  build() {
    this.inputs = new Map();
    const groups = [];
    for (const path of SECTIONS) {
      const s = this.schemaAt(path);
      const kind = kindOf(this.schema.doc, s);
      if (kind !== 'object' && kind !== 'list') continue;
      groups.push(this.group(path, deref(this.schema.doc, s), kind));
    }
    this.fields.replaceChildren(...groups);
  }

  /** A fieldset for an object or a list, with a slot for problems about it as a whole. */
  group(path, s, kind, title = s.description || keys(path).pop()) {
    const set = document.createElement('fieldset');
    set.dataset.path = path;
    set.className = `group ${kind}`;
    const legend = document.createElement('legend');
    legend.textContent = title;
    const problem = document.createElement('p');
    problem.className = 'section-problem';
    problem.setAttribute('aria-live', 'polite');
    set.append(legend, problem);
    const doc = this.schema.doc;
    if (kind === 'list') {
      const name = keys(path).pop();
      (get(this.doc, path) || []).forEach((_, i) => {
        set.append(this.group(`${path}[${i}]`, deref(doc, s.items), 'object', `${name}[${i}]`));
      });
      return set;
    }
    // The values first, then the sections inside.
    const entries = Object.entries(s.properties).map(([k, p]) => [k, deref(doc, p), kindOf(doc, p)]);
    const grid = document.createElement('div');
    grid.className = 'config-fields';
    for (const [k, p, kd] of entries) {
      if (kd === 'number' || kd === 'vector' || kd === 'text') {
        const value = get(this.doc, `${path}.${k}`);
        if (value !== undefined) grid.append(this.field(`${path}.${k}`, k, p, kd, value));
      }
    }
    if (grid.children.length) set.append(grid);
    for (const [k, p, kd] of entries) {
      if (kd === 'object' || kd === 'list') set.append(this.group(`${path}.${k}`, p, kd));
    }
    return set;
  }

  /** One value: its label and name, the input, its range, and a slot for its problem. */
  field(path, key, s, kind, value) {
    const wrap = document.createElement('label');
    wrap.className = 'field';
    wrap.dataset.path = path;
    const head = document.createElement('span');
    head.className = 'head';
    const label = document.createElement('span');
    label.className = 'label';
    label.textContent = s.description || key;
    head.append(label);
    if (s.description) {
      const name = document.createElement('code');
      name.className = 'key';
      name.textContent = key;
      head.append(' ', name);
    }
    const row = document.createElement('span');
    row.className = 'entry';
    let input;
    if (kind === 'text' && s.enum) {
      input = document.createElement('select');
      input.append(...s.enum.map((v) => new Option(v, v)));
    } else {
      input = document.createElement('input');
      input.inputMode = kind === 'text' ? 'text' : kind === 'number' && s.type === 'integer' ? 'numeric' : 'decimal';
      input.autocomplete = 'off';
    }
    input.value = show(value);
    input.dataset.path = path;
    input.dataset.initial = input.value;
    input.name = path;
    const range = document.createElement('span');
    range.className = 'range';
    range.textContent = rangeText(this.schema.doc, kind, s);
    row.append(input, range);
    const problem = document.createElement('span');
    problem.className = 'problem';
    problem.setAttribute('aria-live', 'polite');
    wrap.append(head, row, problem);
    this.inputs.set(path, { input, kind, schema: s });
    return wrap;
  }

  clearProblems() {
    for (const e of this.form.querySelectorAll('.problem, .section-problem')) e.textContent = '';
    for (const e of this.form.querySelectorAll('.invalid')) e.classList.remove('invalid');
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
    const holder = this.form.querySelector(`.field[data-path="${CSS.escape(match)}"], fieldset[data-path="${CSS.escape(match)}"]`);
    const input = holder.classList.contains('field') ? holder.querySelector('input, select') : null;
    const slot = holder.querySelector(':scope > .problem, :scope > .section-problem');
    if (input) input.classList.add('invalid');
    if (slot) slot.textContent = text;
    (input || holder).scrollIntoView({ block: 'nearest' });
    return true;
  }

  /**
   * The merge patch of what was edited, every value checked against its
   * schema first; null when one is not valid (each is marked).
   */
  patch() {
    const next = structuredClone(this.doc);
    const changed = [];
    let bad = false;
    for (const [path, { input, kind, schema }] of this.inputs) {
      if (input.value === input.dataset.initial) continue;
      try {
        set(next, path, parse(this.schema.doc, kind, schema, input.value));
        changed.push(path);
      } catch (e) {
        bad = true;
        input.classList.add('invalid');
        input.closest('.field').querySelector('.problem').textContent = e.message;
      }
    }
    if (bad) return null;
    // A merge patch replaces a list whole: an edit inside one sends it all.
    const patch = {};
    for (const path of changed) {
      const list = path.indexOf('[');
      const at = list < 0 ? path : path.slice(0, list);
      set(patch, at, get(next, at));
    }
    return patch;
  }

  async save() {
    this.clearProblems();
    if (!this.schema) {
      this.note('not saved: the form is not loaded', 'error');
      return;
    }
    const patch = this.patch();
    if (!patch) {
      this.note('not saved: fix the marked fields', 'error');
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
