// The page: a source (this phone's sensors, a CSV file, or another device to watch), the
// stream to the service, and the live track with attachment and latency.
"use strict";

const $ = (id) => document.getElementById(id);
const state = { source: "phone", samples: null, link: null, watch: null, motion: null,
                poses: [], fixes: [], frames: [], latencies: [], sent: 0, sentT: [], startedAt: 0,
                rate: null, ticker: null, device: "", wakeLock: null, timer: null,
                running: false };

function defaultUrl() {
  const served = location.protocol.startsWith("http") && location.port !== "8080";
  return (location.protocol === "https:" ? "wss://" : "ws://") +
         (served ? location.host : "127.0.0.1:8000");
}
// A link such as https://HOST:8000/?device_id=my-phone&token=T fills in the device and the
// token (`ionet token`); the token is not stored: it stays in that link.
const pageQuery = new URLSearchParams(location.search);
$("url").value = localStorage.getItem("ionet.url") || defaultUrl();
$("device").value = pageQuery.get("device_id") || localStorage.getItem("ionet.device") ||
  "web-" + Math.random().toString(36).slice(2, 10);
$("token").value = pageQuery.get("token") || "";

function log(text, cls) {
  const line = document.createElement("div");
  line.textContent = new Date().toLocaleTimeString() + "  " + text;
  if (cls) line.className = cls;
  $("log").appendChild(line);
  $("log").scrollTop = $("log").scrollHeight;
}
function setStatus(text) { $("s-status").textContent = text; }

function showSource() {
  state.source = $("source").value;
  for (const [box, source] of [["csv-box", "csv"], ["phone-box", "phone"], ["total-box", "csv"],
                             ["hz-box", "phone"]])
    $(box).hidden = state.source !== source;
  for (const guide of document.querySelectorAll("[data-guide]"))
    guide.hidden = guide.dataset.guide !== state.source;
  if (state.source !== "phone") $("sensor-warning").hidden = true;
  $("start").disabled = state.running || (state.source === "csv" && !state.samples);
  $("start").textContent = state.source === "watch" ? "Watch" : "Start";
}
$("source").addEventListener("change", showSource);

// ---------------------------------------------------------------- a CSV file
$("file").addEventListener("change", async () => {
  const f = $("file").files[0];
  if (!f) return;
  try {
    state.samples = parseCsv(await f.text());
    const s = state.samples;
    $("s-total").textContent = s.length;
    log(`${f.name}: ${s.length} samples over ${(s[s.length - 1][0] - s[0][0]).toFixed(1)} s`);
    $("source").value = "csv";
  } catch (err) {
    state.samples = null;
    log(`${f.name}: ${err.message}`, "err");
  }
  showSource();
});

// Each frame goes when the recording's clock (scaled by the speed) reaches its last sample.
function pumpCsv(lo) {
  const s = state.samples, link = state.link;
  if (!link || link.stopped) return;
  if (lo >= s.length) { link.end(); return; }
  const size = Math.max(1, Math.min(1000, Number($("frame").value) || 10));
  const hi = Math.min(s.length, lo + size);
  const due = state.startedAt + 1000 * (s[hi - 1][0] - s[0][0]) / Number($("speed").value);
  const wait = due - performance.now();
  if (wait > 1) { state.timer = setTimeout(() => pumpCsv(lo), wait); return; }
  link.push(s.slice(lo, hi));
  state.timer = setTimeout(() => pumpCsv(hi), 0);
}

// ---------------------------------------------------------------- this phone's sensors
function onDeviceMotion(ev) { if (state.motion) state.motion.handle(ev); }

async function keepAwake() {
  if (!("wakeLock" in navigator)) { log("no Screen Wake Lock here: keep the screen on yourself"); return; }
  try {
    state.wakeLock = await navigator.wakeLock.request("screen");
  } catch (err) {
    log("screen wake lock refused: " + err.message);
  }
}
document.addEventListener("visibilitychange", () => {
  // The lock is released whenever the page is hidden; take it again on return.
  if (document.visibilityState === "visible" && state.running && state.source === "phone" &&
      (!state.wakeLock || state.wakeLock.released)) keepAwake();
});

