// The gateway's HTTP API: JSON in and out, problem documents as errors,
// and the bearer token for write requests (asked once, kept in this tab's
// session storage, never put in a URL); the event streams carry a session
// cookie opened with it (HttpOnly: this script never sees it).

const TOKEN_KEY = 'haptic.token';
const NAME_KEY = 'haptic.name';
const ROLE_KEY = 'haptic.role';

/** An error answer of the API: its status and RFC 9457 problem document. */
export class ApiProblem extends Error {
  constructor(status, problem) {
    super(problem.detail || problem.title || `HTTP ${status}`);
    this.status = status;
    this.problem = problem;
  }
}

async function problemOf(response) {
  try {
    return await response.json();
  } catch {
    return { title: response.statusText, detail: `HTTP ${response.status}` };
  }
}

export async function getJSON(path) {
  const headers = { accept: 'application/json' };
  const t = sessionStorage.getItem(TOKEN_KEY);
  if (t !== null) headers.authorization = `Bearer ${t}`;
  const response = await fetch(path, { headers });
  if (!response.ok) throw new ApiProblem(response.status, await problemOf(response));
  return { body: await response.json(), etag: response.headers.get('etag') };
}

export function signedIn() {
  return sessionStorage.getItem(TOKEN_KEY) !== null;
}

/** The signed-in person's name, as the gateway knows their token. */
export function operator() {
  return sessionStorage.getItem(NAME_KEY) || 'dashboard';
}

/** Their role: viewer, operator or admin. */
export function role() {
  return sessionStorage.getItem(ROLE_KEY) || '';
}

export function signOut() {
  sessionStorage.removeItem(TOKEN_KEY);
  sessionStorage.removeItem(NAME_KEY);
  sessionStorage.removeItem(ROLE_KEY);
  // The session cookie the streams carried goes too.
  fetch('/api/v1/session', { method: 'DELETE' }).catch(() => {});
  document.dispatchEvent(new Event('haptic-auth'));
}

/**
 * Opens a browser session with the token (POST /api/v1/session): its
 * HttpOnly cookie is what the page's event streams carry, since an
 * EventSource cannot send a token. Whether it was opened.
 */
export async function openSession() {
  const t = sessionStorage.getItem(TOKEN_KEY);
  if (t === null) return false;
  const response = await fetch('/api/v1/session', {
    method: 'POST',
    headers: { accept: 'application/json', authorization: `Bearer ${t}` },
  });
  if (response.status === 401) signOut();
  return response.ok;
}

/**
 * Whether this page may read: with `anonymous_reads = false` a person signs
 * in first (asked until they do), and a session is opened for the streams.
 */
export async function canRead() {
  for (;;) {
    if (signedIn()) await openSession();
    const response = await fetch('/api/v1/whoami', {
      headers: signedIn() ? { authorization: `Bearer ${sessionStorage.getItem(TOKEN_KEY)}` } : {},
    });
    if (response.status !== 401) return;
    if (signedIn()) signOut();
    await askToken();
  }
}

let pending = null;

/**
 * Asks for the token in a dialog and checks it with the gateway
 * (GET /api/v1/whoami): the name and role shown are the token's, as the
 * gateway records them.
 */
export function askToken() {
  if (pending) return pending;
  const dialog = document.getElementById('token-dialog');
  const form = document.getElementById('token-form');
  const input = document.getElementById('token-input');
  const error = document.getElementById('token-error');
  input.value = '';
  error.textContent = '';
  pending = new Promise((resolve) => {
    const done = (token) => {
      form.removeEventListener('submit', submit);
      cancel.removeEventListener('click', abort);
      if (dialog.open) dialog.close();
      pending = null;
      document.dispatchEvent(new Event('haptic-auth'));
      resolve(token);
    };
    const submit = async (e) => {
      e.preventDefault();
      if (!input.value) return;
      const response = await fetch('/api/v1/whoami', {
        headers: { accept: 'application/json', authorization: `Bearer ${input.value}` },
      });
      if (!response.ok) {
        error.textContent = (await problemOf(response)).detail || `HTTP ${response.status}`;
        return;
      }
      const who = await response.json();
      sessionStorage.setItem(TOKEN_KEY, input.value);
      sessionStorage.setItem(NAME_KEY, who.name);
      sessionStorage.setItem(ROLE_KEY, who.role);
      await openSession();
      done(input.value);
    };
    const cancel = document.getElementById('token-cancel');
    const abort = () => done(null);
    form.addEventListener('submit', submit);
    cancel.addEventListener('click', abort);
    dialog.showModal();
    input.focus();
  });
  return pending;
}

async function token() {
  return sessionStorage.getItem(TOKEN_KEY) ?? (await askToken());
}

/**
 * A write request with the bearer token (asked for when missing). Resolves
 * to { body, etag }; throws ApiProblem on an error answer.
 */
export async function write(method, path, body, headers = {}) {
  const t = await token();
  if (t === null) throw new ApiProblem(401, { title: 'not signed in', detail: 'no token given' });
  const response = await fetch(path, {
    method,
    headers: {
      'content-type': method === 'PATCH' ? 'application/merge-patch+json' : 'application/json',
      accept: 'application/json',
      authorization: `Bearer ${t}`,
      ...headers,
    },
    body: JSON.stringify(body),
  });
  if (response.status === 401) signOut();
  // A standby's refusal: the dashboard says where the active gateway is.
  if (response.status === 503 && response.headers.has('haptic-active-gateway')) {
    document.dispatchEvent(new Event('haptic-role'));
  }
  if (!response.ok) throw new ApiProblem(response.status, await problemOf(response));
  const text = await response.text();
  return { body: text ? JSON.parse(text) : null, etag: response.headers.get('etag') };
}

/** A touch for a robot's simulated armor (proto/src/touch.rs). */
export function touch(robot, t) {
  return write('POST', `/api/v1/robots/${encodeURIComponent(robot)}/touch`, { touch: t });
}

/** A goal; `maxSpeed` (m/s), when given, slower than the gateway's. */
export function goal(robot, territory, level, maxSpeed) {
  const body = { territory, level, by: operator() };
  if (maxSpeed !== undefined) body.max_speed_mps = maxSpeed;
  return write('POST', `/api/v1/robots/${encodeURIComponent(robot)}/goal`, body);
}

/** Saves where `robot` stands as `territory`'s `level` (an admin's token). */
export function teachPlace(robot, territory, level) {
  return write('POST', '/api/v1/workspace/places', { robot, territory, level });
}

export function reset(robot) {
  return write('POST', `/api/v1/robots/${encodeURIComponent(robot)}/reset`, {
    by: operator(),
    reason: 'reset from the workstation dashboard',
  });
}
