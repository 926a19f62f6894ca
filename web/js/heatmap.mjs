// Range–Doppler / range–azimuth heatmaps on a canvas: viridis colour map, axes in metres,
// m/s and degrees, a colour bar in dB and the target ringed. Cells are drawn between the
// midpoints of their axis values, so a non-uniform grid (the azimuth axis) lands where it belongs.

// viridis as a degree-6 polynomial fit (Matt Zucker's fit of matplotlib's table), t in [0, 1].
const C = [
  [0.2777273272234177, 0.005407344544966578, 0.3340998053353061],
  [0.1050930431085774, 1.404613529898575, 1.384590162594685],
  [-0.3308618287255563, 0.214847559468213, 0.09509516302823659],
  [-4.634230498983486, -5.799100973351585, -19.33244095627987],
  [6.228269936347081, 14.17993336680509, 56.69055260068105],
  [4.776384997670288, -13.74514537774601, -65.35303263337234],
  [-5.435455855934631, 4.645852612178535, 26.3124352495832],
];
export function viridis(t) {
  const x = Math.min(1, Math.max(0, t));
  const rgb = [0, 1, 2].map((i) => {
    let v = C[6][i];
    for (let k = 5; k >= 0; k--) v = v * x + C[k][i];
    return Math.round(Math.min(1, Math.max(0, v)) * 255);
  });
  return `rgb(${rgb[0]},${rgb[1]},${rgb[2]})`;
}

export function niceTicks(lo, hi, count = 5) {
  const span = hi - lo;
  if (!(span > 0)) return [lo];
  const raw = span / count;
  const mag = 10 ** Math.floor(Math.log10(raw));
  const step = [1, 2, 2.5, 5, 10].map((m) => m * mag).find((s) => s >= raw) || raw;
  const out = [];
  for (let v = Math.ceil(lo / step) * step; v <= hi + step * 1e-9; v += step) out.push(Math.abs(v) < step * 1e-9 ? 0 : v);
  return out;
}

function edges(values) {
  const n = values.length;
  const e = new Array(n + 1);
  for (let i = 1; i < n; i++) e[i] = (values[i - 1] + values[i]) / 2;
  e[0] = n > 1 ? values[0] - (values[1] - values[0]) / 2 : values[0] - 0.5;
  e[n] = n > 1 ? values[n - 1] + (values[n - 1] - values[n - 2]) / 2 : values[0] + 0.5;
  return e;
}

/**
 * Draws map = {rows: {label, values}, cols: {label, values}, values: [[dB]]} onto canvas.
 * opts: {xLabel, yLabel, maxRange, target: {x, y}, dynamicRangeDb}
 */
