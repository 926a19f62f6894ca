// Left panel, Source → Live: start a replay or a DCA1000 source (POST /sources), follow it on /ws
// (`source_status` into the state and counters; `parameters` and `maps` into the same tiles, maps
// and range profile as an upload), stop it, and its actions: identify now, record background,
// calibrate with a sphere.
import { api, withBusy } from './api.mjs';
import { $, el, fileOf } from './dom.mjs';
import { state } from './state.mjs';
import { renderParameters } from './parameters.mjs';
import { renderMaps, clearMaps } from './maps.mjs';
import { refreshCalibrations } from './calibration.mjs';
import { refreshHealth } from './health.mjs';
import { identifyLive } from './analysis.mjs';
import { mmToM } from './source.mjs';

const COUNTERS = [
  ['packets', 'packets'],
  ['lost_packets', 'lost packets'],
  ['out_of_order', 'out of order'],
  ['duplicates', 'duplicates'],
  ['frames', 'frames'],
  ['frames_with_loss', 'frames with loss'],
  ['fps', 'frames/s', 1],
  ['dsp_ms_p50', 'DSP p50 (ms)', 1],
  ['latency_ms_p50', 'latency p50 (ms)', 1],
  ['latency_ms_p99', 'latency p99 (ms)', 1],
];
const BAD = new Set(['lost_packets', 'out_of_order', 'duplicates', 'frames_with_loss']);
const FINAL = new Set(['stopped', 'error']);
const STRIP = 48;   // frames in the recent-frames strip

const live = {
  sources: new Map(),   // id -> last status (GET shape: id, type, state, counters, ...)
  selected: '',
  pending: null,        // the newest parameters message of the selected source, not drawn yet
  pendingMaps: null,
  drawScheduled: false,
  strip: [],            // [{frame, lossBytes}] of the selected source, newest last
};

export function liveActive() {
  return document.querySelector('input[name="source-kind"]:checked')?.value === 'live';
}

function showKind() {
  const isLive = liveActive();
  $('source-form').hidden = isLive;
  $('live-panel').hidden = !isLive;
  if (isLive) refreshSources();
}

function showLiveKind() {
  const replay = document.querySelector('input[name="live-kind"]:checked').value === 'replay';
  $('live-replay').hidden = !replay;
  $('live-dca').hidden = replay;
  $('live-demo-row').hidden = !replay;
}

function onHealth(h) {
  const demo = h && h.demo;
  const sel = $('live-demo-object');
  const previous = sel.value;
  const objects = (demo && demo.objects) || [];
  sel.replaceChildren(...(objects.length
    ? objects.map((o) => el('option', { value: o.name, text: o.name.replace(/_/g, ' ') }))
    : [el('option', { value: '', text: 'no demo dataset' })]));
  if (objects.some((o) => o.name === previous)) sel.value = previous;
  sel.disabled = !objects.length;
  $('live-demo-start').disabled = !objects.length;
  $('live-demo-hint').textContent = objects.length ? `from ${demo.dir}` : 'start the daemon with --demo for these';
  const demoCfg = $('live-cfg-from').querySelector('option[value="demo"]');
  demoCfg.disabled = !(demo && demo.cfg_text);
  if (demoCfg.disabled && $('live-cfg-from').value === 'demo') $('live-cfg-from').value = 'upload';
  if (objects.length && !$('live-capture').value) fillDemo();
}

function demoObject() {
  const demo = state.health && state.health.demo;
  return demo ? (demo.objects || []).find((o) => o.name === $('live-demo-object').value) : null;
}

function fillDemo() {
  const demo = state.health && state.health.demo;
  const o = demoObject();
  if (!demo || !o) return;
  $('live-capture').value = o.capture;
  $('live-background').value = demo.background;
  if (demo.cfg_text) $('live-cfg-from').value = 'demo';
}

async function cfgText() {
  if ($('live-cfg-from').value === 'demo') {
    const text = state.health?.demo?.cfg_text;
    if (!text) throw new Error('The daemon has no demo dataset (start it with --demo), so there is no demo .cfg; choose a .cfg under Upload.');
    return { cfg: text, cfg_name: 'radar.cfg' };
  }
  const f = fileOf('cfg-file');
  if (!f) throw new Error('Choose the radar .cfg under Upload a capture first (or use the demo\'s).');
  return { cfg: await f.text(), cfg_name: f.name };
}

