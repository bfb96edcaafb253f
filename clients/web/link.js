// A /v1/stream connection that outlives the socket: rows are queued while it is down, and it
// reconnects with exponential back-off and resumes the session from its last checkpoint
// (protocol.md, Resume): the rows sent after the checkpoint's resume_t go again, and the poses
// given twice are shown once. Where the service has no checkpoint, a new session starts from
// the last pose.
"use strict";

const BACKOFF_MS = [500, 1000, 2000, 4000, 8000, 10000];
// Closes after which trying again cannot help: a bad hello or device id, a refused token, a
// replaced connection, a frame too big.
const FATAL_CLOSES = new Set([1003, 1008, 1009]);
const FLUSH_MS = 100;         // rows wait at most this long for a frame
const OFFLINE_ROWS = 60 * 100; // a minute of samples kept while disconnected
const KEPT_ROWS = 10 * 100;    // sent rows kept to resend after a resume (checkpoints: 3 s)

// ws(s)://host/path?device_id=…[&token=…]: browsers cannot set headers on a WebSocket, so a
// token goes in the query (the service keeps it out of its logs).
function socketUrl(base, path, device, token) {
  const query = new URLSearchParams({ device_id: device });
  if (token) query.set("token", token);
  return base.replace(/\/+$/, "") + path + "?" + query;
}

// Binary frame: uint32 seq, uint16 count, uint16 flags=0, then count x (float64 t, 6 x float32).
function binaryFrame(seq, rows) {
  const buf = new ArrayBuffer(8 + 32 * rows.length), view = new DataView(buf);
  view.setUint32(0, seq >>> 0, true);
  view.setUint16(4, rows.length, true);
  view.setUint16(6, 0, true);
  rows.forEach((row, i) => {
    const off = 8 + 32 * i;
    view.setFloat64(off, row[0], true);
    for (let k = 0; k < 6; k++) view.setFloat32(off + 8 + 4 * k, row[1 + k], true);
  });
  return buf;
}

class Link {
  // on: {message(msg), status(text), log(text, cls), sent(rows)}
  constructor(url, device, token, attachment, frameSize, on) {
    Object.assign(this, { url, device, token, attachment, frameSize, on });
    this.queue = [];
    this.kept = [];    // the last rows sent, for a resume
    this.resend = [];  // rows after a resume's resume_t, sent again before the queue
    this.lastT = -Infinity;  // the last pose's time: poses repeated after a resume are skipped
    this.seq = 0;
    this.ws = null;
    this.ready = false;
    this.stopped = false;
    this.ending = false;
    this.attempt = 0;
    this.reconnects = 0;
    this.lostOffline = 0;
    this.last = { x: 0, y: 0, psi: 0 };
    this.timer = setInterval(() => this.flush(true), FLUSH_MS);
    this.open();
  }

  open() {
    const ws = new WebSocket(socketUrl(this.url, "/v1/stream", this.device, this.token));
    ws.binaryType = "arraybuffer";
    this.ws = ws;
    this.ready = false;
    this.on.status(this.reconnects ? "reconnecting" : "connecting");
    ws.onopen = () => ws.send(JSON.stringify({ type: "hello", attachment: this.attachment,
                                               initial: this.last, resume: this.reconnects > 0 }));
    ws.onmessage = (ev) => {
      const msg = JSON.parse(ev.data);
      if (msg.type === "ready") {
        this.ready = true;
        this.attempt = 0;
        this.seq = 0;
        // Resumed: what the checkpoint does not cover goes again; else the new session
        // starts from the last pose and nothing sent before is wanted.
        const after = msg.resumed ? (msg.resume_t ?? -Infinity) : Infinity;
        this.resend = this.kept.filter((row) => row[0] > after);
        this.kept = [];
        this.on.status(this.ending ? "draining" : "streaming");
        this.flush(true);
        if (this.ending) ws.send(JSON.stringify({ type: "end" }));
      } else if (msg.type === "pose") {
        if (msg.t <= this.lastT) return;  // given before the resume
        this.lastT = msg.t;
        this.last = { x: msg.x, y: msg.y, psi: msg.psi };
      }
      this.on.message(msg);
    };
    ws.onerror = () => this.on.log("WebSocket error (is the service running at " + this.url + "?)", "err");
    ws.onclose = (ev) => this.closed(ev);
  }

  closed(ev) {
    this.ws = null;
    this.ready = false;
    const done = this.stopped || (this.ending && ev.code === 1000) || FATAL_CLOSES.has(ev.code);
    this.on.log(`connection closed: ${ev.code} ${ev.reason}`, done && ev.code !== 1000 ? "err" : "");
    if (done) {
      clearInterval(this.timer);
      this.on.status(`closed (${ev.code}${ev.reason ? ": " + ev.reason : ""})`);
      this.on.closed?.(ev);
      return;
    }
    const wait = BACKOFF_MS[Math.min(this.attempt, BACKOFF_MS.length - 1)];
    this.attempt++;
    this.reconnects++;
    this.on.status(`offline, retrying in ${(wait / 1000).toFixed(1)} s`);
    this.retry = setTimeout(() => { if (!this.stopped) this.open(); }, wait);
  }

  push(rows) {
    this.queue.push(...rows);
    const over = this.queue.length - OFFLINE_ROWS;
    if (over > 0) {  // offline too long: the oldest samples go, and are counted
      this.queue.splice(0, over);
      this.lostOffline += over;
    }
    this.flush(false);
  }

  flush(all) {
    if (!this.ready || !this.ws) return;
    while (this.resend.length) this.send(this.resend.splice(0, this.frameSize));
    while (this.queue.length >= this.frameSize || (all && this.queue.length)) {
      const rows = this.queue.splice(0, Math.min(this.frameSize, this.queue.length));
      this.send(rows);
      this.on.sent(rows);
    }
  }

  send(rows) {
    this.ws.send(binaryFrame(this.seq++, rows));
    this.kept.push(...rows);
    if (this.kept.length > KEPT_ROWS) this.kept.splice(0, this.kept.length - KEPT_ROWS);
  }

  setAttachment(value) {
    this.attachment = value;
    if (this.ready) this.ws.send(JSON.stringify({ type: "attachment", value }));
  }

  // A fix message (protocol.md, Fixes) on the open stream; false where there is none (offline,
  // or ending). Not queued: the page says so at once and the user can tap again.
  sendFix(fix) {
    if (!this.ready || this.ending) return false;
    this.ws.send(JSON.stringify(fix));
    return true;
  }

  // No more rows: send what is queued, ask for the end summary, close once it came.
  end() {
    this.ending = true;
    if (this.ready) {
      this.flush(true);
      this.ws.send(JSON.stringify({ type: "end" }));
      this.on.status("draining");
    } else if (!this.ws || this.ws.readyState !== WebSocket.CONNECTING) {
      // Offline: nobody to send the queued rows to; say how many are given up.
      if (this.queue.length) this.on.log(`${this.queue.length} queued samples not sent`, "err");
      this.stop();
    }
  }

  stop(reason = "stopped by the user") {
    this.stopped = true;
    clearTimeout(this.retry);
    clearInterval(this.timer);
    if (this.ws) this.ws.close(1000, reason);
    else this.on.status("stopped");
  }
}
