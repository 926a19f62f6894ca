// Analyze/identify jobs: started with ?async=true, followed on /ws (GET /jobs/{id} while it is down).
import { api, ApiError } from './api.mjs';
import { state } from './state.mjs';

/**
 * Starts a job (POST path?async=true with form) and follows it: WebSocket messages go to
 * onMessage; the promise resolves with the result body or rejects with the job's error.
 * When the WebSocket is down, GET /jobs/{id} is polled instead.
 */
export function runJob(path, form, onMessage) {
  return followJob(api('POST', `${path}?async=true`, { form }), onMessage);
}

/** Follows the job that `started` (a promise of the 202 body {job}) accepted, as runJob does. */
export async function followJob(started, onMessage) {
  const accepted = await started;
  const id = accepted.job;
  return new Promise((resolve, reject) => {
    let settled = false;
    const finish = (fn, v) => {
      if (settled) return;
      settled = true;
      clearInterval(poll);
      state.jobs.delete(id);
      fn(v);
    };
    const handler = (m) => {
      onMessage(m);
      if (m.type === 'result') { onMessage({ type: 'job', job: id, state: 'done', stage: '' }); finish(resolve, m.result); }
      else if (m.type === 'job' && m.state === 'failed') finish(reject, new ApiError(m.error?.message || 'the job failed', { type: m.error?.type || 'job' }));
    };
    state.jobs.set(id, { onMessage: handler });
    onMessage({ type: 'job', job: id, state: 'queued', stage: '' });
    for (const m of state.buffered.get(id) || []) handler(m);
    state.buffered.delete(id);
    const poll = setInterval(async () => {
      if (state.linkOpen() || settled) return;
      try {
        const j = await api('GET', `/jobs/${encodeURIComponent(id)}`);
        if (j.state === 'done' && j.result) { onMessage({ type: 'job', job: id, state: 'done', stage: '' }); finish(resolve, j.result); }
        else if (j.state === 'failed') finish(reject, new ApiError(j.error?.message || 'the job failed', { type: j.error?.type }));
        else onMessage({ type: 'job', job: id, state: j.state, stage: j.stage });
      } catch { /* the daemon is away; keep trying */ }
    }, 1500);
  });
}