function geometryFor(capture) {
  const o = demoObject();
  if (o && o.capture === capture && o.geometry) return o.geometry;
  const text = $('geometry-json').value.trim();
  if (!text) return undefined;
  try { return JSON.parse(text); } catch { throw new Error('The geometry hint under Upload is not valid JSON.'); }
}

function intOf(id, what) {
  const v = Number($(id).value);
  if (!Number.isInteger(v) || v < 1 || v > 65535) throw new Error(`${what} must be a port number 1–65535.`);
  return v;
}

async function startBody() {
  const kind = document.querySelector('input[name="live-kind"]:checked').value;
  const body = { type: kind, ...(await cfgText()) };
  if (kind === 'replay') {
    const capture = $('live-capture').value.trim();
    if (!capture) throw new Error('Type the capture\'s path on the daemon\'s host (or pick a demo object).');
    const speed = Number($('live-speed').value);
    if (!(speed >= 0.01 && speed <= 100)) throw new Error('The speed must be a number from 0.01 to 100.');
    Object.assign(body, { capture, speed, loop: $('live-loop').checked });
    const bg = $('live-background').value.trim();
    if (bg) body.background = bg;
    const g = geometryFor(capture);
    if (g) body.geometry = g;
  } else {
    Object.assign(body, {
      dca_ip: $('live-dca-ip').value.trim(), host_ip: $('live-host-ip').value.trim(),
      config_port: intOf('live-config-port', 'The config port'), data_port: intOf('live-data-port', 'The data port'),
    });
    const serial = $('live-serial').value.trim();
    if (serial) body.serial_port = serial;
    const text = $('geometry-json').value.trim();
    if (text) body.geometry = geometryFor('');
  }
  return body;
}

async function startSource(e) {
  if (e) e.preventDefault();
  await withBusy([$('live-start'), $('live-demo-start')], $('live-error'), async () => {
    const body = await startBody();
    const r = await api('POST', '/sources', { json: body });
    const known = live.sources.get(r.id);
    live.sources.set(r.id, { ...(known || {}), id: r.id, type: r.type, state: known?.state && known.state !== 'starting' ? known.state : r.state, spec: { ...body, cfg: undefined } });
    select(r.id);
  });
}

async function startDemo() {
  fillDemo();
  document.querySelector('input[name="live-kind"][value="replay"]').checked = true;
  showLiveKind();
  await startSource();
}

function select(id) {
  if (live.selected !== id) {
    live.selected = id;
    live.pending = null;
    live.pendingMaps = null;
    live.strip = [];
    $('live-frame').textContent = '—';
    $('live-frame').dataset.frame = '';
    $('live-loss').hidden = true;
    drawStrip();
    if (id) clearMaps('waiting for the source\'s next maps');
  }
  renderList();
  renderStatus();
}

function renderList() {
  const sel = $('live-source');
  const ids = [...live.sources.keys()];
  sel.replaceChildren(...(ids.length ? ids.map((id) => {
    const s = live.sources.get(id);
    return el('option', { value: id, text: `${id} · ${s.type || ''} · ${s.state || ''}` });
  }) : [el('option', { value: '', text: 'none yet' })]));
  sel.value = live.selected || '';
}

function fmtCounter(v, digits) {
  if (typeof v !== 'number' || !Number.isFinite(v)) return '—';
  return digits ? v.toFixed(digits) : String(v);
}

