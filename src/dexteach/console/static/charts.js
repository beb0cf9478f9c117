// Small SVG line charts for the console (no chart library: a few lines and markers are all the page needs,
// and nothing has to be fetched or bundled). drawChart(svg, {series, markers, hlines, ylo, yhi}).
"use strict";
const SVGNS = "http://www.w3.org/2000/svg";
const MARK_COLORS = {
  subtask_switch: "#1f5fbf", subtask_start: "#1f5fbf", bc: "#2e9d4f", replay: "#ef8a00", stuck: "#d32f2f",
  command: "#8e24aa", add_demos: "#8e24aa", missing_demos: "#9e9e9e", paused: "#9e9e9e",
};
const SERIES_COLORS = ["#1f5fbf", "#d32f2f", "#2e9d4f", "#ef8a00", "#8e24aa", "#00838f", "#6d4c41", "#c2185b"];

function svgEl(tag, attrs, parent) {
  const e = document.createElementNS(SVGNS, tag);
  for (const [k, v] of Object.entries(attrs || {})) e.setAttribute(k, v);
  if (parent) parent.appendChild(e);
  return e;
}

function ticks(lo, hi, n) {
  const span = hi - lo || 1, step0 = span / n, mag = Math.pow(10, Math.floor(Math.log10(step0)));
  const step = [1, 2, 5, 10].map(m => m * mag).find(s => s >= step0) || step0;
  const out = [];
  for (let v = Math.ceil(lo / step) * step; v <= hi + 1e-12; v += step) out.push(+v.toPrecision(10));
  return out;
}

function fmt(v) {
  const a = Math.abs(v);
  if (Number.isInteger(v) && a < 1e4) return String(v);
  return a >= 1e4 ? v.toExponential(1) : a >= 100 ? v.toFixed(0) : a >= 1 ? v.toFixed(1) : v.toFixed(2);
}

function drawChart(svg, opts) {
  const W = svg.clientWidth || 400, H = svg.clientHeight || 220, m = {l: 50, r: 10, t: 8, b: 26};
  svg.setAttribute("viewBox", `0 0 ${W} ${H}`);
  while (svg.firstChild) svg.removeChild(svg.firstChild);
  const series = opts.series || [], markers = opts.markers || [], hlines = (opts.hlines || []).filter(h => isFinite(h.y));
  let xs = [], ys = [];
  for (const s of series) for (const [x, y] of s.points) { if (y !== null && isFinite(y)) { xs.push(x); ys.push(y); } }
  for (const mk of markers) xs.push(mk.x);
  for (const h of hlines) ys.push(h.y);
  let npts = series.reduce((a, s) => a + s.points.filter(p => p[1] !== null).length, 0);
  svg.dataset.points = String(npts);
  if (!xs.length) {
    svgEl("text", {x: W / 2, y: H / 2, "text-anchor": "middle", fill: "#889"}, svg).textContent = "no data yet";
    return;
  }
  let x0 = Math.min(...xs), x1 = Math.max(...xs);
  if (x1 === x0) x1 = x0 + 1;
  let y0 = opts.ylo ?? Math.min(...ys), y1 = opts.yhi ?? Math.max(...ys);
  if (!ys.length) { y0 = 0; y1 = 1; }
  if (y1 === y0) { y0 -= 0.5; y1 += 0.5; }
  const pad = (y1 - y0) * 0.05;
  if (opts.ylo === undefined) y0 -= pad;
  if (opts.yhi === undefined) y1 += pad;
  const X = x => m.l + (x - x0) / (x1 - x0) * (W - m.l - m.r);
  const Y = y => H - m.b - (y - y0) / (y1 - y0) * (H - m.t - m.b);
  const axis = svgEl("g", {"font-size": 10, fill: "#556"}, svg);
  for (const t of ticks(y0, y1, 4)) {
    svgEl("line", {x1: m.l, x2: W - m.r, y1: Y(t), y2: Y(t), stroke: "#e6e8ee"}, axis);
    svgEl("text", {x: m.l - 4, y: Y(t) + 3, "text-anchor": "end"}, axis).textContent = fmt(t);
  }
  for (const t of ticks(x0, x1, 6)) {
    if (opts.integerX !== false && !Number.isInteger(t)) continue;
    svgEl("text", {x: X(t), y: H - m.b + 13, "text-anchor": "middle"}, axis).textContent = String(t);
  }
  svgEl("text", {x: W - m.r, y: H - 2, "text-anchor": "end"}, axis).textContent = opts.xlabel || "iteration";
  svgEl("rect", {x: m.l, y: m.t, width: W - m.l - m.r, height: H - m.t - m.b, fill: "none", stroke: "#c9cdd6"}, svg);
  // drawn in order of importance, so a subtask switch or a stuck replay stays visible over a BC line
  const rank = k => ["bc", "add_demos", "command", "missing_demos", "paused", "replay", "stuck", "subtask_start", "subtask_switch"].indexOf(k);
  const ordered = [...markers].sort((a, b) => rank(a.kind) - rank(b.kind));
  for (const mk of ordered) {
    const line = svgEl("line", {x1: X(mk.x), x2: X(mk.x), y1: m.t, y2: H - m.b, stroke: MARK_COLORS[mk.kind] || "#999",
      "stroke-width": 1.5, "stroke-opacity": 0.8, class: "marker " + mk.kind}, svg);
    svgEl("title", {}, line).textContent = `it ${mk.x}: ${mk.kind}: ${mk.text || ""}`;
  }
  for (const h of hlines) {
    const line = svgEl("line", {x1: m.l, x2: W - m.r, y1: Y(h.y), y2: Y(h.y), stroke: h.color || "#d32f2f",
      "stroke-dasharray": "5 4", "stroke-width": 1.5}, svg);
    svgEl("title", {}, line).textContent = `${h.label}: ${fmt(h.y)}`;
  }
  series.forEach((s, k) => {
    let seg = [];
    const flush = () => {
      if (seg.length) svgEl("polyline", {points: seg.join(" "), fill: "none", stroke: s.color || SERIES_COLORS[k % 8],
        "stroke-width": s.width || 1.8}, svg);
      seg = [];
    };
    for (const [x, y] of s.points) {
      if (y === null || !isFinite(y)) flush(); else seg.push(`${X(x).toFixed(1)},${Y(y).toFixed(1)}`);
    }
    flush();
  });
  if (series.length > 1 && opts.legend) {
    series.forEach((s, k) => {
      const g = svgEl("text", {x: m.l + 6, y: m.t + 12 + 12 * k, "font-size": 10, fill: s.color || SERIES_COLORS[k % 8]}, svg);
      g.textContent = s.label;
    });
  }
}
