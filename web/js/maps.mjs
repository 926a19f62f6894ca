// Left panel: range-Doppler and range-azimuth heatmaps (from the `maps` message) and the range profile.
import uPlot from '../vendor/uplot/uPlot.esm.js';
import { drawHeatmap, columnNearest } from './heatmap.mjs';
import { $, el } from './dom.mjs';
import { state } from './state.mjs';

export function renderMaps(m) {
  state.lastMaps = m;
  const t = m.target || {};
  const maxRange = Math.max(3, Math.min(10, (t.range_m || 0) * 2 + 1, 5));
  state.heat = {
    rd: drawHeatmap($('rd-map'), m.rd, { xLabel: 'radial velocity (m/s)', yLabel: 'range (m)', maxRange, target: { x: t.velocity_mps, y: t.range_m } }),
    ra: drawHeatmap($('ra-map'), m.ra, { xLabel: 'azimuth (°)', yLabel: 'range (m)', maxRange, target: { x: t.angle_deg, y: t.range_m } }),
  };
  const where = Number.isFinite(t.range_m) ? `target at ${t.range_m.toFixed(3)} m, ${Number(t.angle_deg).toFixed(1)}°, ${Number(t.velocity_mps).toFixed(2)} m/s` : 'no target';
  $('rd-map').setAttribute('aria-label', `Range–Doppler map in dB, range 0 to ${maxRange} m; ${where}`);
  $('ra-map').setAttribute('aria-label', `Range–azimuth map in dB, range 0 to ${maxRange} m; ${where}`);
  renderProfile(m, maxRange);
}

function renderProfile(m, maxRange) {
  const t = m.target || {};
  const col = columnNearest(m.rd, Number.isFinite(t.velocity_mps) ? t.velocity_mps : 0);
  const xs = [], ys = [];
  m.rd.rows.values.forEach((r, i) => { if (r <= maxRange) { xs.push(r); ys.push(col.values[i]); } });
  $('profile-hint').textContent = `(the range–Doppler map at v = ${col.at.toFixed(2)} m/s, the target's Doppler; dB)`;
  const box = $('range-profile');
  box.setAttribute('aria-label', `Range profile: power in dB against range 0 to ${maxRange} m; peak marked at the target's range ${Number.isFinite(t.range_m) ? t.range_m.toFixed(3) : '?'} m`);
  const width = Math.max(300, box.clientWidth);
  const targetLine = {
    hooks: {
      draw: [(u) => {
        if (!Number.isFinite(t.range_m)) return;
        const x = u.valToPos(t.range_m, 'x', true);
        const g = u.ctx;
        g.save();
        g.strokeStyle = '#a4161a';
        g.setLineDash([5, 4]);
        g.lineWidth = 1.5 * devicePixelRatio;
        g.beginPath(); g.moveTo(x, u.bbox.top); g.lineTo(x, u.bbox.top + u.bbox.height); g.stroke();
        g.fillStyle = '#a4161a';
        g.font = `${11 * devicePixelRatio}px system-ui, sans-serif`;
        g.textAlign = 'left';
        g.fillText(`  target ${t.range_m.toFixed(3)} m`, x, u.bbox.top + u.bbox.height * 0.45);
        g.restore();
      }],
    },
  };
  const opts = {
    width, height: 190,
    plugins: [targetLine],
    scales: { x: { time: false } },
    series: [
      { label: 'range (m)', value: (u, v) => (v === null || v === undefined ? '—' : `${v.toFixed(3)} m`) },
      { label: 'power (dB)', stroke: '#1f4e8c', width: 2, fill: 'rgba(31,78,140,0.08)', value: (u, v) => (v === null || v === undefined ? '—' : `${v.toFixed(1)} dB`) },
    ],
    axes: [
      { label: 'range (m)', labelSize: 18, size: 36, stroke: '#1b2330' },
      { label: 'dB', labelSize: 18, size: 48, stroke: '#1b2330' },
    ],
    legend: { live: true },
    cursor: { drag: { x: false, y: false } },
  };
  if (state.profilePlot) state.profilePlot.destroy();
  box.replaceChildren();
  state.profilePlot = new uPlot(opts, [xs, ys], box);
}

export function clearMaps(reason) {
  for (const id of ['rd-map', 'ra-map']) {
    const c = $(id);
    const g = c.getContext('2d');
    g.setTransform(1, 0, 0, 1, 0, 0);
    g.clearRect(0, 0, c.width, c.height);
    g.fillStyle = '#5d6878';
    g.font = `${13 * (window.devicePixelRatio || 1)}px system-ui, sans-serif`;
    g.textAlign = 'center';
    g.fillText(reason, c.width / 2, c.height / 2);
    c.setAttribute('aria-label', `${id === 'rd-map' ? 'Range–Doppler' : 'Range–azimuth'} map: ${reason}`);
  }
  if (state.profilePlot) { state.profilePlot.destroy(); state.profilePlot = null; }
  $('range-profile').replaceChildren(el('div', { class: 'empty', text: reason }));
  $('range-profile').setAttribute('aria-label', `Range profile: ${reason}`);
  state.lastMaps = null;
  state.heat = null;
}

// Hovering a map reads out the cell under the pointer in its caption.
export function setupMapReadout() {
  for (const [id, key, caption, xUnit] of [['rd-map', 'rd', 'Range–Doppler', 'm/s'], ['ra-map', 'ra', 'Range–azimuth', '°']]) {
    const canvas = $(id);
    const cap = canvas.parentElement.querySelector('figcaption');
    canvas.addEventListener('mousemove', (e) => {
      const cell = state.heat && state.heat[key] && state.heat[key].cellAt(e.offsetX, e.offsetY);
      cap.textContent = cell ? `${caption}: ${cell.y.toFixed(2)} m, ${cell.x.toFixed(xUnit === '°' ? 1 : 2)}${xUnit === '°' ? '°' : ` ${xUnit}`} → ${cell.db.toFixed(1)} dB` : caption;
    });
    canvas.addEventListener('mouseleave', () => { cap.textContent = caption; });
  }
}
