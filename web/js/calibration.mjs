// Left panel: the calibration in use, switching it, and calibrating from a sphere capture.
import { api, withBusy } from './api.mjs';
import { shortTime } from './format.mjs';
import { $, el, fileOf } from './dom.mjs';
import { state } from './state.mjs';
import { refreshHealth } from './health.mjs';
import { mmToM } from './source.mjs';

let calSeq = 0;  // only the latest of overlapping refreshes paints (see health.mjs)

export async function refreshCalibrations() {
  const mine = ++calSeq;
  try {
    const r = await api('GET', '/calibrations');
    if (mine !== calSeq) return;
    state.calibrations = r.calibrations || [];
    state.activeCalibration = r.active;
    $('cal-error').textContent = '';
    const sel = $('cal-select');
    const previous = sel.value;
    sel.replaceChildren(...(state.calibrations.length ? state.calibrations.map((c) => el('option', {
      value: String(c.id), selected: c.active,
      text: `#${c.id} ${c.name}${c.active ? ' (active)' : ''}`,
    })) : [el('option', { value: '', text: 'none — results are uncalibrated' })]));
    if (previous && state.calibrations.some((c) => String(c.id) === previous && !c.active)) sel.value = previous;
    showCalibrationDetails();
  } catch (err) {
    $('cal-error').textContent = `Cannot list the calibrations: ${err.message}`;
  }
}

export function showCalibrationDetails() {
  const c = state.calibrations.find((x) => String(x.id) === $('cal-select').value);
  $('cal-activate').disabled = !c || c.active;
  if (!c) { $('cal-details').textContent = 'Without a calibration σ, ρ, Γ_f and ε_r stay empty (unless a reference capture is given).'; return; }
  const k = c.calibration || {};
  $('cal-details').textContent = [
    `K = ${c.k_m2.toExponential(3)} m²${Number.isFinite(k.k_rel_uncertainty) ? ` (±${(k.k_rel_uncertainty * 100).toFixed(1)} %)` : ''}`,
    Number.isFinite(k.sphere_diameter_m) ? `sphere ${(k.sphere_diameter_m * 1000).toFixed(1)} mm` : null,
    Number.isFinite(k.range_m) ? `at ${k.range_m.toFixed(3)} m` : null,
    Number.isFinite(k.snr_db) ? `SNR ${k.snr_db.toFixed(1)} dB` : null,
    `radar config ${c.fingerprint}`,
    shortTime(c.created_utc),
    c.active ? 'in use' : 'not in use',
  ].filter(Boolean).join(' · ');
}

export async function activateCalibration() {
  await withBusy($('cal-activate'), $('cal-error'), async () => {
    const id = parseInt($('cal-select').value, 10);
    await api('PUT', '/calibrations/active', { json: { id } });
    await Promise.all([refreshCalibrations(), refreshHealth()]);
  });
}

export async function calibrate(e) {
  e.preventDefault();
  await withBusy($('cal-submit'), $('cal-form-error'), async () => {
    const sphere = fileOf('sphere-file');
    if (!sphere) throw new Error('Choose the sphere capture first.');
    const mm = parseFloat($('sphere-diameter').value);
    if (!(mm > 0 && mm <= 1000)) throw new Error('The sphere diameter must be a number of millimetres in (0, 1000].');
    const form = new FormData();
    form.append('capture', sphere, sphere.name);
    form.append('sphere_diameter_m', String(mmToM(mm)));
    const cfg = fileOf('cfg-file');
    if (cfg) form.append('config', cfg, cfg.name);
    const bg = fileOf('background-file');
    if (bg) form.append('background', bg, bg.name);
    const name = $('cal-name').value.trim();
    if (name) form.append('name', name);
    const c = await api('POST', '/calibrations', { form });
    if ($('cal-make-active').checked) await api('PUT', '/calibrations/active', { json: { id: c.id } });
    await Promise.all([refreshCalibrations(), refreshHealth()]);
    $('cal-select').value = String(c.id);
    showCalibrationDetails();
  });
}
