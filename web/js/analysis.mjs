// Right panel, Step 2: start, stages, streamed reasoning, the result with its evidence, the comparison with and without RAG, and the history.
import { api, withBusy } from './api.mjs';
import { pct, shortTime } from './format.mjs';
import { setMarkdown, highlightChunkRefs } from './render.mjs';
import { $, el } from './dom.mjs';
import { state } from './state.mjs';
import { refreshHealth } from './health.mjs';
import { runJob, followJob } from './jobs.mjs';
import { measurementForm } from './source.mjs';
import { renderParameters, renderCapture } from './parameters.mjs';
import { renderMaps, clearMaps } from './maps.mjs';
import { renderRetrieved } from './knowledge.mjs';

const STAGES = ['queued', 'decode', 'dsp', 'retrieval', 'reasoning', 'storing', 'done'];

function renderStage(m, kind) {
  const last = state.lastStageIdx ?? 0;
  const idx = m.state === 'done' ? STAGES.length - 1 : m.state === 'queued' ? 0 : m.state === 'failed' ? last : STAGES.indexOf(m.stage);
  for (const li of $('stages').children) {
    const i = STAGES.indexOf(li.dataset.stage);
    li.className = '';
    if (kind === 'analyze' && (li.dataset.stage === 'retrieval' || li.dataset.stage === 'reasoning')) li.classList.add('skipped');
    if (i < idx || m.state === 'done') li.classList.add('done');
    else if (i === idx) li.classList.add(m.state === 'failed' ? 'failed' : 'now');
  }
  state.lastStageIdx = idx;
  $('job-state').textContent = m.state === 'running' ? `job ${m.job}: ${m.stage}…` : m.state === 'failed' ? `job ${m.job} failed` : `job ${m.job}: ${m.state}`;
  // the RAG workflow lights up as the job passes through it
  const flow = $('flow');
  for (const li of flow.children) li.classList.remove('active');
  if (m.stage === 'retrieval') for (const n of ['index', 'retrieval']) flow.querySelector(`[data-node="${n}"]`).classList.add('active');
  if (m.stage === 'reasoning') flow.querySelector('[data-node="llm"]').classList.add('active');
}

export function resetReasoning() {
  $('thinking').textContent = '';
  $('thinking-count').textContent = '';
  $('thinking-box').open = false;
  $('answer').textContent = '';
  $('answer').classList.remove('streaming');
  $('answer-raw').textContent = '';
  $('raw-box').hidden = true;
  const r = $('reasoning');
  r.dataset.tokens = '0';
  r.dataset.state = 'idle';
  state.answerStarted = false;
}

function onToken(m) {
  const r = $('reasoning');
  r.dataset.tokens = String(Number(r.dataset.tokens || 0) + 1);
  r.dataset.state = 'streaming';
  if (m.channel === 'thinking') {
    if (!$('thinking').textContent) { $('thinking-box').open = true; $('thinking').classList.add('raw-text'); }
    $('thinking').append(m.text);
    $('thinking-count').textContent = `(${$('thinking').textContent.length} characters, streaming)`;
    $('thinking').scrollTop = $('thinking').scrollHeight;
  } else if (m.pass === 'answer') {
    // The verdict pass streams the JSON answer: kept in the raw stream, not shown as prose (the
    // verdict's own reasoning steps replace the prose when the result arrives).
    $('answer-raw').append(m.text);
  } else {
    if (!state.answerStarted) {
      state.answerStarted = true;
      $('thinking-box').open = false;   // fold the thinking away once the answer starts
      $('answer').classList.add('streaming');
    }
    $('answer').append(m.text);
    $('answer-raw').append(m.text);
  }
}

export function clearResult() {
  for (const id of ['result-material', 'result-category', 'result-confidence']) { $(id).textContent = ''; $(id).removeAttribute('data-value'); }
  $('confidence-bar').style.width = '0';
  $('result-meta').textContent = '';
  $('result-warnings').replaceChildren();
  $('candidates').replaceChildren(el('li', { class: 'hint', text: '—' }));
  $('citations').replaceChildren();
}