function startMotion() {
  state.motion = new MotionRows(
    (rows) => state.link && state.link.push(rows),
    (info) => {
      const g = info.gravity.map((v) => v.toFixed(2)).join(", ");
      const found = info.sign > 0 ? "readings the right way up"
        : "readings upside down (iPhone style), flipped";
      $("s-frame").textContent = found;
      log(`gravity at start (${g}), |g| = ${info.norm.toFixed(2)} m/s²: ${found}`,
          Math.abs(info.norm - 9.81) > 2 ? "err" : "");
    });
  window.addEventListener("devicemotion", onDeviceMotion);
  keepAwake();
  const motion = state.motion;
  setTimeout(() => checkSensors(motion), SENSOR_CHECK_MS);
}

// No readings after a second (a laptop): say so, offer the replay, and end the empty stream.
function checkSensors(motion) {
  const problem = state.running && motion === state.motion && sensorProblem(motion);
  if (!problem) return;
  log(problem, "err");
  $("s-frame").textContent = "no readings";
  // Browsers give motion sensors only to secure pages: a phone on http:// gets none either.
  $("sensor-text").textContent = problem + (window.isSecureContext ? " Open this page on a phone,"
    : " Open this page over https (docs/phone.md),") + " or";
  $("sensor-warning").hidden = false;
  stopMotion();
  state.link.stop("no motion sensors");
}
$("use-replay").addEventListener("click", () => {
  $("source").value = "csv";
  showSource();
  $("file").click();
});

function stopMotion() {
  window.removeEventListener("devicemotion", onDeviceMotion);
  if (state.wakeLock) state.wakeLock.release().catch(() => {});
  state.wakeLock = null;
}

// ---------------------------------------------------------------- the stream
function resetTrack() {
  Object.assign(state, { poses: [], fixes: [], frames: [], latencies: [], sent: 0, sentT: [],
                         startedAt: 0, rate: new RateMeter(performance.now()) });
  for (const id of ["s-sent", "s-poses"]) $(id).textContent = "0";
  for (const id of ["s-rate", "s-sigma", "s-posframe"]) $(id).textContent = "–";
  scheduleDraw();
}

async function start() {
  // The permission request must be the first thing the tap does (iOS).
  if (state.source === "phone") {
    const problem = await motionPermission();
    if (problem) { log(problem, "err"); return; }
    if (!window.isSecureContext)
      log("not a secure page: browsers give motion sensors only over https (docs/phone.md)", "err");
  }
  const device = $("device").value.trim();
  if (!/^[A-Za-z0-9_.-]{1,64}$/.test(device)) { log("device id: 1-64 of A-Z a-z 0-9 _ . -", "err"); return; }
  const url = $("url").value.trim();
  const token = $("token").value.trim();
  localStorage.setItem("ionet.url", url);
  localStorage.setItem("ionet.device", device);
  resetTrack();
  $("sensor-warning").hidden = true;
  Object.assign(state, { device, running: true, ticker: setInterval(showRate, 1000) });
  $("start").disabled = true; $("stop").disabled = false; $("source").disabled = true;
  if (state.source === "watch") {
    state.watch = new Watch(url, device, token, { message: onMessage, status: setStatus, closed: onClosed });
    return;
  }
  const frameSize = state.source === "csv" ? Math.max(1, Math.min(1000, Number($("frame").value) || 10)) : 10;
  state.link = new Link(url, device, token, $("attachment").value, frameSize, {
    message: onMessage, status: setStatus, log, sent: onSent, closed: onClosed,
  });
  if (state.source === "phone") startMotion();
}

function onSent(rows) {
  state.sent += rows.length;
  for (const row of rows) state.sentT.push(row[0]);
  state.frames.push({ last: rows[rows.length - 1][0], at: performance.now() });
  // Poses come back within seconds: older frames are no longer needed for the latency.
  if (state.frames.length > 2000) state.frames.splice(0, 1000);
  $("s-sent").textContent = state.sent;
  if (state.motion) {
    const secs = Math.max(1e-3, state.motion.lastT - (state.sentT[0] ?? state.motion.lastT));
    $("s-hz").textContent = ((state.sent - 1) / secs).toFixed(0);
  }
}

function onClosed() {
  clearTimeout(state.timer);
  clearInterval(state.ticker);
  stopMotion();
  state.running = false;
  $("stop").disabled = true; $("source").disabled = false;
  showSource();
}

