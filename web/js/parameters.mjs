// Left panel: the eight parameters with units and 68 % intervals, and the quality flags.
import { PARAMS, FLAGS, NORMALIZATION, fmtNumber, fmtInterval } from './format.mjs';
import { $, el, fmtBytes } from './dom.mjs';

export function buildParamTiles() {
  $('params').replaceChildren(...PARAMS.map((p) => el('div', { class: 'param null', id: `param-${p.key}`, 'data-testid': `param-${p.key}`, 'data-value': '' },
    el('div', { class: 'name' }, el('span', { text: p.name }), el('span', { class: 'sym', text: p.sym })),
    el('div', { class: 'value' }, el('span', { class: 'num', text: '—' }), p.unit && p.unit !== '°' ? ' ' : null, el('span', { class: 'u', text: p.unit })),
    el('div', { class: 'ci', text: '68 %: —' }))));
}

/** Fills the eight tiles; `flash: false` (a live source, many times a second) skips the highlight. */
export function renderParameters(parameters, uncertainty, flags, notes, origin, { flash = true } = {}) {
  for (const p of PARAMS) {
    const tile = $(`param-${p.key}`);
    const v = parameters ? parameters[p.key] : null;
    const has = typeof v === 'number';
    tile.dataset.value = has ? String(v) : '';
    tile.classList.toggle('null', !has);
    tile.querySelector('.num').textContent = has ? fmtNumber(v, p) : '—';
    tile.querySelector('.ci').textContent = has ? fmtInterval(uncertainty && uncertainty[p.key], p) : (flags && flags.calibrated === false && ['rcs_m2', 'reflection_coefficient'].includes(p.key) ? 'needs a calibration' : 'not available');
    tile.title = `${p.name}${p.unit ? ` (${p.unit})` : ''}: ${has ? String(v) : 'null'}`;
    if (!flash) continue;
    tile.classList.remove('fresh');
    void tile.offsetWidth;
    tile.classList.add('fresh');
  }
  if (origin) $('params-origin').textContent = origin;
  renderFlags(flags || {});
  $('notes').replaceChildren(...(notes || []).map((n) => el('li', { text: n })));
  $('capture-info').textContent = '';
}

function flagChip(key, text, description, kind) {
  const tipId = `flag-tip-${key}`;
  return el('li', { class: `flag ${kind}` },
    el('span', { tabindex: '0', 'aria-describedby': tipId, text }),
    el('span', { class: 'tip', role: 'tooltip', id: tipId, text: description }));
}

export function renderFlags(flags) {
  const items = [];
  if (flags.normalization) {
    items.push(flagChip('normalization', `normalisation: ${flags.normalization}`, NORMALIZATION[flags.normalization] || 'How σ_PEC was obtained.', flags.normalization === 'prca' ? 'on-warn' : 'on-info'));
  }
  for (const [key, f] of Object.entries(FLAGS)) {
    if (typeof flags[key] !== 'boolean') continue;
    const on = flags[key];
    let kind = '';
    if (f.good) kind = on ? 'on-good' : 'on-warn';
    else if (on) kind = f.warn ? 'on-warn' : 'on-info';
    const text = f.good ? (on ? f.label : `not ${f.label}`) : `${f.label}: ${on ? 'yes' : 'no'}`;
    items.push(flagChip(key, text, f.text, kind));
  }
  if (flags.polarization) {
    const inc = Number.isFinite(flags.incidence_deg) ? `, incidence ${flags.incidence_deg.toFixed(1)}°` : '';
    items.push(flagChip('polarization', `Fresnel ${String(flags.polarization).toUpperCase()}${inc}`,
      `ε_r comes from the ${String(flags.polarization).toUpperCase()} Fresnel equation at incidence ψ = ${flags.incidence_deg ?? '?'}° (0 for spheres and cylinders, the azimuth for plates and boxes).`, ''));
  }
  $('flags').replaceChildren(...items);
}

/** One line on what was decoded and how long it took (capture, its config, σ_PEC, timings). */
export function renderCapture(capture, timings) {
  const c = capture || {};
  const cfg = c.config || {};
  const parts = [
    Number.isFinite(c.frames) ? `${c.frames} frames` : null,
    Number.isFinite(c.bytes) ? fmtBytes(c.bytes) : null,
    c.layout?.name || null,
    cfg.source ? `cfg ${cfg.source}` : null,
    Number.isFinite(cfg.range_resolution_m) ? `ΔR ${(cfg.range_resolution_m * 100).toFixed(1)} cm` : null,
    Number.isFinite(c.beamwidth_deg) ? `beam ${c.beamwidth_deg.toFixed(1)}°` : null,
    Number.isFinite(c.sigma_pec_m2) ? `σ_PEC ${c.sigma_pec_m2.toPrecision(3)} m²` : null,
    c.background ? `background ${c.background}` : 'no background',
    timings && Number.isFinite(timings.total) ? `${timings.total.toFixed(0)} ms` : null,
  ].filter(Boolean);
  $('capture-info').textContent = parts.length ? `Capture: ${parts.join(' · ')}` : '';
  const warnings = [...(c.warnings || []), ...(cfg.warnings || [])];
  for (const w of warnings) $('notes').append(el('li', { text: w }));
}