function renderIdentification(result, { streamed } = {}) {
  const idn = result.identification;
  if (!idn) {
    clearResult();
    $('result-meta').textContent = 'Measured only (/analyze): no material named. Start the analysis to name it.';
    $('answer').textContent = '';
    return;
  }
  $('result-material').textContent = idn.material || 'unknown';
  $('result-category').textContent = idn.category || '';
  $('result-confidence').textContent = pct(idn.confidence);
  $('result-confidence').dataset.value = String(idn.confidence);
  $('confidence-bar').style.width = `${Math.round((idn.confidence || 0) * 100)}%`;
  const total = result.timings_ms && result.timings_ms.total;
  $('result-meta').textContent = [
    `answered by ${idn.backend}${idn.model ? ` (${idn.model})` : ''}`,
    `RAG ${idn.rag ? 'on' : 'off'}`,
    idn.rag ? `${(idn.retrieved || []).length} chunks retrieved` : null,
    Number.isFinite(total) ? `${(total / 1000).toFixed(2)} s` : null,
    result.id ? `history #${result.id}` : null,
  ].filter(Boolean).join(' · ');
  $('result-warnings').replaceChildren(...(idn.warnings || []).map((w) => el('li', { text: w })));
  if (idn.model && !$('model').value && !$('model').disabled) $('model').placeholder = `${idn.model} (the daemon's)`;
  const cands = idn.candidates || [];
  const top = Math.max(1e-9, ...cands.map((c) => c.score || 0));
  $('candidates').replaceChildren(...(cands.length ? cands.map((c) => el('li', {},
    el('span', { text: `${c.material} ` }), el('span', { class: 'hint', text: `${c.category} · ${Number(c.score).toFixed(2)}` }),
    el('span', { class: 'cbar', style: `width:${Math.round(((c.score || 0) / top) * 100)}%` }))) : [el('li', { class: 'hint', text: 'none' })]));
  renderCitations(idn.citations || [], $('citations'));

  // reasoning: the steps as Markdown (sanitised), the thinking if nothing was streamed
  const answer = $('answer');
  answer.classList.remove('streaming');
  setMarkdown(answer, (idn.reasoning || []).join('\n'));
  highlightChunkRefs(answer);
  if (streamed && $('answer-raw').textContent) $('raw-box').hidden = false;
  // the thinking streamed as plain text; now that it is complete, show it as (sanitised) Markdown
  const thinking = idn.thinking || $('thinking').textContent;
  if (thinking) { setMarkdown($('thinking'), thinking); highlightChunkRefs($('thinking')); }
  $('thinking').classList.remove('raw-text');
  const tl = $('thinking').textContent.length;
  $('thinking-count').textContent = tl ? `(${tl} characters)` : '(none: this backend sends no thinking)';
  $('reasoning').dataset.state = 'done';

  renderRetrieved(idn);
}

function renderCitations(citations, list) {
  list.replaceChildren(...citations.map((c) => el('li', {},
    el('button', { type: 'button', 'aria-haspopup': 'dialog', onclick: (e) => openChunk(c, e.currentTarget) },
      el('span', { class: 'cdoc', text: c.document }),
      el('span', { class: 'cwhere', text: `chunk ${c.chunk_id} · ${c.page === null || c.page === undefined ? 'no pages' : `page ${c.page}`}` })))));
  if (!citations.length) list.append(el('li', { class: 'hint', text: 'no citations' }));
}

function openChunk(c, opener) {
  $('chunk-title').textContent = `${c.document} — chunk ${c.chunk_id}`;
  $('chunk-meta').textContent = c.page === null || c.page === undefined ? 'Markdown or text document: no page numbers.' : `Page ${c.page}.`;
  setMarkdown($('chunk-text'), c.text || '(no text)');
  const d = $('chunk-dialog');
  d.showModal();
  d.addEventListener('close', () => opener && opener.focus(), { once: true });
}

