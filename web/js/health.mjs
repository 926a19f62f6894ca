// The status bar (GET /healthz) and the backend selector that follows the daemon's --llm.
import { api } from './api.mjs';
import { $, el } from './dom.mjs';
import { state } from './state.mjs';

// Refreshes can overlap (a WebSocket event and a button both ask); only the latest one issued may
// paint, so an answer from before a change never overwrites one from after it.
let healthSeq = 0;

export async function refreshHealth() {
  const mine = ++healthSeq;
  try {
    const h = await api('GET', '/healthz');
    if (mine !== healthSeq) return;
    state.health = h;
    $('hz-error').hidden = true;
    $('hz-version').textContent = h.version ? `v${h.version}` : '—';
    const llm = h.llm || {};
    $('hz-backend').textContent = llm.backend ? `${llm.backend}${llm.reachable === false ? ' (unreachable)' : ''}` : '—';
    $('hz-kb').textContent = h.documents === null || h.documents === undefined ? '—' : `${h.documents} docs · ${h.chunks} chunks`;
    $('hz-cal').textContent = h.active_calibration === undefined ? '—' : h.active_calibration ? `#${h.active_calibration}` : 'none';
    $('flow-docs').textContent = h.documents ?? '—';
    $('flow-chunks').textContent = h.chunks ?? '—';
    if (llm.backend && llm.backend !== state.backend) setBackend(llm.backend, llm.reachable);
    if (llm.model && !$('model').value) $('model').placeholder = `${llm.model} (the daemon's)`;
    window.dispatchEvent(new CustomEvent('llmaterial:health', { detail: h }));
  } catch (err) {
    $('hz-error').textContent = `Cannot read the daemon's status: ${err.message}`;
    $('hz-error').hidden = false;
  }
}

export function setBackend(backend, reachable) {
  state.backend = backend;
  const sel = $('backend');
  sel.replaceChildren(
    ...[['builtin', 'built-in reasoner'], ['ollama', 'Ollama'], ['openai', 'OpenAI-compatible']].map(([v, label]) =>
      el('option', { value: v, disabled: v !== backend, selected: v === backend, text: v === backend ? label : `${label} (not configured)` })),
  );
  $('flow-llm').textContent = backend;
  const model = $('model');
  model.disabled = backend === 'builtin';
  $('backend-hint').textContent = (backend === 'builtin'
    ? 'The built-in reasoner works offline and streams no tokens; start the daemon with --llm ollama or --llm openai for a language model. '
    : `The daemon reasons with ${backend}${reachable === false ? ' — its endpoint does not answer right now, so the built-in reasoner will stand in' : ''}; the model field asks another model on the same endpoint. `)
    + 'The backend is fixed when the daemon starts.';
}
