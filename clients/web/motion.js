// DeviceMotionEvent -> wire rows [t, ax, ay, az, gx, gy, gz] (s, m/s^2, rad/s).
// The mapping and its evidence are in docs/phone.md:
//  - accelerationIncludingGravity is specific force: +9.8 on z lying flat, screen up (W3C);
//    some engines report the negative (iOS), so the sign is checked from gravity at start;
//  - rotationRate.alpha/beta/gamma are the rates about the device's x/y/z axes, in deg/s
//    (W3C since w3c/deviceorientation#43; what Chrome, Firefox and Safari implement).
"use strict";

const DEG = Math.PI / 180;
// Samples averaged at the start to read gravity: about half a second of events.
const SIGN_CHECK_S = 0.5;
// Without one event with readings this long after Start, the device has no motion sensors.
const SENSOR_CHECK_MS = 1000;

// Rows of one run of events: raw until the sign is known, then corrected.
class MotionRows {
  constructor(onRows, onSign) {
    this.onRows = onRows;   // (rows) => void, rows in the wire convention
    this.onSign = onSign;   // ({sign, gravity}) => void, once
    this.sign = null;
    this.pending = [];
    this.lastT = -Infinity;
    this.events = 0;
    this.samples = 0;       // events with readings: rows
    this.skipped = 0;       // events without the values, or not later than the previous one
  }

  handle(ev) {
    this.events++;
    const a = ev.accelerationIncludingGravity, r = ev.rotationRate;
    const row = a && r ? [ev.timeStamp / 1000, a.x, a.y, a.z,
                          r.alpha * DEG, r.beta * DEG, r.gamma * DEG] : null;
    if (!row || row.some((v) => v === null || !Number.isFinite(v)) || row[0] <= this.lastT) {
      this.skipped++;
      return;
    }
    this.lastT = row[0];
    this.samples++;
    if (this.sign !== null) {
      this.onRows([this.correct(row)]);
      return;
    }
    this.pending.push(row);
    if (row[0] - this.pending[0][0] >= SIGN_CHECK_S) this.decide();
  }

  // At rest a phone reads +9.81 along its up axis. Someone starting a walk holds the phone
  // upright or face up, so up has y >= 0 and z >= 0: a mean with y + z < 0 is inverted.
  decide() {
    const n = this.pending.length, g = [0, 0, 0];
    for (const row of this.pending) for (let k = 0; k < 3; k++) g[k] += row[1 + k] / n;
    this.sign = g[1] + g[2] >= 0 ? 1 : -1;
    this.onSign({ sign: this.sign, gravity: g, norm: Math.hypot(...g) });
    const rows = this.pending.map((row) => this.correct(row));
    this.pending = [];
    this.onRows(rows);
  }

  correct(row) {
    const s = this.sign;
    return [row[0], s * row[1], s * row[2], s * row[3], row[4], row[5], row[6]];
  }
}

// What the first SENSOR_CHECK_MS of events say: null if one had readings. A laptop's Chromium
// fires one event with every value null, so events alone prove nothing.
function sensorProblem(motion) {
  if (motion.samples > 0) return null;
  return motion.events === 0
    ? "No motion events in 1 s: this browser gives the page no motion sensors."
    : `${motion.events} motion event${motion.events > 1 ? "s" : ""} in 1 s, none with ` +
      "readings: this device has no motion sensors.";
}

// iOS asks for permission, and only inside a user gesture: call this first in the tap.
async function motionPermission() {
  if (typeof DeviceMotionEvent === "undefined") return "no DeviceMotionEvent in this browser";
  if (typeof DeviceMotionEvent.requestPermission === "function") {
    const answer = await DeviceMotionEvent.requestPermission();
    if (answer !== "granted") return "motion sensors: permission " + answer;
  }
  return null;
}
