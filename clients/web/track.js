// The pose track on a canvas: metres, square aspect, coloured by attachment, with labelled
// axes (x along the bottom, y on the left) whose labels are never cut off or overlapping;
// the latest pose's 1-sigma ellipse, and the fixes placed with their sigma circles.
"use strict";

const COLORS = { handheld: "#1f77b4", pocket: "#d62728", handbag: "#2ca02c",
                 trolley: "#9467bd", body: "#8c564b" };
const FIX_COLOR = "#ff7f0e";
const ELLIPSE_ALPHA = 0.15;  // light: the track stays readable through it
const GRID_STEPS = [0.1, 0.2, 0.5, 1, 2, 5, 10, 20, 50, 100, 200, 500, 1000, 2000, 5000];
const LABEL_H = 11, GAP = 4;  // label height (the font's size) and the space around labels

// "1.5", "-2", "0" (never "-0"): one decimal only where the grid step needs it.
const tickText = (v, step) => String(+v.toFixed(step < 1 ? 1 : 0) || 0);

// The track's frame in the plot area: scale (px per metre), centre, the metres in view.
function fitView(bounds, box) {
  const span = Math.max(bounds.maxX - bounds.minX, bounds.maxY - bounds.minY) * 1.1;
  const scale = Math.min(box.w / span, box.h / span);
  const cx = (bounds.minX + bounds.maxX) / 2, cy = (bounds.minY + bounds.maxY) / 2;
  return { scale, cx, cy, x0: cx - box.w / 2 / scale, x1: cx + box.w / 2 / scale,
           y0: cy - box.h / 2 / scale, y1: cy + box.h / 2 / scale };
}

const ticks = (lo, hi, step) => {
  const out = [];  // bounded: at most 200 lines, whatever the numbers
  for (let v = Math.ceil(lo / step) * step; v <= hi && out.length < 200; v += step) out.push(v);
  return out;
};

// The finest step whose labels fit between grid lines (one step for both axes: square cells).
function gridStep(g, view) {
  const widest = (s) => Math.max(...[view.x0, view.x1].map((v) => g.measureText(tickText(v, s)).width));
  return GRID_STEPS.find((s) => s * view.scale >= Math.max(40, widest(s) + 3 * GAP)) ||
         GRID_STEPS[GRID_STEPS.length - 1];
}

// The plot area and view of the last drawing: what a tap on the canvas points at.
let drawnView = null;

// The metres under (px, py), CSS px from the canvas's top left corner, as last drawn; null
// outside the axes (on a label) or before a drawing.
function plotMetres(px, py) {
  if (!drawnView) return null;
  const { box, view } = drawnView;
  if (px < box.x || px > box.x + box.w || py < box.y || py > box.y + box.h) return null;
  return { x: view.cx + (px - box.x - box.w / 2) / view.scale,
           y: view.cy - (py - box.y - box.h / 2) / view.scale };
}

// The metres to show: the poses, the latest one's ellipse and every fix's circle.
function trackBounds(poses, fixes) {
  const b = { minX: -1, maxX: 1, minY: -1, maxY: 1 };
  const add = (x, y, rx, ry) => {
    b.minX = Math.min(b.minX, x - rx); b.maxX = Math.max(b.maxX, x + rx);
    b.minY = Math.min(b.minY, y - ry); b.maxY = Math.max(b.maxY, y + ry);
  };
  for (const p of poses) add(p.x, p.y, 0, 0);
  const last = poses[poses.length - 1];
  // A 1-sigma ellipse reaches sqrt(cxx) along x and sqrt(cyy) along y from its centre.
  if (last && last.cov) add(last.x, last.y, Math.sqrt(Math.max(0, last.cov[0])),
                            Math.sqrt(Math.max(0, last.cov[2])));
  for (const f of fixes) add(f.x, f.y, f.sigma_m, f.sigma_m);
  return b;
}