function renderStatus() {
  const s = live.sources.get(live.selected);
  const pill = $('live-state');
  pill.dataset.state = s ? s.state : 'none';
  pill.textContent = s ? s.state : 'no source';
  const running = !!s && !FINAL.has(s.state);
  $('live-stop').disabled = !running;
  for (const id of ['live-identify', 'live-background-rec', 'live-calibrate']) $(id).disabled = !running;
  $('live-status-error').textContent = s && s.error ? `Error: ${s.error}` : s && s.analysis_error ? `Analysis: ${s.analysis_error}` : '';
  $('live-warnings').replaceChildren(...((s && s.warnings) || []).map((w) => el('li', { text: w })));
  const spec = (s && s.spec) || {};
  $('live-info').textContent = s ? [
    s.type === 'replay' ? `replay of ${spec.capture ?? '?'}${spec.speed ? ` at ${spec.speed}×` : ''}${spec.loop ? ', looping' : ''}` : `DCA1000 ${spec.dca_ip ?? ''}`,
    Number.isFinite(s.loops) ? `${s.loops} loops` : null,
    s.fpga_version ? `FPGA ${s.fpga_version}` : null,
    Number.isFinite(s.receive_buffer_bytes) && s.receive_buffer_bytes ? `receive buffer ${Math.round(s.receive_buffer_bytes / 1024)} KiB` : null,
    s.background ? `background ${s.background}` : (s.counters ? 'no background' : null),
    s.calibration ? `calibration #${s.calibration}` : (s.counters ? 'uncalibrated' : null),
  ].filter(Boolean).join(' · ') : 'Start a replay or a DCA1000 above; its state, counters and parameters appear here.';
  const c = (s && s.counters) || {};
  $('live-counters').replaceChildren(...COUNTERS.map(([key, label, digits]) => {
    const v = c[key];
    const bad = BAD.has(key) && typeof v === 'number' && v > 0;
    const text = key === 'lost_packets' && bad && c.lost_bytes ? `${v} (${c.lost_bytes} B)` : fmtCounter(v, digits);
    return el('div', { class: bad ? 'bad' : '' },
      el('dt', { text: label }),
      el('dd', { 'data-testid': `counter-${key}`, 'data-value': typeof v === 'number' ? String(v) : '', text }));
  }));
}

function onStatus(m) {
  const id = m.source;
  const s = { ...(live.sources.get(id) || {}), ...m, id, type: m.source_type };
  delete s.source; delete s.source_type;
  live.sources.set(id, s);
  if (!live.selected) live.selected = id;
  if (id === live.selected) renderStatus();
  renderList();
}

function drawStrip() {
  const box = $('live-strip');
  box.replaceChildren(...live.strip.map((f) => el('span', {
    class: f.lossBytes ? 'loss' : '',
    title: f.lossBytes ? `frame ${f.frame}: ${f.lossBytes} bytes lost` : `frame ${f.frame}`,
  })));
  const lossy = live.strip.filter((f) => f.lossBytes).length;
  box.dataset.lossy = String(lossy);
  box.setAttribute('aria-label', live.strip.length
    ? `Recent frames: the last ${live.strip.length}, ${lossy} with loss (marked red)`
    : 'Recent frames: none yet');
}

function scheduleDraw() {
  if (live.drawScheduled) return;
  live.drawScheduled = true;
  requestAnimationFrame(() => {
    live.drawScheduled = false;
    if (!liveActive()) return;
    const m = live.pending;
    live.pending = null;
    if (m) {
      const lossBytes = m.loss ? m.loss.bytes : 0;
      renderParameters(m.parameters, m.uncertainty, m.flags, null,
        `live ${m.source} · frame ${m.frame}${Array.isArray(m.frames) && m.frames[0] !== m.frames[1] ? ` (frames ${m.frames[0]}–${m.frames[1]})` : ''}${lossBytes ? ' · with loss' : ''}`,
        { flash: false });
      const out = $('live-frame');
      out.textContent = String(m.frame);
      out.dataset.frame = String(m.frame);
      const mark = $('live-loss');
      mark.hidden = !lossBytes;
      mark.textContent = lossBytes ? `this frame had loss: ${lossBytes} bytes missing` : '';
      $('params').classList.toggle('lossy', !!lossBytes);
      drawStrip();
    }
    const maps = live.pendingMaps;
    live.pendingMaps = null;
    if (maps) renderMaps(maps);
  });
}

/** /ws messages tagged with a source and no job: parameters, maps, source_status. */
export function onLiveMessage(m) {
  if (m.type === 'source_status') return onStatus(m);
  if (m.source !== live.selected) {
    if (!live.sources.has(m.source)) live.sources.set(m.source, { id: m.source, state: 'streaming' });
    return;
  }
  if (m.type === 'parameters') {
    // every frame goes into the strip (loss marked); only the newest is drawn per animation frame
    live.strip.push({ frame: m.frame, lossBytes: m.loss ? m.loss.bytes : 0 });
    if (live.strip.length > STRIP) live.strip.splice(0, live.strip.length - STRIP);
    live.pending = m;
    scheduleDraw();
  } else if (m.type === 'maps') {
    live.pendingMaps = m;
    scheduleDraw();
  }
}

