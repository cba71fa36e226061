// The relmo HTTP API (/v1), as small async functions. Errors are thrown as
// `ApiError` with the server's {code, message, details}.

/** An error answer of the API. */
export class ApiError extends Error {
  constructor(status, body) {
    super(body && body.message ? `${body.message} (${body.code})` : `HTTP ${status}`);
    this.status = status;
    this.body = body;
  }
}

// A server started with an API key refuses changes (uploads, deletes,
// learning) without the header x-api-key. The key is asked for once, on the
// first refusal, and kept for this browser tab only (sessionStorage).
const KEY = 'relmo-api-key';

async function call(method, path, body, retried = false) {
  const init = { method, headers: {} };
  const key = sessionStorage.getItem(KEY);
  if (key) init.headers['x-api-key'] = key;
  if (body instanceof FormData) init.body = body;
  else if (body !== undefined) {
    init.headers['content-type'] = 'application/json';
    init.body = JSON.stringify(body);
  }
  const res = await fetch(path, init);
  if (res.status === 204) return null;
  let data = null;
  const text = await res.text();
  try { data = text ? JSON.parse(text) : null; } catch { data = { message: text }; }
  if (res.status === 401 && !retried) {
    const given = window.prompt('This server needs its API key for changes (x-api-key):');
    if (given) {
      sessionStorage.setItem(KEY, given);
      return call(method, path, body, true);
    }
  }
  if (!res.ok) throw new ApiError(res.status, data);
  return data;
}

const enc = encodeURIComponent;

/**
 * Every item of a list (`GET /v1/motions`, `/v1/templates`, …): the server
 * answers pages `{results, offset, limit, total}`, followed here by offset.
 */
async function listAll(path, params = {}) {
  const out = [];
  for (let offset = 0; ; ) {
    const q = new URLSearchParams({ ...params, offset: String(offset), limit: '1000' });
    const page = await call('GET', `${path}?${q}`);
    out.push(...page.results);
    offset += page.results.length;
    if (page.results.length === 0 || offset >= page.total) return out;
  }
}

/**
 * One page of motions: `{results, offset, limit, total, total_duration_s,
 * labels}`; params are `q`, `label`, `sort` (id|name|label|duration|created),
 * `order` (asc|desc), `offset`, `limit` (1–1000).
 */
export const motionPage = (params) => call('GET', `/v1/motions?${new URLSearchParams(params)}`);

export const getMotion = (id) => call('GET', `/v1/motions/${enc(id)}`);
export const deleteMotion = (id) => call('DELETE', `/v1/motions/${enc(id)}`);
export const upload = (form) => call('POST', '/v1/motions', form);
export const getTask = (id) => call('GET', `/v1/tasks/${enc(id)}`);
/**
 * A motion's joint positions, every frame: the server answers pages of at
 * most `limits.max_response_frames` frames, followed here through
 * `next_from_frame` and joined into one answer.
 */
export async function trajectories(id) {
  const path = `/v1/motions/${enc(id)}/trajectories`;
  const traj = await call('GET', path);
  for (let next = traj.next_from_frame; next != null; ) {
    const page = await call('GET', `${path}?from_frame=${next}`);
    for (const f of page.positions) traj.positions.push(f);
    // Stop on a page that does not move forward (never loop forever).
    next = page.next_from_frame != null && page.next_from_frame > next ? page.next_from_frame : null;
  }
  traj.from_frame = 0;
  traj.n_frames = traj.positions.length;
  traj.next_from_frame = null;
  return traj;
}
export const features = (id) => call('GET', `/v1/motions/${enc(id)}/features?rate=native&format=rows`);
export const segments = (id) => call('GET', `/v1/motions/${enc(id)}/segments`);
export const featureSet = () => call('GET', '/v1/features');
export const query = (body) => call('POST', '/v1/queries', body);
export const learnTemplate = (body) => call('POST', '/v1/templates', body);
/** Every template (all pages), by name, then id. */
export const listTemplates = () => listAll('/v1/templates');
export const getTemplate = (id) => call('GET', `/v1/templates/${enc(id)}`);
export const deleteTemplate = (id) => call('DELETE', `/v1/templates/${enc(id)}`);
export const retrieve = (id, body) => call('POST', `/v1/templates/${enc(id)}/retrieve`, body);
export const editTemplate = (id, body) => call('PUT', `/v1/templates/${enc(id)}`, body);
export const annotate = (body) => call('POST', '/v1/annotations', body);
export const classify = (body) => call('POST', '/v1/classifications', body);