export async function startIdentify() {
  await withBusy([$('start'), $('compare')], $('start-error'), async () => {
    const form = measurementForm();
    form.append('options', JSON.stringify(analysisOptions($('rag').checked)));
    await followIdentification(runJob('/identify', form, onIdentifyMessage(true)));
  });
}

/** "Identify now" on a live source: its recent frames go through the same Step 2 view. */
export async function identifyLive(sourceId, frames, button, errorEl) {
  await withBusy([button, $('start'), $('compare')], errorEl, async () => {
    // the live view keeps drawing the source's parameters and maps; the job shows its stages,
    // reasoning and result in Step 2
    await followIdentification(followJob(api('POST', `/sources/${encodeURIComponent(sourceId)}/identify`, { json: { frames } }), onIdentifyMessage(false)));
  });
}

let streamedNow = false;
function onIdentifyMessage(drawMeasurement) {
  resetReasoning();
  clearResult();
  $('result-meta').textContent = 'working…';
  state.lastStageIdx = 0;
  streamedNow = false;
  return (m) => {
    if (m.type === 'job') renderStage(m, 'identify');
    else if (m.type === 'parameters' && drawMeasurement) renderParameters(m.parameters, m.uncertainty, m.flags, null, `job ${m.job} (provisional, from the DSP)`);
    else if (m.type === 'maps' && drawMeasurement) renderMaps(m);
    else if (m.type === 'llm_token') { streamedNow = true; onToken(m); }
  };
}

async function followIdentification(job) {
  const result = await job.catch((err) => {
    $('result-meta').textContent = '';
    throw err;
  });
  showResult(result, { streamed: streamedNow });
}

function analysisOptions(rag) {
  const o = { rag };
  const k = parseInt($('top-k').value, 10);
  if (Number.isFinite(k)) o.top_k = k;
  const model = $('model').value.trim();
  if (model && !$('model').disabled) o.model = model;
  return o;
}

