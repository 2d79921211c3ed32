// The workstation dashboard: wires the API, the two event streams and the
// views together. State comes from REST at start, then live from
// /api/v1/events/stream (every robot's history events) and
// /api/v1/robots/{id}/live (the selected robot's force, contacts, pose).

import * as api from './api.js';
import { Shell } from './geometry.js';
import { ShellViews } from './shell.js';
import { Plots } from './plots.js';
import { WorkspaceView } from './workspace.js';
import { ConfigEditor } from './config.js';
import { Teacher } from './teach.js';

const $ = (id) => document.getElementById(id);
const LOG_MAX = 200;
const POLL_MS = 1000; // other robots' positions; presence and places are pushed
const ROLE_POLL_MS = 1000; // whether this gateway is the cell's active one (its /readyz)

const app = {
  config: null,
  robots: new Map(),
  selected: null,
  live: null,
  emergencies: new Map(), // robot -> { cause, detail, since_s }
  emergencyAt: new Map(), // robot -> time of its last emergency or reset event
  stats: { frames: [], renders: [], liveDelays: [], eventDelays: [], samples: 0, events: 0 },
};

// Errors are kept for the browser test and shown in the console.
window.dashboardErrors = [];
window.addEventListener('error', (e) => window.dashboardErrors.push(String(e.message)));
window.addEventListener('unhandledrejection', (e) => window.dashboardErrors.push(String(e.reason)));

const shell = new ShellViews({
  top: $('top-view'),
  side: $('side-view'),
  readout: $('contact-readout'),
  slap: $('slap-mode'),
  message: $('touch-msg'),
  onTouch: (t) => {
    if (!app.selected) throw new Error('no robot selected');
    return api.touch(app.selected, t);
  },
});
const plots = new Plots({ force: $('plot-force'), rate: $('plot-rate'), contact: $('plot-contact') });
const teacher = new Teacher({
  list: $('gesture-list'),
  form: $('teach-form'),
  name: $('teach-name'),
  territory: $('teach-territory'),
  level: $('teach-level'),
  start: $('teach-start'),
  cancel: $('teach-cancel'),
  message: $('teach-msg'),
  robot: () => app.selected,
});
const workspace = new WorkspaceView($('workspace-view'), (territory, level) => {
  $('goal-territory').value = territory;
  fillLevels();
  $('goal-level').value = level;
});
const editor = new ConfigEditor({
  form: $('config-form'),
  fields: $('config-fields'),
  message: $('config-msg'),
  version: $('config-version'),
  reload: $('config-reload'),
});
editor.onReload = () => loadConfig(true);

// ---- configuration: the shell, the gesture area, thresholds, territories

async function loadConfig(force = false) {
  const { body, etag } = await api.getJSON('/api/v1/config');
  app.config = body;
  shell.geometry(new Shell(body.node.armor), body.node.recognition.definite_area);
  plots.setThresholds(body.node.recognition);
  workspace.setWorkspace(body.workspace);
  teacher.setWorkspace(body.workspace);
  fillTerritories();
  await editor.load(body, etag, force);
  await teacher.refresh();
}

function fillTerritories() {
  const sel = $('goal-territory');
  const keep = sel.value;
  sel.replaceChildren(...app.config.workspace.territories.map((t) => new Option(t.name, t.name)));
  if ([...sel.options].some((o) => o.value === keep)) sel.value = keep;
  fillLevels();
}

function fillLevels() {
  const t = app.config.workspace.territories.find((x) => x.name === $('goal-territory').value);
  const sel = $('goal-level');
  const keep = sel.value;
  // A taught level says who taught it and when.
  const label = (l) => (l.taught ? `${l.name} (taught by ${l.taught.by}, ${clock(l.taught.at_s)})` : l.name);
  sel.replaceChildren(...(t ? t.levels : []).map((l) => new Option(label(l), l.name)));
  if ([...sel.options].some((o) => o.value === keep)) sel.value = keep;
  else if (t) sel.value = t.entry_level;
  $('place-territories').replaceChildren(...app.config.workspace.territories.map((x) => new Option(x.name)));
}
$('goal-territory').addEventListener('change', fillLevels);

