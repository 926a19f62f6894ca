// Right panel, Step 1: documents, upload progress (kb_progress), search, and the chunks the last analysis retrieved.
import { api, withBusy } from './api.mjs';
import { setMarkdown, snippetToHtml } from './render.mjs';
import { $, el, plural } from './dom.mjs';
import { state } from './state.mjs';
import { refreshHealth } from './health.mjs';

let docsSeq = 0;  // only the latest of overlapping refreshes paints (see health.mjs)

export async function refreshDocs() {
  const mine = ++docsSeq;
  try {
    const r = await api('GET', '/kb/documents');
    if (mine !== docsSeq) return;
    state.docs = r.documents || [];
    $('kb-list-error').textContent = '';
    renderDocs();
  } catch (err) {
    $('kb-list-error').textContent = `Cannot list the documents: ${err.message}`;
  }
}

function renderDocs() {
  const hits = new Map();
  for (const [i, r] of state.lastRetrieved.entries()) {
    const list = hits.get(r.document) || [];
    list.push({ ...r, fused: i + 1 });
    hits.set(r.document, list);
  }
  const rank = (v) => (v === null || v === undefined ? '—' : v);
  const ul = $('kb-documents');
  ul.replaceChildren(...state.docs.map((d) => {
    const h = hits.get(d.name);
    const info = el('div', { class: 'dinfo' },
      el('div', { class: 'dname', title: d.name, text: d.name }),
      el('div', { class: 'dtitle', title: d.title, text: d.title }));
    if (h) {
      info.append(el('div', { class: 'dhit', text: `retrieved: ${h.map((r) => `chunk ${r.chunk_id}${r.page ? ` p. ${r.page}` : ''} (#${r.fused}; BM25 ${rank(r.bm25_rank)} · vector ${rank(r.vector_rank)} · fact ${rank(r.fact_rank)})${state.lastCitedIds.has(r.chunk_id) ? ', cited' : ''}`).join('; ')}` }));
    }
    const err = el('p', { class: 'error derr', role: 'alert' });
    if (d.id === null || d.id === undefined) {
      // Not stored (yet): an upload still being ingested, or one that failed (the daemon keeps the
      // last failures with their error).
      const failed = d.status === 'failed';
      const progress = d.total ? ` ${d.done}/${d.total}` : '';
      const meta = el('div', { class: 'dmeta', text: failed ? 'not stored' : `${d.status}${progress}…` });
      if (failed) err.textContent = `Upload failed: ${d.error?.message || 'unknown error'}`;
      return el('li', { class: failed ? 'pending failed' : 'pending', 'data-upload-status': d.status }, info, meta, err);
    }
    const meta = el('div', { class: 'dmeta', text: `${d.format} · ${plural(d.pages, 'page')} · ${plural(d.chunks, 'chunk')}` });
    let action;
    if (d.builtin) {
      action = el('span', { class: 'badge', title: 'shipped with LLMaterial; loaded at every start, cannot be deleted', text: 'shipped' });
    } else {
      action = el('button', { type: 'button', class: 'danger', 'aria-label': `Delete ${d.name}`, text: 'Delete' });
      action.addEventListener('click', () => deleteDoc(d, action, err));
    }
    return el('li', { class: h ? 'hit' : '', 'data-doc-id': String(d.id) }, info, meta, action, err);
  }));
  const firstHit = ul.querySelector('li.hit');
  if (firstHit) ul.scrollTop = Math.max(0, firstHit.offsetTop - 4);
}

async function deleteDoc(d, button, err) {
  if (button.dataset.armed !== 'true') {
    button.dataset.armed = 'true';
    button.textContent = 'Confirm delete';
    setTimeout(() => { if (button.isConnected) { button.dataset.armed = ''; button.textContent = 'Delete'; } }, 5000);
    return;
  }
  await withBusy(button, err, async () => {
    await api('DELETE', `/kb/documents/${d.id}`);
    await Promise.all([refreshDocs(), refreshHealth()]);
  });
}

const KB_STAGES = [['parsing', 'parse'], ['chunking', 'chunk'], ['embedding', 'embed'], ['indexing', 'index']];

function progressItem(name) {
  const list = $('kb-progress');
  let li = [...list.children].find((x) => x.dataset.name === name);
  if (!li) {
    li = el('li', { 'data-name': name, 'data-stage': 'queued' },
      el('span', { class: 'pname', title: name, text: name }),
      el('span', { class: 'pstages', 'aria-hidden': 'true' }, ...KB_STAGES.map(([s, label]) => el('span', { 'data-s': s, text: label }))),
      el('span', { class: 'pstate', text: 'queued' }));
    list.append(li);
  }
  return li;
}

function setProgress(li, stage, text, failed) {
  li.dataset.stage = stage;
  li.classList.toggle('failed', !!failed);
  const idx = KB_STAGES.findIndex(([s]) => s === stage);
  for (const [i, span] of [...li.querySelector('.pstages').children].entries()) {
    span.className = stage === 'indexed' || i < idx ? 'done' : i === idx ? 'now' : '';
  }
  li.querySelector('.pstate').textContent = text;
}

export function onKbProgress(m) {
  const li = progressItem(m.document);
  if (li.dataset.stage === 'indexed' || (li.dataset.stage === 'failed' && m.stage !== 'queued')) return;
  const name = m.files > 1 ? ` (file ${m.file} of ${m.files})` : '';
  if (m.stage === 'embedding' && m.total) setProgress(li, 'embedding', `embedding ${m.done}/${m.total} chunks${name}`);
  else if (m.stage === 'indexed') { setProgress(li, 'indexed', `indexed · ${plural(m.chunks, 'chunk')}`); scheduleDocsRefresh(); }
  else if (m.stage === 'failed') setProgress(li, 'failed', m.error?.message || 'failed', true);
  else setProgress(li, m.stage, `${m.stage}${name}`);
}

let docsTimer = null;
function scheduleDocsRefresh() {
  clearTimeout(docsTimer);
  docsTimer = setTimeout(() => { refreshDocs(); refreshHealth(); }, 150);
}

async function uploadDocs(files) {
  if (!files.length) return;
  const label = document.querySelector('label[for="kb-file"]');
  $('kb-progress').replaceChildren();
  await withBusy(label, $('kb-upload-error'), async () => {
    label.classList.add('busy');
    const form = new FormData();
    for (const f of files) { form.append('file', f, f.name); progressItem(f.name); }
    try {
      const r = await api('POST', '/kb/documents', { form });
      reportUpload(r.documents || []);
    } catch (err) {
      if (err.body && err.body.documents) reportUpload(err.body.documents);
      throw err;
    } finally {
      label.classList.remove('busy');
      $('kb-file').value = '';
      await Promise.all([refreshDocs(), refreshHealth()]);
    }
  });
}

function reportUpload(documents) {
  for (const d of documents) {
    const li = progressItem(d.name);
    if (d.status === 'failed') setProgress(li, 'failed', d.error?.message || 'failed', true);
    else {
      const what = d.result === 'unchanged' ? 'unchanged (already in the knowledge base)' : `${d.result || 'indexed'} · ${plural(d.chunks, 'chunk')}`;
      setProgress(li, 'indexed', what + ((d.warnings || []).length ? ` — ${d.warnings.join('; ')}` : ''));
    }
  }
}

export function setupDropzone() {
  const dz = $('dropzone');
  const stop = (e) => { e.preventDefault(); e.stopPropagation(); };
  for (const t of ['dragenter', 'dragover']) dz.addEventListener(t, (e) => { stop(e); dz.classList.add('over'); });
  for (const t of ['dragleave', 'drop']) dz.addEventListener(t, (e) => { stop(e); dz.classList.remove('over'); });
  dz.addEventListener('drop', (e) => uploadDocs([...(e.dataTransfer?.files || [])]));
  // a file dropped elsewhere on the page must not navigate away from it
  window.addEventListener('dragover', (e) => e.preventDefault());
  window.addEventListener('drop', (e) => e.preventDefault());
  $('kb-file').addEventListener('change', () => uploadDocs([...$('kb-file').files]));
}

export async function search(e) {
  e.preventDefault();
  await withBusy($('search-submit'), $('search-error'), async () => {
    const q = $('search-q').value.trim();
    if (!q) throw new Error('Type something to search for.');
    const k = Math.min(50, Math.max(1, parseInt($('search-k').value, 10) || 5));
    const params = new URLSearchParams({ q, k: String(k) });
    const r = await api('GET', `/kb/search?${params}`);
    const ol = $('search-results');
    const rank = (v) => (v === null || v === undefined ? '—' : v);
    ol.replaceChildren(...(r.hits || []).map((h) => {
      const snippet = el('p', { class: 'snippet' });
      snippet.innerHTML = snippetToHtml(h.snippet);
      const pages = h.page_start === h.page_end ? `page ${h.page_start}` : `pages ${h.page_start}–${h.page_end}`;
      const full = el('details', {}, el('summary', { text: 'whole chunk' }), el('div', { class: 'md chunk-text' }));
      full.addEventListener('toggle', () => { if (full.open && !full.dataset.done) { setMarkdown(full.lastChild, h.text); full.dataset.done = '1'; } });
      return el('li', {},
        el('div', { class: 'shead' }, el('strong', { text: h.document }), ` · ${pages} · chunk ${h.chunk_id} · score ${Number(h.score).toFixed(4)} · BM25 ${rank(h.bm25_rank)} · vector ${rank(h.vector_rank)}`),
        el('div', { class: 'hint', text: h.heading || '' }), snippet, full);
    }));
    if (!(r.hits || []).length) ol.replaceChildren(el('li', { class: 'hint', text: 'nothing found' }));
  });
}

// Any retrieved chunk, cited or not, whole: GET /kb/chunks/{id}, in the citations' dialog.
async function openStoredChunk(r, opener) {
  const d = $('chunk-dialog');
  $('chunk-title').textContent = `${r.document} — chunk ${r.chunk_id}`;
  try {
    const c = await api('GET', `/kb/chunks/${r.chunk_id}`);
    $('chunk-meta').textContent = !c.paged ? 'Markdown or text document: no page numbers.'
      : `Pages ${c.page_start}–${c.page_end}${r.page ? `; the query matched on page ${r.page}` : ''}.`;
    setMarkdown($('chunk-text'), c.text || '(no text)');
  } catch (err) {
    $('chunk-meta').textContent = `Cannot open the chunk: ${err.message} (the document may have been replaced or removed).`;
    $('chunk-text').replaceChildren();
  }
  d.showModal();
  d.addEventListener('close', () => opener && opener.focus(), { once: true });
}

export function renderRetrieved(idn) {
  const box = $('retrieved');
  const retrieved = idn.rag ? (idn.retrieved || []) : [];
  state.lastRetrieved = retrieved;
  state.lastCitedIds = new Set((idn.citations || []).map((c) => c.chunk_id));
  for (const li of $('flow').children) li.classList.toggle('lit', !!idn.rag);
  if (!idn.rag) {
    box.replaceChildren(el('p', { class: 'hint', text: 'The last analysis ran without RAG: the reasoner saw no documents.' }));
    renderDocs();
    return;
  }
  const rank = (v) => (v === null || v === undefined ? '—' : `#${v}`);
  const table = el('table', {},
    el('caption', { text: `Retrieved for the last analysis (fused rank order); highlighted rows are cited. Query: “${idn.query || ''}”` }),
    el('thead', {}, el('tr', {}, ...['#', 'document', 'page', 'chunk', 'score', 'BM25', 'vector', 'fact'].map((h) => el('th', { scope: 'col', text: h })))),
    el('tbody', {}, ...retrieved.map((r, i) => el('tr', { class: state.lastCitedIds.has(r.chunk_id) ? 'cited' : '' },
      el('td', { text: String(i + 1) }),
      el('td', { class: 'doc', title: r.document, text: r.document }),
      el('td', { text: r.page ?? '—' }),
      el('td', {}, el('button', { type: 'button', class: 'linkish', 'aria-haspopup': 'dialog', 'aria-label': `Open chunk ${r.chunk_id} of ${r.document}`,
        text: String(r.chunk_id), onclick: (e) => openStoredChunk(r, e.currentTarget) })),
      el('td', { text: Number(r.score).toFixed(4) }),
      el('td', { text: rank(r.bm25_rank) }),
      el('td', { text: rank(r.vector_rank) }),
      el('td', { text: r.fact_rank ? `${rank(r.fact_rank)} ${r.fact_material ? `(${r.fact_material})` : ''}` : '—' })))));
  box.replaceChildren(table);
  renderDocs();
}
