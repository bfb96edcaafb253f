// Fixes from taps on the plot, and the frame they put the track in: a tap while streaming is
// a fix at the point tapped (the plot's metres), at the device time of the latest pose (the
// stream's clock), ± the page's fix radius (docs/protocol.md, Fixes). The page's state, $ and
// log are app.js's.
"use strict";

const FIX_SIGMA_MAX_M = 10000;  // the service's bound on sigma_m

// The fix message for a tap at `point` (plot metres, or null off the axes) after `pose`, or
// the problem that stops it.
function fixMessage(point, pose, sigmaText) {
  const sigma = Number(sigmaText);
  if (!point) return { problem: "tap inside the plot's axes to place a fix" };
  if (!pose) return { problem: "no pose yet: a fix takes the latest pose's time" };
  if (!(sigma > 0 && sigma <= FIX_SIGMA_MAX_M))
    return { problem: `fix radius: metres over 0, up to ${FIX_SIGMA_MAX_M}` };
  return { fix: { type: "fix", t: pose.t, x: point.x, y: point.y, sigma_m: sigma } };
}

function onPlotTap(ev) {
  if (state.source === "watch") { log("a watcher sends nothing: fixes go on a stream"); return; }
  if (!state.running || !state.link) { log("tap the plot while streaming to place a fix"); return; }
  const c = $("plot"), r = c.getBoundingClientRect();
  const point = plotMetres(ev.clientX - r.left - c.clientLeft, ev.clientY - r.top - c.clientTop);
  const { fix, problem } = fixMessage(point, state.poses[state.poses.length - 1],
                                      $("fix-sigma").value);
  if (problem) { log(problem, "err"); return; }
  if (!state.link.sendFix(fix)) {
    log("not streaming just now (reconnecting or ending): the fix was not sent", "err");
    return;
  }
  state.fixes.push(fix);
  log(`fix sent: ${fix.x.toFixed(2)}, ${fix.y.toFixed(2)} m ±${fix.sigma_m} m` +
      ` at t ${fix.t.toFixed(2)} s`);
  scheduleDraw();
}
$("plot").addEventListener("click", onPlotTap);

// The sigma and frame readouts for pose `p` after `before`; a change of frame is said where
// it happened (the poses before it are in the other frame).
function showSigmaAndFrame(p, before) {
  $("s-sigma").textContent = sigmaText(p.cov);
  if (!before || before.frame === p.frame) {
    if (!before) $("s-posframe").textContent = p.frame || "–";
    return;
  }
  $("s-posframe").textContent = `${p.frame} since ${p.t.toFixed(1)} s`;
  log(`poses now in the ${p.frame} frame from t ${p.t.toFixed(2)} s` +
      (p.frame === "world" ? ": x, y are the fixes' metres" : ""));
}
