// What the eight parameters and the quality flags are called, their units and how to print them
// (the keys are the contract of shared/docs/conventions.md and docs/api.md §3).

export const PARAMS = [
  { key: 'range_m', name: 'Range', sym: 'R', unit: 'm', digits: 4 },
  { key: 'velocity_mps', name: 'Radial velocity', sym: 'v', unit: 'm/s', digits: 3 },
  { key: 'angle_deg', name: 'Azimuth', sym: 'θ', unit: '°', digits: 2 },
  { key: 'snr_db', name: 'SNR', sym: 'SNR', unit: 'dB', digits: 1 },
  { key: 'rcs_m2', name: 'Radar cross-section', sym: 'σ', unit: 'm²', sig: 3 },
  { key: 'reflection_coefficient', name: 'Reflection coeff.', sym: 'ρ', unit: '', sig: 3 },
  { key: 'fresnel_coefficient', name: 'Fresnel coeff.', sym: 'Γ_f', unit: '', digits: 3 },
  { key: 'relative_permittivity', name: 'Rel. permittivity', sym: 'ε_r', unit: '', sig: 3 },
];

/** Prints x the way the parameter wants it (fixed decimals or significant digits). */
export function fmtNumber(x, p) {
  if (x === null || x === undefined || !Number.isFinite(x)) return '—';
  if (p.digits !== undefined) {
    const s = x.toFixed(p.digits);
    return s === `-${(0).toFixed(p.digits)}` ? (0).toFixed(p.digits) : s;
  }
  const a = Math.abs(x);
  if (a !== 0 && (a < 1e-3 || a >= 1e5)) return x.toExponential(p.sig - 1).replace('e', '×10^').replace(/\^\+?(-?)(\d+)/, (_, s, d) => superscript(s + d));
  return a >= 10 ** p.sig ? x.toFixed(0) : x.toPrecision(p.sig);
}

function superscript(s) {
  const map = { '-': '⁻', 0: '⁰', 1: '¹', 2: '²', 3: '³', 4: '⁴', 5: '⁵', 6: '⁶', 7: '⁷', 8: '⁸', 9: '⁹' };
  return [...s].map((c) => map[c] ?? c).join('');
}

/** "68 %: 0.608 – 0.686", with "∞" for an open upper end. */
export function fmtInterval(iv, p) {
  if (!Array.isArray(iv)) return '68 %: —';
  const lo = fmtNumber(iv[0], p);
  const hi = iv[1] === null ? '∞' : fmtNumber(iv[1], p);
  return `68 %: ${lo} – ${hi}`;
}

// Each flag: when it is good news, bad news or just information, and what it means in words.
export const FLAGS = {
  calibrated: { label: 'calibrated', good: true, text: 'A metal-sphere calibration (radar constant K) was used, so σ, ρ, Γ_f and ε_r could be computed. Without one they stay empty.' },
  background_subtracted: { label: 'background subtracted', good: true, text: 'A capture of the empty scene was subtracted from every chirp, removing static clutter from the table and walls.' },
  conductor_like: { label: 'conductor-like', info: true, text: 'Γ_f ≥ 0.85: the object reflects like a metal. ε_r is then not defined (null).' },
  near_field: { label: 'near field', info: true, text: 'The object is in its own near field (usual on a table top); σ_PEC comes from a near-field physical-optics model rather than a far-field formula.' },
  low_snr: { label: 'low SNR', warn: true, text: 'SNR below 15 dB: the parameters are noisy, their intervals wide.' },
  adc_clipping: { label: 'ADC clipping', warn: true, text: 'ADC samples hit the rails: the echo saturated the receiver and the power (σ, Γ_f) is under-estimated. Move the object further away or lower the RX gain.' },
  fov_edge: { label: 'field-of-view edge', warn: true, text: 'The target sits at the edge of the search window or of the ±60° field of view; range or angle may be cut off.' },
  incidence_outside_model: { label: 'incidence > 40°', warn: true, text: 'The incidence angle is beyond 40°, outside the range where the Fresnel model is trusted.' },
  low_confidence: { label: 'low confidence', warn: true, text: 'Γ_f rests on the weak PRCA assumption (no geometry hint or reference): the peak cell is taken as a flat conductor filling one resolution cell.' },
};

export const NORMALIZATION = {
  geometry: 'σ_PEC (what a perfect conductor of the same shape would return) was computed from the geometry hint you gave.',
  reference: 'σ_PEC was measured from a reference capture of a metal object of the same shape.',
  prca: 'Nothing was known about the shape: the peak cell is taken as a flat conductor filling one resolution cell (low confidence). Give a geometry hint to do better.',
};

export function pct(x) {
  return Number.isFinite(x) ? `${Math.round(x * 100)} %` : '—';
}

/** 2026-12-17T10:11:12Z → 2026-12-17 10:11 */
export function shortTime(utc) {
  return typeof utc === 'string' ? utc.replace('T', ' ').replace(/:\d\dZ$/, '') : '';
}
