// Poses a second over the wall time actually elapsed: the last RATE_WINDOW_MS, or since the
// start when that is shorter. Nothing is shown for the first RATE_MIN_MS: a watcher gets the
// session's earlier poses in one burst, which over a few milliseconds would read as 100000/s.
"use strict";

const RATE_WINDOW_MS = 5000;
const RATE_MIN_MS = 1000;

class RateMeter {
  constructor(now) {
    this.start = now;
    this.times = [];  // arrival times (performance.now()) within the window
  }

  add(now) {
    this.times.push(now);
  }

  // Poses per second, or null before RATE_MIN_MS have passed.
  perSecond(now) {
    const span = Math.min(RATE_WINDOW_MS, now - this.start);
    if (span < RATE_MIN_MS) return null;
    let old = 0;
    while (old < this.times.length && this.times[old] <= now - RATE_WINDOW_MS) old++;
    this.times.splice(0, old);
    return this.times.length * 1000 / span;
  }
}