export async function refreshSources() {
  try {
    const r = await api('GET', '/sources');
    for (const s of r.sources || []) live.sources.set(s.id, { ...(live.sources.get(s.id) || {}), ...s });
    if (!live.selected && live.sources.size) live.selected = [...live.sources.keys()].pop();
    renderList();
    renderStatus();
  } catch (err) {
    $('live-error').textContent = `Cannot list the sources: ${err.message}`;
  }
}

async function stopSource() {
  const id = live.selected;
  if (!id) return;
  await withBusy($('live-stop'), $('live-stop-error'), async () => {
    const s = await api('DELETE', `/sources/${encodeURIComponent(id)}`);
    live.sources.set(id, { ...(live.sources.get(id) || {}), ...s });
    renderList();
  });
  renderStatus();   // after withBusy, which re-enables its button
}

function framesOf(id) {
  const n = Number($(id).value);
  if (!Number.isInteger(n) || n < 1 || n > 64) throw new Error('The number of frames must be a whole number 1–64.');
  return n;
}

async function recordBackground() {
  const id = live.selected;
  $('live-action-msg').textContent = '';
  await withBusy($('live-background-rec'), $('live-action-error'), async () => {
    const frames = framesOf('live-bg-frames');
    $('live-action-msg').textContent = `recording the background from the next ${frames} frames…`;
    const r = await api('POST', `/sources/${encodeURIComponent(id)}/background`, { json: { frames } }).catch((e) => { $('live-action-msg').textContent = ''; throw e; });
    $('live-action-msg').textContent = `Background recorded: ${r.background} (${r.frames} frames); subtracted from now on.`;
  });
  renderStatus();
}

async function calibrateLive() {
  const id = live.selected;
  $('live-action-msg').textContent = '';
  await withBusy($('live-calibrate'), $('live-action-error'), async () => {
    const mm = Number($('live-sphere-mm').value);
    if (!(mm > 0 && mm <= 1000)) throw new Error('The sphere diameter must be a number of millimetres in (0, 1000].');
    const frames = framesOf('live-cal-frames');
    $('live-action-msg').textContent = `calibrating from the next ${frames} frames…`;
    const c = await api('POST', `/sources/${encodeURIComponent(id)}/calibration`, { json: { sphere_diameter_m: mmToM(mm), frames, activate: true, name: `live sphere ${mm} mm (${id})` } })
      .catch((e) => { $('live-action-msg').textContent = ''; throw e; });
    $('live-action-msg').textContent = `Calibration #${c.id} "${c.name}" made active (K = ${Number(c.calibration?.k_m2).toExponential(3)} m²).`;
    await Promise.all([refreshCalibrations(), refreshHealth()]);
  });
  renderStatus();
}

async function identifyNow() {
  $('live-action-msg').textContent = '';
  let frames;
  try { frames = framesOf('live-identify-frames'); } catch (e) { $('live-action-error').textContent = e.message; return; }
  $('live-action-msg').textContent = 'identifying: follow it in Step 2 on the right';
  await identifyLive(live.selected, frames, $('live-identify'), $('live-action-error'));
  renderStatus();
}

export function setupLive() {
  for (const r of document.querySelectorAll('input[name="source-kind"]')) r.addEventListener('change', showKind);
  for (const r of document.querySelectorAll('input[name="live-kind"]')) r.addEventListener('change', showLiveKind);
  $('live-demo-object').addEventListener('change', fillDemo);
  $('live-demo-start').addEventListener('click', startDemo);
  $('live-form').addEventListener('submit', startSource);
  $('live-source').addEventListener('change', () => select($('live-source').value));
  $('live-stop').addEventListener('click', stopSource);
  $('live-identify').addEventListener('click', identifyNow);
  $('live-background-rec').addEventListener('click', recordBackground);
  $('live-calibrate').addEventListener('click', calibrateLive);
  window.addEventListener('llmaterial:health', (e) => onHealth(e.detail));
  onHealth(null);
  showLiveKind();
  showKind();
  renderStatus();
}
