// Left panel, Source: the capture, .cfg, background and the geometry form <-> geometry JSON.
import { $, fmtBytes, fileOf } from './dom.mjs';

const DIMS = { sphere: ['radius_m'], cylinder: ['radius_m', 'height_m'], plate: ['width_m', 'height_m'], box: ['width_m', 'height_m', 'depth_m'] };
const DIM_INPUT = { radius_m: 'dim-radius', width_m: 'dim-width', height_m: 'dim-height', depth_m: 'dim-depth', wall_thickness_m: 'dim-wall' };
export const mmToM = (mm) => Number((mm / 1000).toPrecision(6));
const mToMm = (m) => Number((m * 1000).toPrecision(6));

function currentShape() {
  return document.querySelector('input[name="shape"]:checked').value;
}

export function showDims() {
  const shape = currentShape();
  const dims = $('dims');
  dims.hidden = shape === 'none';
  for (const label of dims.querySelectorAll('label[data-dim]')) {
    const k = label.dataset.dim;
    label.hidden = !(k === 'wall_thickness_m' || (DIMS[shape] || []).includes(k));
  }
}

function geometryFromForm() {
  const shape = currentShape();
  if (shape === 'none') return '';
  const g = { shape };
  for (const k of DIMS[shape]) {
    const v = parseFloat($(DIM_INPUT[k]).value);
    if (Number.isFinite(v)) g[k] = mmToM(v);
  }
  const fill = document.querySelector('input[name="fill"]:checked').value;
  const wall = parseFloat($('dim-wall').value);
  if (fill === 'hollow') g.hollow = true;
  if (fill === 'solid') g.solid = true;
  if (Number.isFinite(wall) && fill !== 'solid') g.wall_thickness_m = mmToM(wall);
  return JSON.stringify(g);
}

export function formToTextarea() {
  showDims();
  $('geometry-json').value = geometryFromForm();
  validateGeometry();
}

export function textareaToForm() {
  const g = validateGeometry();
  if (!g) return;
  const radio = document.querySelector(`input[name="shape"][value="${CSS.escape(g.shape || 'none')}"]`);
  if (radio) radio.checked = true;
  for (const [k, id] of Object.entries(DIM_INPUT)) if (typeof g[k] === 'number') $(id).value = mToMm(g[k]);
  const fill = g.hollow === true || g.solid === false || g.wall_thickness_m ? 'hollow' : g.solid === true || g.hollow === false ? 'solid' : 'unset';
  document.querySelector(`input[name="fill"][value="${fill}"]`).checked = true;
  showDims();
}

/** Parses the geometry textarea; answers the object, {} when empty, or null (error shown) when invalid. */
function validateGeometry() {
  const ta = $('geometry-json');
  const text = ta.value.trim();
  const err = $('geometry-error');
  err.textContent = '';
  ta.removeAttribute('aria-invalid');
  if (!text) return {};
  try {
    const g = JSON.parse(text);
    if (!g || typeof g !== 'object' || Array.isArray(g)) throw new Error('it must be a JSON object such as {"shape": "sphere", "radius_m": 0.0315}');
    if (!DIMS[g.shape]) throw new Error(`"shape" must be one of sphere, cylinder, plate, box (got ${JSON.stringify(g.shape)})`);
    const missing = DIMS[g.shape].filter((k) => typeof g[k] !== 'number');
    if (missing.length) throw new Error(`a ${g.shape} needs ${missing.join(' and ')} (metres)`);
    return g;
  } catch (e) {
    err.textContent = `Geometry: ${e instanceof SyntaxError ? `not valid JSON (${e.message})` : e.message}`;
    ta.setAttribute('aria-invalid', 'true');
    return null;
  }
}

export function bindFileName(inputId, nameId, empty) {
  $(inputId).addEventListener('change', () => {
    const f = fileOf(inputId);
    $(nameId).textContent = f ? `${f.name} (${fmtBytes(f.size)})` : empty;
  });
}

/** The measurement part of the form (capture, config, background, geometry), or throws in words. */
export function measurementForm() {
  const capture = fileOf('capture-file');
  if (!capture) throw new Error('Choose a capture file first (Source, on the left).');
  const g = validateGeometry();
  if (g === null) throw new Error('The geometry hint is not valid; see the message under it.');
  const form = new FormData();
  form.append('capture', capture, capture.name);
  const cfg = fileOf('cfg-file');
  if (cfg) form.append('config', cfg, cfg.name);
  const bg = fileOf('background-file');
  if (bg) form.append('background', bg, bg.name);
  const text = $('geometry-json').value.trim();
  if (text) form.append('geometry', text);
  return form;
}