function showResult(result, { streamed, fromHistory } = {}) {
  renderParameters(result.parameters, result.uncertainty, result.flags, result.notes,
    `${fromHistory ? `history #${fromHistory}` : `job ${result.job}`} · ${result.capture?.file ?? ''} · ${result.capture?.calibration ?? 'uncalibrated'}`);
  renderCapture(result.capture, result.timings_ms);
  renderIdentification(result, { streamed });
  state.historyCurrent = result.id ?? fromHistory ?? null;
  refreshHealth();
  refreshHistory();
}

export async function measureOnly() {
  await withBusy($('measure-only'), $('source-error'), async () => {
    const form = measurementForm();
    state.lastStageIdx = 0;
    const result = await runJob('/analyze', form, (m) => {
      if (m.type === 'job') renderStage(m, 'analyze');
      else if (m.type === 'parameters') renderParameters(m.parameters, m.uncertainty, m.flags, null, `job ${m.job} (provisional)`);
      else if (m.type === 'maps') renderMaps(m);
    });
    renderParameters(result.parameters, result.uncertainty, result.flags, result.notes, `job ${result.job} · ${result.capture?.file ?? ''} · ${result.capture?.calibration ?? 'uncalibrated'}`);
    renderCapture(result.capture, result.timings_ms);
    refreshHistory();
  });
}

export async function compareRag() {
  const view = $('compare-view');
  view.hidden = false;
  const cols = { true: $('compare-rag'), false: $('compare-norag') };
  for (const [k, c] of Object.entries(cols)) c.replaceChildren(el('h5', { text: k === 'true' ? 'With RAG' : 'Without RAG' }), el('p', { class: 'hint busy', text: ' waiting…' }));
  await withBusy([$('compare'), $('start')], $('start-error'), async () => {
    measurementForm(); // fails early, in words, before anything is sent
    for (const rag of [true, false]) {
      const col = cols[rag];
      col.replaceChildren(el('h5', { text: rag ? 'With RAG' : 'Without RAG' }), el('p', { class: 'hint busy', text: ' running…' }));
      const form = measurementForm();
      form.append('options', JSON.stringify(analysisOptions(rag)));
      try {
        const result = await runJob('/identify', form, (m) => {
          if (m.type === 'job') renderStage(m, 'identify');
          else if (m.type === 'parameters' && rag) renderParameters(m.parameters, m.uncertainty, m.flags, null, `job ${m.job} (provisional)`);
          else if (m.type === 'maps' && rag) renderMaps(m);
        });
        renderCompareColumn(col, rag, result);
        if (rag) {
          renderParameters(result.parameters, result.uncertainty, result.flags, result.notes, `job ${result.job} · ${result.capture?.file ?? ''}`);
          renderCapture(result.capture, result.timings_ms);
        }
      } catch (err) {
        col.replaceChildren(el('h5', { text: rag ? 'With RAG' : 'Without RAG' }), el('p', { class: 'error', text: err.message }));
        throw err;
      }
    }
    refreshHistory();
  });
}

function renderCompareColumn(col, rag, result) {
  const idn = result.identification || {};
  const prefix = rag ? 'compare-rag' : 'compare-norag';
  const cites = el('ul', { 'data-testid': `${prefix}-citations` });
  for (const c of idn.citations || []) cites.append(el('li', { text: `${c.document} (chunk ${c.chunk_id})` }));
  if (!(idn.citations || []).length) cites.append(el('li', { class: 'hint', text: 'no citations' }));
  col.replaceChildren(
    el('h5', { text: rag ? 'With RAG' : 'Without RAG' }),
    el('div', { class: 'cm', 'data-testid': `${prefix}-material`, text: idn.material || '—' }),
    el('div', {}, el('span', { class: 'badge', 'data-testid': `${prefix}-category`, text: idn.category || '' }),
      el('span', { class: 'hint', 'data-testid': `${prefix}-confidence`, text: ` confidence ${pct(idn.confidence)}` })),
    el('p', { class: 'hint', text: `${idn.backend || ''}${idn.model ? ` (${idn.model})` : ''} · ${(idn.retrieved || []).length} chunks · history #${result.id}` }),
    cites,
  );
}

export async function refreshHistory() {
  try {
    const r = await api('GET', '/identifications?limit=25');
    $('history-error').textContent = '';
    const rows = (r.identifications || []).map((h) => {
      const open = el('button', { type: 'button', class: 'link', 'aria-label': `Open identification ${h.id}`, text: 'open' });
      open.addEventListener('click', () => openHistory(h.id, open));
      return el('tr', { class: h.id === state.historyCurrent ? 'current' : '' },
        el('td', { text: String(h.id) }), el('td', { text: shortTime(h.created_utc) }), el('td', { text: h.kind }),
        el('td', { text: h.material || '—' }), el('td', { text: h.category || '—' }),
        el('td', { text: h.confidence === null ? '—' : pct(h.confidence) }), el('td', { text: h.backend || '—' }), el('td', {}, open));
    });
    $('history').replaceChildren(...(rows.length ? rows : [el('tr', {}, el('td', { colspan: '8', class: 'hint', text: 'nothing yet' }))]));
  } catch (err) {
    $('history-error').textContent = `Cannot read the history: ${err.message}`;
  }
}

let historyTimer = null;
export function scheduleHistoryRefresh() {
  clearTimeout(historyTimer);
  historyTimer = setTimeout(refreshHistory, 300);
}

async function openHistory(id, button) {
  await withBusy(button, $('history-error'), async () => {
    const rec = await api('GET', `/identifications/${id}`);
    resetReasoning();
    clearResult();
    const result = { ...rec.result, id: rec.id };
    showResult(result, { fromHistory: rec.id });
    clearMaps('maps are not kept in the history');
    $('job-state').textContent = `showing history #${rec.id} (${shortTime(rec.created_utc)})`;
  });
}