// ---- robots

async function loadRobots() {
  const { body } = await api.getJSON('/api/v1/robots');
  for (const r of body.robots) {
    const old = app.robots.get(r.id);
    // The live stream is fresher for the selected robot's pose.
    if (old && r.id === app.selected && old.state && r.state && old.state.header_t > r.state.stamp_s) {
      r.state.pose = old.state.pose;
      r.state.header_t = old.state.header_t;
    }
    app.robots.set(r.id, r);
    // A state older than the last emergency or reset event is stale on that.
    if (r.state && r.state.stamp_s > (app.emergencyAt.get(r.id) ?? 0) + 0.2) {
      if (r.state.emergency) app.emergencies.set(r.id, r.state.emergency);
      else app.emergencies.delete(r.id);
    }
  }
  if (!app.selected || !app.robots.has(app.selected)) {
    const wanted = decodeURIComponent(location.hash.replace(/^#robot=/, ''));
    const first = app.robots.has(wanted) ? wanted : [...app.robots.keys()][0];
    if (first) select(first);
  }
  robotsChanged();
}

function robotsChanged() {
  const nav = $('robots');
  const ids = [...app.robots.keys()];
  // Rebuilt only when the set changes; otherwise updated in place.
  if (nav.dataset.ids !== ids.join('\n')) {
    nav.dataset.ids = ids.join('\n');
    nav.replaceChildren(...ids.map((id) => {
      const b = document.createElement('button');
      b.type = 'button';
      b.dataset.robot = id;
      b.innerHTML = '<span class="dot"></span><span class="id"></span><span class="where"></span>';
      b.querySelector('.id').textContent = id;
      b.addEventListener('click', () => select(id));
      return b;
    }));
  }
  for (const b of nav.children) {
    const r = app.robots.get(b.dataset.robot);
    b.classList.toggle('online', r.online);
    b.classList.toggle('emergency', app.emergencies.has(r.id));
    const health = r.online ? r.state?.health : null;
    b.classList.toggle('sensor-warn', health?.level === 'warn');
    b.classList.toggle('sensor-error', health?.level === 'error');
    b.setAttribute('aria-pressed', String(r.id === app.selected));
    b.title = `${r.id}: ${r.online ? 'online' : 'offline'}` + (health && health.level !== 'ok' ? `; sensors ${health.level}: ${health.message}` : '');
    b.querySelector('.where').textContent = r.territory ? `${r.territory} · ${r.level}` : '';
  }
  const r = app.robots.get(app.selected);
  if (r) {
    $('robot-name').textContent = r.id;
    $('robot-motion').textContent = motionLabel(r);
    $('place').textContent = r.territory ? `${r.territory} · ${r.level}` : 'unknown';
    $('goal').textContent = r.goal ? `${r.goal.territory} · ${r.goal.level} (by ${r.goal.requested_by})` : 'none';
    shell.online(r.online);
    sensorHealth(r.online ? r.state?.health : null);
  }
  workspace.setRobots(app.robots);
  banner();
  alarms();
}

// ---- sensor health: what the selected robot's node measures of its
// sensors (proto/src/health.rs), and every robot's errors in a banner that
// clears by itself (the tare's alarm, a saturated channel, noise the stops
// cannot take).

const fmt = (x, unit) => (x == null ? '–' : `${Math.abs(x) < 0.1 ? x.toPrecision(2) : x.toFixed(2)} ${unit}`);

function sensorHealth(h) {
  const level = $('sensor-level');
  level.className = `level ${h ? h.level : ''}`;
  level.textContent = h ? h.level : '–';
  $('sensor-message').textContent = h && h.level !== 'ok' ? h.message : '';
  const body = $('sensor-table').tBodies[0];
  if (!h) {
    $('sensor-summary').textContent = '';
    body.replaceChildren();
    return;
  }
  const t = h.tare;
  $('sensor-summary').textContent = [
    `${h.rate_hz.toFixed(0)} Hz measured`,
    t.tared ? `tared ${t.since_s == null ? '' : `${t.since_s.toFixed(0)} s ago`}` : 'not tared (the stops run on a provisional bias)',
    t.drift_n_per_s == null ? null : `bias drifting ${(t.drift_n_per_s * 60).toFixed(3)} N/min`,
    `stops: ${h.reflex.force_threshold_n} N, ${h.reflex.rate_threshold_n_per_s} N/s over ${(h.reflex.rate_window_s * 1e3).toFixed(1)} ms (noise ${fmt(h.reflex.force_noise_n, 'N')}, ${h.reflex.rate_noise_n_per_s.toFixed(0)} N/s)`,
    h.records_lost == null ? null : `${h.records_lost} records lost`,
  ].filter(Boolean).join(' · ');
  body.replaceChildren(...h.sensors.flatMap((s) => s.channels.map((c, i) => {
    const tr = document.createElement('tr');
    tr.className = `level ${c.level}`;
    const cells = [i === 0 ? s.name : '', c.name, fmt(c.noise, c.unit), fmt(c.noise_floor, c.unit), fmt(c.level_reading, c.unit), fmt(c.saturation_margin, c.unit)];
    tr.replaceChildren(...cells.map((text) => {
      const td = document.createElement('td');
      td.textContent = text;
      return td;
    }));
    return tr;
  })));
}

function alarms() {
  const errors = [...app.robots.values()]
    .filter((r) => r.online && r.state?.health?.level === 'error')
    .sort((a, b) => a.id.localeCompare(b.id));
  $('alarm').hidden = errors.length === 0;
  $('alarm-list').replaceChildren(...errors.map((r) => {
    const li = document.createElement('li');
    li.dataset.robot = r.id;
    li.textContent = `${r.id}: ${r.state.health.message}`;
    return li;
  }));
}

// What a robot is doing; until its tare is learned it recognises nothing,
// and says why (the note in full on hover).
function motionLabel(r) {
  if (!r.online) return 'offline';
  if (!r.state) return '';
  const motion = r.state.motion.replace('_', ' ');
  const el = $('robot-motion');
  el.title = r.state.tared ? '' : (r.state.tare_note ?? '');
  return r.state.tared ? motion : `${motion} · not tared`;
}

function select(id) {
  if (app.selected === id) return;
  app.selected = id;
  history.replaceState(null, '', `#robot=${encodeURIComponent(id)}`);
  shell.clear();
  plots.clear();
  workspace.select(id);
  teacher.robotChanged(id);
  showPose(app.robots.get(id));
  openLive(id);
  robotsChanged();
}

// ---- the selected robot's live stream

function openLive(id) {
  if (app.live) app.live.close();
  const es = new EventSource(`/api/v1/robots/${encodeURIComponent(id)}/live`);
  app.live = es;
  es.addEventListener('sample', (m) => {
    const s = JSON.parse(m.data);
    app.stats.samples += 1;
    app.lastSample = s;
    shell.sample(s);
    plots.sample(s);
    teacher.sample(s);
  });
  es.addEventListener('command', (m) => plots.command(JSON.parse(m.data)));
  es.addEventListener('state', (m) => {
    const s = JSON.parse(m.data);
    const r = app.robots.get(id);
    if (r && r.state) {
      r.state.pose = { ...r.state.pose, position_m: s.position_m };
      r.state.header_t = s.t_s;
      r.state.motion = s.motion;
      r.state.goal = s.goal_position_m ? { ...(r.state.goal || {}), pose: { position_m: s.goal_position_m } } : null;
      $('robot-motion').textContent = motionLabel(r);
      showPose(r);
    }
    workspace.state(s);
    workspace.setRobots(app.robots);
  });
}

// ---- history events: presence, places, commands, emergencies, goals

// Only the documented fields of each kind are read (proto/src/events.rs):
// presence {online}, place {territory, level}, command {command, cause?,
// gesture?, seq, stamp_s}, emergency {cause, detail, seq, stamp_s}, reset {cause,
// detail, by, reason, seq, stamp_s}, goal {goal_id, state, territory?,
// level?, by?, reason?, seq?, stamp_s?}, refusal {command?, reason},
// config {version, acknowledged}, gap {missed, since_s, until_s, cause}.
const KINDS = ['presence', 'place', 'command', 'emergency', 'reset', 'goal', 'refusal', 'config', 'gap'];

const spoken = (name) => String(name).replaceAll('_', ' ');
const clock = (t_s) => new Date(t_s * 1000).toLocaleTimeString([], { hour12: false });

/** An event in words, and the class of its line. */
function logLine(e) {
  const d = e.detail || {};
  switch (e.kind) {
    case 'command':
      if (d.command === 'emergency_stop') {
        return [`EMERGENCY STOP${d.cause ? `: ${spoken(d.cause)}` : ''}`, 'emergency'];
      }
      return [d.gesture ? `gesture:${d.gesture}` : spoken(d.command), ''];
    case 'emergency': return [`EMERGENCY STOP: ${spoken(d.cause)}, ${d.detail}`, 'emergency'];
    case 'reset': return [`emergency reset by ${d.by ?? 'someone'}${d.reason ? `: ${d.reason}` : ''} (it was ${spoken(d.cause)})`, ''];
    case 'goal': return [`goal ${d.state}${d.territory ? ` → ${d.territory} · ${d.level}` : ''}${d.by ? ` by ${d.by}` : ''}${d.reason ? `: ${d.reason}` : ''}`, ''];
    case 'refusal': return [`refused ${d.command ? spoken(d.command) : 'a request'}: ${d.reason}`, 'refusal'];
    case 'place': return [`now at ${d.territory} · ${d.level}`, ''];
    case 'presence': return [d.online ? 'online' : 'offline', ''];
    case 'config': {
      const acks = Object.entries(d.acknowledged || {});
      const refused = acks.filter(([, r]) => !r.accepted);
      const applied = acks.length ? `${acks.length - refused.length} of ${acks.length} robots applied it` : 'no robot online';
      const what = d.change ? ` (${d.change}${d.by ? `, by ${d.by}` : ''})` : d.by ? ` (by ${d.by})` : '';
      return [`configuration version ${d.version}${what}: ${applied}${refused.map(([id, r]) => `; ${id} refused: ${r.reason ?? 'no reason given'}`).join('')}`, refused.length ? 'refusal' : ''];
    }
    case 'gap':
      return [`${d.missed} event${d.missed === 1 ? '' : 's'} between ${clock(d.since_s)} and ${clock(d.until_s)} could not be stored (${d.cause}): the history misses them`, 'gap'];
    default: return [`${spoken(e.kind)} (an event this page does not know)`, ''];
  }
}

// An emergency stop is two events: the emergency_stop command the node
// recognized and the emergency it raised, with the same node stamp; they
// share one line, whichever comes first. (A sensor fault raises an emergency
// with no command; a slap while latched is a command with no emergency.)
const stopLines = new Map(); // `${robot} ${stamp_s}` -> its line
const stopKey = (e) => ((e.kind === 'emergency' || (e.kind === 'command' && e.detail.command === 'emergency_stop'))
  && e.detail.stamp_s !== undefined ? `${e.robot} ${e.detail.stamp_s}` : null);

/** A line's words for an event: its kind, its text, which events it tells. */
function tell(li, e, text, cls) {
  li.dataset.kind = e.kind;
  li.dataset.text = `${e.robot ? `${e.robot}: ` : ''}${text}`;
  li.dataset.cls = cls;
}

function remember(li, e) {
  if (e.id === null) li.dataset.unstored = 'true';
  else li.dataset.ids = `${li.dataset.ids || ''} ${e.id}`.trim();
}

function draw(li) {
  const what = li.querySelector('.what');
  what.className = `what ${li.dataset.cls}`;
  what.textContent = li.dataset.text;
  if (li.dataset.unstored) {
    // Streamed live, but the history could not store it (see /readyz).
    const tag = document.createElement('span');
    tag.className = 'unstored';
    tag.title = 'the history could not store this event: it will not be in the history';
    tag.textContent = 'not stored';
    what.append(' ', tag);
  }
}

function log(e) {
  const [text, cls] = logLine(e);
  const key = stopKey(e);
  const same = key && stopLines.get(key);
  if (same) {
    // One line for both; the emergency's words say more than its command's.
    if (e.kind === 'emergency') tell(same, e, text, cls);
    remember(same, e);
    draw(same);
    return;
  }
  const li = document.createElement('li');
  const time = document.createElement('time');
  time.dateTime = new Date(e.t_s * 1000).toISOString();
  time.textContent = clock(e.t_s);
  const what = document.createElement('span');
  li.append(time, what);
  what.className = 'what';
  tell(li, e, text, cls);
  remember(li, e);
  draw(li);
  if (key) {
    li.dataset.stop = key;
    stopLines.set(key, li);
  }
  const list = $('log');
  list.prepend(li);
  while (list.children.length > LOG_MAX) {
    const old = list.lastChild;
    if (old.dataset.stop) stopLines.delete(old.dataset.stop);
    old.remove();
  }
}

// Events are shown once each: the stream opens before the history is read,
// and what it brings meanwhile waits, then goes in after what was read.
const seen = new Set(); // ids of the events in the log
let waiting = []; // events streamed while the history loads; null once loaded

function onEvent(e) {
  if (waiting) {
    waiting.push(e);
    return;
  }
  if (e.id !== null) {
    if (seen.has(e.id)) return;
    seen.add(e.id);
    if (seen.size > 4 * LOG_MAX) seen.delete(seen.values().next().value);
  }
  app.stats.events += 1;
  const r = app.robots.get(e.robot);
  const d = e.detail || {};
  if (e.kind === 'presence') {
    if (r) r.online = d.online;
    else loadRobots();
  } else if (e.kind === 'place' && r) {
    r.territory = d.territory;
    r.level = d.level;
  }
  if (e.kind === 'emergency' || e.kind === 'reset') app.emergencyAt.set(e.robot, e.t_s);
  if (e.kind === 'emergency') {
    app.emergencies.set(e.robot, { cause: d.cause, detail: d.detail, since_s: e.t_s });
  } else if (e.kind === 'reset') {
    app.emergencies.delete(e.robot);
  } else if (e.kind === 'goal' && r) {
    if (d.state === 'sent') r.goal = { goal_id: d.goal_id, territory: d.territory, level: d.level, requested_by: d.by };
    else if (d.state !== 'active' && r.goal && r.goal.goal_id === d.goal_id) r.goal = null;
  } else if (e.kind === 'config') {
    loadConfig();
  }
  if (e.kind !== 'presence' || e.robot) log(e);
  robotsChanged();
  // Delay from the event's record to its display (figures only).
  requestAnimationFrame(() => record(app.stats.eventDelays, Date.now() - e.t_s * 1000));
}

function openEvents() {
  const es = new EventSource('/api/v1/events/stream');
  for (const k of KINDS) es.addEventListener(k, (m) => onEvent(JSON.parse(m.data)));
  es.addEventListener('lagged', () => loadRobots());
  es.onopen = () => { $('link').textContent = 'live'; $('link').classList.remove('down'); loadRobots(); };
  es.onerror = () => { $('link').textContent = 'reconnecting…'; $('link').classList.add('down'); };
}

async function loadLog() {
  // The last ten minutes, newest shown first.
  let after = null;
  const since = Date.now() / 1000 - 600;
  try {
    for (let page = 0; page < 5; page++) {
      const q = `/api/v1/events?since_s=${since}&limit=1000${after !== null ? `&after_id=${after}` : ''}`;
      const { body } = await api.getJSON(q);
      for (const e of body.events) {
        if (e.id !== null) seen.add(e.id);
        log(e);
      }
      if (body.next_after_id === null) break;
      after = body.next_after_id;
    }
  } finally {
    // Unread or not, the stream goes on.
    const streamed = waiting;
    waiting = null;
    for (const e of streamed) onEvent(e);
  }
}

// ---- the emergency banner

function banner() {
  const list = $('banner-list');
  const ids = [...app.emergencies.keys()].sort();
  $('banner').hidden = ids.length === 0;
  // Rebuilt only when what it says changes: a button being clicked stays.
  const key = JSON.stringify(ids.map((id) => [id, app.emergencies.get(id).cause, app.emergencies.get(id).detail]));
  if (list.dataset.key === key) return;
  list.dataset.key = key;
  list.replaceChildren(...ids.map((id) => {
    const e = app.emergencies.get(id);
    const li = document.createElement('li');
    li.dataset.robot = id;
    const what = document.createElement('span');
    what.className = 'cause';
    what.textContent = `${id}: ${e.cause.replaceAll('_', ' ')}, ${e.detail}`;
    const button = document.createElement('button');
    button.type = 'button';
    button.className = 'reset';
    button.textContent = 'Reset';
    const msg = document.createElement('span');
    msg.className = 'msg';
    button.addEventListener('click', async () => {
      msg.textContent = 'resetting…';
      try {
        await api.reset(id);
        msg.textContent = 'cleared';
      } catch (err) {
        msg.textContent = `refused: ${err.message}`;
      }
    });
    li.append(what, button, msg);
    return li;
  }));
}

// ---- goals, sign-in

$('goal-form').addEventListener('submit', async (e) => {
  e.preventDefault();
  const msg = $('goal-msg');
  msg.className = 'msg';
  msg.textContent = 'sending…';
  try {
    const { body } = await api.goal(app.selected, $('goal-territory').value, $('goal-level').value);
    msg.textContent = `sent (${body.goal_id})`;
    msg.classList.add('ok');
  } catch (err) {
    msg.textContent = err.message;
    msg.classList.add('error');
  }
});

// A try: the goal's place at a reduced speed (any touch stops it).
const TRY_SPEED_MPS = 0.05;
$('goal-try').addEventListener('click', async () => {
  const msg = $('goal-msg');
  msg.className = 'msg';
  msg.textContent = 'sending…';
  try {
    const { body } = await api.goal(app.selected, $('goal-territory').value, $('goal-level').value, TRY_SPEED_MPS);
    msg.textContent = `trying at ${TRY_SPEED_MPS} m/s (${body.goal_id}); touch the robot to stop it`;
    msg.classList.add('ok');
  } catch (err) {
    msg.textContent = err.message;
    msg.classList.add('error');
  }
});

// ---- teaching a place: where the selected robot stands, after a push

function showPose(r) {
  const p = r && r.state && r.state.pose && r.state.pose.position_m;
  $('place-pose').textContent = p ? p.map((v) => v.toFixed(3)).join(', ') + ' m' : '–';
}

$('place-form').addEventListener('submit', async (e) => {
  e.preventDefault();
  const msg = $('place-msg');
  msg.className = 'msg';
  msg.textContent = 'saving…';
  const territory = $('place-territory').value.trim();
  const level = $('place-level').value.trim();
  try {
    const { body } = await api.teachPlace(app.selected, territory, level);
    const p = body.pose.position_m.map((v) => v.toFixed(3)).join(', ');
    const what = body.new_territory ? 'a new territory' : body.new_level ? 'a new level' : 'taught again';
    msg.textContent = `${territory}/${level} saved (${what}) at ${p} m: configuration version ${body.written.version}`;
    msg.classList.add('ok');
  } catch (err) {
    msg.textContent = err.message;
    msg.classList.add('error');
  }
});

function authChanged() {
  $('token-button').textContent = api.signedIn()
    ? `${api.operator()} (${api.role()}) · sign out`
    : 'sign in';
}
$('token-button').addEventListener('click', () => {
  if (api.signedIn()) api.signOut(); else api.askToken();
});
document.addEventListener('haptic-auth', authChanged);

// ---- the gateway's role in its cell: a standby says so, and links to the
// active gateway (its dashboard), where writes go.

async function followRole() {
  let ready;
  try {
    const r = await fetch('/readyz', { headers: { accept: 'application/json' } });
    if (!r.ok) return; // not ready: its problem is not a role
    ready = await r.json();
  } catch {
    return;
  }
  const standby = ready.role === 'standby';
  $('standby').hidden = !standby;
  const link = $('standby-link');
  if (standby && ready.active_url) {
    link.href = `${ready.active_url}/`;
    link.textContent = `${ready.active_gateway} (${ready.active_url})`;
  } else {
    link.removeAttribute('href');
    link.textContent = standby ? 'not known yet' : '';
  }
}
// A write refused by a standby: asked again at once.
document.addEventListener('haptic-role', () => followRole());

// ---- drawing: at most once per frame

function record(list, v) {
  list.push(v);
  if (list.length > 600) list.shift();
}

let lastFrame = null;
function frame(now) {
  if (lastFrame !== null) record(app.stats.frames, now - lastFrame);
  lastFrame = now;
  const t0 = performance.now();
  shell.render();
  plots.render();
  workspace.render();
  record(app.stats.renders, performance.now() - t0);
  if (app.lastSample) {
    record(app.stats.liveDelays, Date.now() - app.lastSample.t_s * 1000);
    app.lastSample = null;
  }
  requestAnimationFrame(frame);
}

/** Figures for the browser test and a manual check: p50/p99/max in ms. */
window.dashboardStats = () => {
  const q = (list) => {
    const v = [...list].sort((a, b) => a - b);
    const at = (p) => (v.length ? v[Math.min(v.length - 1, Math.round((v.length - 1) * p))] : null);
    return { n: v.length, p50: at(0.5), p99: at(0.99), max: at(1) };
  };
  const s = app.stats;
  return { frame_ms: q(s.frames), render_ms: q(s.renders), live_delay_ms: q(s.liveDelays), event_delay_ms: q(s.eventDelays), samples: s.samples, events: s.events, robots: app.robots.size };
};

/** Starts the figures afresh (to measure a steady state). */
window.dashboardStatsReset = () => {
  const s = app.stats;
  for (const k of ['frames', 'renders', 'liveDelays', 'eventDelays']) s[k] = [];
};

window.dashboard = {
  screenOf: (view, p) => shell.screenOf(view, p),
  selected: () => app.selected,
  select,
};

setInterval(() => loadRobots().catch(() => {}), POLL_MS);
setInterval(followRole, ROLE_POLL_MS);
followRole();
authChanged();
requestAnimationFrame(frame);
(async () => {
  // With reads closed, sign in first: the session opened then lets the
  // streams in.
  await api.canRead();
  await loadConfig();
  await loadRobots();
  openEvents();
  await loadLog();
  document.body.dataset.ready = 'true';
})().catch((e) => {
  window.dashboardErrors.push(String(e));
  $('link').textContent = `not loaded: ${e.message}`;
  $('link').classList.add('down');
});
