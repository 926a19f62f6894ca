// The LLMaterial dashboard: wires the page to the daemon's REST API and its /ws events.
// Everything the page shows comes from docs/api.md; nothing here invents data the daemon lacks.
import { api, withBusy } from './api.mjs';
import { LiveLink } from './ws.mjs';
import { $, el, fileOf } from './dom.mjs';
import { state } from './state.mjs';
import { refreshHealth, setBackend } from './health.mjs';
import { showDims, formToTextarea, textareaToForm, bindFileName } from './source.mjs';
import { buildParamTiles, renderFlags } from './parameters.mjs';
import { renderMaps, clearMaps, setupMapReadout } from './maps.mjs';
import { refreshCalibrations, showCalibrationDetails, activateCalibration, calibrate } from './calibration.mjs';
import { refreshDocs, onKbProgress, setupDropzone, search } from './knowledge.mjs';
import { setupLive, onLiveMessage, refreshSources } from './live.mjs';
import { resetReasoning, clearResult, startIdentify, measureOnly, compareRag, refreshHistory, scheduleHistoryRefresh } from './analysis.mjs';

function onWsState(s, info) {
  const pill = $('ws-state');
  pill.dataset.state = s;
  pill.dataset.connects = String(info.connects ?? pill.dataset.connects ?? 0);
  if (s === 'open') {
    pill.textContent = 'connected';
    if (info.connects > 1) refreshAll();
  } else if (s === 'reconnecting') {
    pill.textContent = info.delay_ms ? `reconnecting in ${(info.delay_ms / 1000).toFixed(1)} s` : 'reconnecting…';
  } else {
    pill.textContent = 'connecting…';
  }
}

function onWsMessage(m) {
  if (m.type === 'kb_progress') return onKbProgress(m);
  if (m.type === 'result') scheduleHistoryRefresh();
  if (!m.job) {
    if (m.source) onLiveMessage(m);
    return;
  }
  const job = state.jobs.get(m.job);
  if (job) {
    job.onMessage(m);
  } else {
    const list = state.buffered.get(m.job) || [];
    list.push(m);
    state.buffered.set(m.job, list);
    if (state.buffered.size > 16) state.buffered.delete(state.buffered.keys().next().value);
  }
}

const live = new LiveLink(`${location.protocol === 'https:' ? 'wss' : 'ws'}://${location.host}/ws`, {
  onMessage: onWsMessage,
  onState: onWsState,
});
state.linkOpen = () => live.isOpen;

// A daemon with a token answers 401 until this browser has the login cookie (POST /login).
function setupLogin() {
  window.addEventListener('llmaterial:unauthorized', () => {
    const form = $('login');
    if (!form.hidden) return;
    form.hidden = false;
    $('login-token').focus();
  });
  $('login').addEventListener('submit', (e) => {
    e.preventDefault();
    withBusy($('login-submit'), $('login-error'), async () => {
      const token = $('login-token').value.trim();
      if (!token) throw new Error('Type the token (the contents of the daemon\'s --token-file).');
      await api('POST', '/login', { json: { token } });
      $('login-token').value = '';
      $('login').hidden = true;
      await refreshAll();
      live.retryNow();
    });
  });
}

function refreshAll() {
  return Promise.all([refreshHealth(), refreshDocs(), refreshCalibrations(), refreshHistory(), refreshSources()]);
}

function init() {
  buildParamTiles();
  clearMaps('no measurement yet');
  resetReasoning();
  clearResult();
  renderFlags({});
  $('flags').replaceChildren(el('li', { class: 'hint', text: 'appear with the first measurement' }));

  bindFileName('capture-file', 'capture-file-name', 'no file');
  bindFileName('cfg-file', 'cfg-file-name', 'none');
  bindFileName('background-file', 'background-file-name', 'none');
  bindFileName('sphere-file', 'sphere-file-name', 'no file');
  for (const input of document.querySelectorAll('#source-form .geometry input')) {
    if (input.id !== 'geometry-file') input.addEventListener('input', formToTextarea);
  }
  $('geometry-json').addEventListener('input', textareaToForm);
  $('geometry-file').addEventListener('change', async () => {
    const f = fileOf('geometry-file');
    if (!f) return;
    $('geometry-json').value = (await f.text()).trim();
    textareaToForm();
    $('geometry-file').value = '';
  });
  showDims();
  $('source-form').addEventListener('submit', (e) => e.preventDefault());
  $('measure-only').addEventListener('click', measureOnly);
  $('start').addEventListener('click', startIdentify);
  $('compare').addEventListener('click', compareRag);
  $('top-k').addEventListener('input', () => { $('flow-k').textContent = $('top-k').value || '6'; });
  $('rag').addEventListener('change', () => { $('flow').classList.toggle('off', !$('rag').checked); });
  setupDropzone();
  setupLogin();
  setupMapReadout();
  setupLive();
  $('search-form').addEventListener('submit', search);
  $('cal-select').addEventListener('change', showCalibrationDetails);
  $('cal-activate').addEventListener('click', activateCalibration);
  $('cal-form').addEventListener('submit', calibrate);
  $('history-refresh').addEventListener('click', () => withBusy($('history-refresh'), $('history-error'), refreshHistory));
  $('chunk-close').addEventListener('click', () => $('chunk-dialog').close());
  document.querySelector('.skip').addEventListener('click', (e) => { e.preventDefault(); $('step1').focus(); });

  let resizeTimer = null;
  window.addEventListener('resize', () => {
    clearTimeout(resizeTimer);
    resizeTimer = setTimeout(() => { if (state.lastMaps) renderMaps(state.lastMaps); }, 150);
  });

  setBackend('builtin', true);
  refreshAll();
  live.start();
}

init();