// Returns the axis labels drawn, each {text, x0, y0, x1, y1} in CSS px.
function drawTrack(canvas, poses, fixes = []) {
  const dpr = window.devicePixelRatio || 1;
  const w = canvas.clientWidth, h = canvas.clientHeight;
  if (w < 2 || h < 2) return [];  // not laid out (hidden): nothing to draw
  if (canvas.width !== Math.round(w * dpr) || canvas.height !== Math.round(h * dpr)) {
    canvas.width = Math.round(w * dpr); canvas.height = Math.round(h * dpr);
  }
  const g = canvas.getContext("2d");
  g.setTransform(dpr, 0, 0, dpr, 0, 0);
  g.clearRect(0, 0, w, h);
  g.font = `${LABEL_H}px system-ui`; g.textBaseline = "top";
  const bounds = trackBounds(poses, fixes);
  // The y labels' column depends on the scale (their values), the scale on the column: the
  // second pass fits the column to the first pass's labels.
  let left = g.measureText("y (m)").width + 2 * GAP, box, view, step;
  for (let pass = 0; pass < 2; pass++) {
    box = { x: left, y: GAP, w: Math.max(1, w - left - GAP), h: Math.max(1, h - LABEL_H - 3 * GAP) };
    view = fitView(bounds, box);
    step = gridStep(g, view);
    left = Math.max(g.measureText("y (m)").width,
                    ...ticks(view.y0, view.y1, step).map((v) => g.measureText(tickText(v, step)).width)) + 2 * GAP;
  }
  drawnView = { box, view };
  const X = (x) => box.x + box.w / 2 + (x - view.cx) * view.scale;
  const Y = (y) => box.y + box.h / 2 - (y - view.cy) * view.scale;

  g.strokeStyle = "#eef1f4"; g.lineWidth = 1;
  for (const x of ticks(view.x0, view.x1, step)) {
    g.beginPath(); g.moveTo(X(x), box.y); g.lineTo(X(x), box.y + box.h); g.stroke();
  }
  for (const y of ticks(view.y0, view.y1, step)) {
    g.beginPath(); g.moveTo(box.x, Y(y)); g.lineTo(box.x + box.w, Y(y)); g.stroke();
  }
  g.strokeStyle = "#cfd6dd";  // the axes: left and bottom edges of the plot area
  g.beginPath(); g.moveTo(box.x, box.y); g.lineTo(box.x, box.y + box.h);
  g.lineTo(box.x + box.w, box.y + box.h); g.stroke();

  // Titles first, so that a tick label in their way is the one left out.
  const labels = [];
  const place = (text, x, y) => {
    const b = { text, x0: x, y0: y, x1: x + g.measureText(text).width, y1: y + LABEL_H };
    const clash = labels.some((o) => b.x0 < o.x1 + GAP && o.x0 < b.x1 + GAP &&
                                     b.y0 < o.y1 && o.y0 < b.y1);
    if (clash || b.x0 < 0 || b.y0 < 0 || b.x1 > w || b.y1 > h) return;
    labels.push(b);
  };
  const bottom = h - GAP - LABEL_H, yRight = box.x - GAP;
  place("x (m)", w - GAP - g.measureText("x (m)").width, bottom);
  place("y (m)", yRight - g.measureText("y (m)").width, box.y);
  for (const x of ticks(view.x0, view.x1, step)) {
    const text = tickText(x, step);
    place(text, X(x) - g.measureText(text).width / 2, bottom);
  }
  for (const y of ticks(view.y0, view.y1, step)) {
    const text = tickText(y, step);
    place(text, yRight - g.measureText(text).width, Y(y) - LABEL_H / 2);
  }
  g.fillStyle = "#5f6b78";
  for (const b of labels) g.fillText(b.text, b.x0, b.y0);

  const last = poses[poses.length - 1];
  if (last && last.cov) {  // under the track, which stays visible through it
    const e = covEllipse(last.cov);
    g.globalAlpha = ELLIPSE_ALPHA; g.fillStyle = COLORS[last.attachment] || "#444";
    g.beginPath();  // y points down on the canvas: the angle turns the other way
    g.ellipse(X(last.x), Y(last.y), e.major * view.scale, e.minor * view.scale, -e.angle, 0,
              2 * Math.PI);
    g.fill(); g.globalAlpha = 1;
  }
  g.strokeStyle = FIX_COLOR; g.lineWidth = 1; g.setLineDash([4, 3]);
  for (const f of fixes) {
    g.beginPath(); g.arc(X(f.x), Y(f.y), f.sigma_m * view.scale, 0, 2 * Math.PI); g.stroke();
  }
  g.setLineDash([]);

  g.lineWidth = 2;
  for (let i = 1; i < poses.length; i++) {
    const jump = poses[i].frame !== poses[i - 1].frame;  // the first fix: a jump, not a walk
    g.strokeStyle = jump ? FIX_COLOR : COLORS[poses[i].attachment] || "#444";
    g.lineWidth = jump ? 1 : 2; g.setLineDash(jump ? [4, 3] : []);
    g.beginPath(); g.moveTo(X(poses[i - 1].x), Y(poses[i - 1].y));
    g.lineTo(X(poses[i].x), Y(poses[i].y)); g.stroke();
  }
  g.setLineDash([]);
  g.fillStyle = "#1d232a";
  g.beginPath(); g.arc(X(0), Y(0), 4, 0, 2 * Math.PI); g.fill();
  g.strokeStyle = FIX_COLOR; g.lineWidth = 2;
  for (const f of fixes) {  // a cross at each fix
    g.beginPath(); g.moveTo(X(f.x) - 6, Y(f.y) - 6); g.lineTo(X(f.x) + 6, Y(f.y) + 6);
    g.moveTo(X(f.x) - 6, Y(f.y) + 6); g.lineTo(X(f.x) + 6, Y(f.y) - 6); g.stroke();
  }
  if (last) {  // the current pose: an arrow along the heading
    g.save(); g.translate(X(last.x), Y(last.y)); g.rotate(-last.psi);
    g.fillStyle = COLORS[last.attachment] || "#444";
    g.beginPath(); g.moveTo(12, 0); g.lineTo(-6, 6); g.lineTo(-6, -6); g.closePath(); g.fill();
    g.restore();
  }
  return labels;
}