function onMessage(msg) {
  if (msg.type === "ready") {
    log(`ready: session ${msg.session}` + (msg.resumed ? ` resumed after t = ${msg.resume_t}` : "") +
        "; models " + (msg.models || []).map((m) => `${m.attachment}→${m.model}`).join(", "));
    if (state.source === "csv" && !state.startedAt) {
      state.startedAt = performance.now();
      pumpCsv(0);
    }
    state.startedAt = state.startedAt || performance.now();
  } else if (msg.type === "pose") {
    onPose(msg);
  } else if (msg.type === "error") {
    log(`error ${msg.code}: ${msg.message}`, "err");
  } else if (msg.type === "end") {
    const c = msg.counters || {};  // a rejected fix (an outlier) is known only here
    log(`end: ${msg.poses} poses, ${msg.dropped_poses} dropped` + (state.fixes.length
      ? `; fixes ${c.fixes_used} used, ${c.fixes_rejected} rejected` : ""));
  } else if (msg.type === "dropped") {
    log(`${msg.poses} poses dropped (${msg.total} in all): this page reads too slowly`, "err");
  } else if (msg.type === "session") {
    log(`device started session ${msg.session}`);
    state.poses = [];
  } else if (msg.type === "watching") {
    state.poses = [];
    log(`watching ${msg.device_id}` + (msg.session ? ` (session ${msg.session})` : ": no session yet"));
  } else {
    log(JSON.stringify(msg));
  }
}

function onPose(p) {
  const now = performance.now();
  state.poses.push(p);
  showSigmaAndFrame(p, state.poses[state.poses.length - 2]);
  // The pose's t is its stride's last sample: the first frame reaching t completed it.
  const f = state.frames;
  let lo = 0, hi = f.length - 1;
  while (lo < hi) { const mid = (lo + hi) >> 1; if (f[mid].last < p.t) lo = mid + 1; else hi = mid; }
  if (f.length && f[lo].last >= p.t) state.latencies.push(now - f[lo].at);
  if (state.latencies.length > 50) state.latencies.shift();
  state.rate.add(now);
  $("s-poses").textContent = state.poses.length;
  showRate();
  const sorted = [...state.latencies].sort((a, b) => a - b);
  $("s-lat").textContent = sorted.length ? sorted[sorted.length >> 1].toFixed(1) : "–";
  $("s-pos").textContent = `${p.x.toFixed(2)}, ${p.y.toFixed(2)} m`;
  $("s-psi").textContent = headingDegrees(p.psi);
  $("s-att").textContent = p.attachment;
  // "still" while the motion detector holds the phone; a server without the flag: moving.
  $("s-state").textContent = p.moving === false ? "still" : "moving";
  scheduleDraw();
}

// Poses a second, refreshed also while none come (a watched device that stopped reads 0).
function showRate() {
  const rate = state.rate ? state.rate.perSecond(performance.now()) : null;
  $("s-rate").textContent = rate === null ? "–" : rate.toFixed(1);
}

// psi is unwrapped (turns add up): the heading shown is in [0, 360).
function headingDegrees(psi) {
  const deg = Math.round(psi * 180 / Math.PI) % 360;
  return deg < 0 ? deg + 360 : deg;
}

// ---------------------------------------------------------------- controls
function stop() {
  clearTimeout(state.timer);
  if (state.source === "watch") {
    state.watch.stop();
  } else if (state.link) {
    // A phone's walk ends gracefully (every pose, then the summary); a replay just stops.
    stopMotion();
    if (state.source === "phone") state.link.end(); else state.link.stop();
  }
}

$("start").addEventListener("click", start);
$("stop").addEventListener("click", stop);
$("attachment").addEventListener("change", () => {
  if (state.link) state.link.setAttachment($("attachment").value);
});
// The track as the page holds it, named for the device it came from and the time.
const trackName = (ext) =>
  `ionet-${state.device}-${new Date().toISOString().slice(0, 19).replace(/:/g, "-")}.${ext}`;
$("dl-csv").addEventListener("click", () =>
  saveFile(trackName("csv"), "text/csv", trackCsv(state.poses)));
$("dl-geojson").addEventListener("click", () =>
  saveFile(trackName("geojson"), "application/geo+json", trackGeoJson(state.poses, state.device)));

let drawPending = false;
function scheduleDraw() {
  if (!drawPending) {
    drawPending = true;
    requestAnimationFrame(() => {
      drawPending = false;
      drawTrack($("plot"), state.poses, state.fixes);
      $("dl-csv").disabled = state.poses.length < 1;
      $("dl-geojson").disabled = state.poses.length < 2;  // a LineString needs two positions
    });
  }
}
$("legend").innerHTML = [...Object.entries(COLORS), ["fix", FIX_COLOR]]
  .map(([k, v]) => `<span><i style="background:${v}"></i>${k}</span>`).join("");
window.addEventListener("resize", scheduleDraw);
showSource();
scheduleDraw();
