// A pose's position covariance `cov` [cxx, cxy, cyy] (m², docs/protocol.md) as its 1-sigma
// ellipse, and the sigma the readout shows.
"use strict";

// The 2x2's eigen-decomposition: the semi-axes (m, the major first) and the major axis's
// angle (rad, counter-clockwise from +x).
function covEllipse(cov) {
  const [xx, xy, yy] = cov;
  const mid = (xx + yy) / 2, half = Math.hypot((xx - yy) / 2, xy);
  // max(0, …): a covariance rounded on the wire may lose a hair of positive definiteness.
  return { major: Math.sqrt(Math.max(0, mid + half)), minor: Math.sqrt(Math.max(0, mid - half)),
           angle: Math.atan2(2 * xy, xx - yy) / 2 };
}

// "±1.2 m": the larger semi-axis, the 1-sigma along the least certain direction.
const sigmaText = (cov) => cov ? `±${covEllipse(cov).major.toFixed(1)} m` : "–";
