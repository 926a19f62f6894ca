// Thin client for the daemon's REST API (docs/api.md). Same origin: the login cookie, if any,
// goes along by itself. Every failure becomes an ApiError whose message is a sentence for a person.

export class ApiError extends Error {
  constructor(message, { type = 'network', status = 0, body = null } = {}) {
    super(message);
    this.type = type;
    this.status = status;
    this.body = body;
  }
}

/** Calls the daemon. `form` (FormData) or `json` (an object) is the body; answers the parsed JSON. */
export async function api(method, path, { form, json } = {}) {
  const init = { method, headers: {} };
  if (form) init.body = form;
  if (json !== undefined) {
    init.body = JSON.stringify(json);
    init.headers['Content-Type'] = 'application/json';
  }
  let res;
  try {
    res = await fetch(path, init);
  } catch {
    throw new ApiError('The daemon did not answer — is it running? (the page reconnects by itself once it is back)');
  }
  let body = null;
  const text = await res.text();
  try { body = text ? JSON.parse(text) : null; } catch { body = null; }
  if (!res.ok) {
    const e = body && body.error;
    if (res.status === 401 && path !== '/login') window.dispatchEvent(new CustomEvent('llmaterial:unauthorized'));
    const message = e && e.message ? e.message : `HTTP ${res.status} ${res.statusText}`;
    const retry = res.status === 503 ? ' The daemon is busy; try again in a few seconds.' : '';
    throw new ApiError(message + retry, { type: e ? e.type : 'http', status: res.status, body });
  }
  return body;
}

/** Runs fn while `button` shows a busy state; the error (if any) goes to `errorEl` in words. */
export async function withBusy(button, errorEl, fn) {
  if (errorEl) errorEl.textContent = '';
  const buttons = Array.isArray(button) ? button : [button];
  for (const b of buttons) if (b) { b.disabled = true; b.setAttribute('aria-busy', 'true'); }
  try {
    return await fn();
  } catch (err) {
    if (errorEl) errorEl.textContent = err instanceof ApiError ? err.message : String(err && err.message || err);
    return undefined;
  } finally {
    for (const b of buttons) if (b) { b.disabled = false; b.removeAttribute('aria-busy'); }
  }
}