export function drawHeatmap(canvas, map, opts) {
  const dpr = window.devicePixelRatio || 1;
  const cssW = canvas.clientWidth || 420;
  const cssH = Math.round(cssW * 0.82);
  canvas.style.height = `${cssH}px`;
  canvas.width = Math.round(cssW * dpr);
  canvas.height = Math.round(cssH * dpr);
  const g = canvas.getContext('2d');
  g.setTransform(dpr, 0, 0, dpr, 0, 0);
  g.clearRect(0, 0, cssW, cssH);
  const m = { l: 46, r: 58, t: 10, b: 40 };
  const w = cssW - m.l - m.r, h = cssH - m.t - m.b;

  const rows = map.rows.values, cols = map.cols.values;
  const re = edges(rows), ce = edges(cols);
  const yMin = 0, yMax = Math.min(re[re.length - 1], opts.maxRange ?? re[re.length - 1]);
  const xMin = ce[0], xMax = ce[ce.length - 1];
  const X = (v) => m.l + ((v - xMin) / (xMax - xMin)) * w;
  const Y = (v) => m.t + h - ((v - yMin) / (yMax - yMin)) * h;

  let vmax = -Infinity, vmin = Infinity;
  for (let r = 0; r < rows.length; r++) {
    if (re[r] > yMax) break;
    for (const v of map.values[r]) { if (v > vmax) vmax = v; if (v < vmin) vmin = v; }
  }
  const floor = Math.max(vmin, vmax - (opts.dynamicRangeDb ?? 60));
  const span = Math.max(1e-9, vmax - floor);

  g.save();
  g.beginPath();
  g.rect(m.l, m.t, w, h);
  g.clip();
  for (let r = 0; r < rows.length; r++) {
    if (re[r] >= yMax) break;
    const y0 = Y(Math.min(re[r + 1], yMax)), y1 = Y(Math.max(re[r], yMin));
    const row = map.values[r];
    for (let c = 0; c < cols.length; c++) {
      g.fillStyle = viridis((row[c] - floor) / span);
      const x0 = X(ce[c]), x1 = X(ce[c + 1]);
      g.fillRect(Math.floor(x0), Math.floor(y0), Math.ceil(x1 - x0) + 1, Math.ceil(y1 - y0) + 1);
    }
  }
  // the target: crosshair and ring
  if (opts.target && Number.isFinite(opts.target.x) && Number.isFinite(opts.target.y)) {
    const tx = X(opts.target.x), ty = Y(opts.target.y);
    g.setLineDash([4, 4]);
    g.lineWidth = 1;
    g.strokeStyle = 'rgba(255,255,255,0.75)';
    g.beginPath(); g.moveTo(tx, m.t); g.lineTo(tx, m.t + h); g.moveTo(m.l, ty); g.lineTo(m.l + w, ty); g.stroke();
    g.setLineDash([]);
    for (const [color, width] of [['#000', 4], ['#fff', 2]]) {
      g.strokeStyle = color; g.lineWidth = width;
      g.beginPath(); g.arc(tx, ty, 9, 0, 2 * Math.PI); g.stroke();
    }
  }
  g.restore();

  // axes
  g.strokeStyle = '#5d6878';
  g.lineWidth = 1;
  g.strokeRect(m.l + 0.5, m.t + 0.5, w, h);
  g.fillStyle = '#1b2330';
  g.font = '11px system-ui, sans-serif';
  g.textAlign = 'center';
  g.textBaseline = 'top';
  for (const v of niceTicks(xMin, xMax, 6)) {
    const x = X(v);
    g.beginPath(); g.moveTo(x, m.t + h); g.lineTo(x, m.t + h + 4); g.stroke();
    g.fillText(String(Number(v.toFixed(2))), x, m.t + h + 6);
  }
  g.fillText(opts.xLabel, m.l + w / 2, m.t + h + 22);
  g.textAlign = 'right';
  g.textBaseline = 'middle';
  for (const v of niceTicks(yMin, yMax, 5)) {
    const y = Y(v);
    g.beginPath(); g.moveTo(m.l - 4, y); g.lineTo(m.l, y); g.stroke();
    g.fillText(String(Number(v.toFixed(2))), m.l - 6, y);
  }
  g.save();
  g.translate(12, m.t + h / 2);
  g.rotate(-Math.PI / 2);
  g.textAlign = 'center';
  g.fillText(opts.yLabel, 0, 0);
  g.restore();

  // colour bar
  const bx = m.l + w + 10, bw = 10;
  for (let i = 0; i < h; i++) {
    g.fillStyle = viridis(1 - i / h);
    g.fillRect(bx, m.t + i, bw, 1.5);
  }
  g.strokeRect(bx + 0.5, m.t + 0.5, bw, h);
  g.textAlign = 'left';
  for (const v of niceTicks(floor, vmax, 4)) {
    const y = m.t + h - ((v - floor) / span) * h;
    g.fillStyle = '#1b2330';
    g.fillText(String(Math.round(v)), bx + bw + 3, y);
  }
  g.fillText('dB', bx + bw + 3, m.t + h + 14);

  /** The cell under the CSS pixel (px, py) of the canvas: {x, y, db} or null outside the plot. */
  const cellAt = (px, py) => {
    if (px < m.l || px > m.l + w || py < m.t || py > m.t + h) return null;
    const xv = xMin + ((px - m.l) / w) * (xMax - xMin);
    const yv = yMin + ((m.t + h - py) / h) * (yMax - yMin);
    const c = ce.findIndex((e, i) => i < cols.length && xv >= e && xv < ce[i + 1]);
    const r = re.findIndex((e, i) => i < rows.length && yv >= e && yv < re[i + 1]);
    if (c < 0 || r < 0) return null;
    return { x: cols[c], y: rows[r], db: map.values[r][c] };
  };
  return { vmax, floor, cellAt };
}

/** The column of map nearest to value (a range profile at one Doppler or azimuth): {index, at, values}. */
export function columnNearest(map, value) {
  const cols = map.cols.values;
  let best = 0;
  for (let c = 1; c < cols.length; c++) if (Math.abs(cols[c] - value) < Math.abs(cols[best] - value)) best = c;
  return { index: best, at: cols[best], values: map.values.map((row) => row[best]) };
}
