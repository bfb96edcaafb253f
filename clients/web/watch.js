// A /v1/watch connection: another device's poses as they are computed. It reconnects with
// the stream's back-off (BACKOFF_MS, link.js) until stopped or refused.
"use strict";

class Watch {
  // on: {message(msg), status(text), closed()}
  constructor(url, device, token, on) {
    Object.assign(this, { url, device, token, on });
    this.attempt = 0;
    this.stopped = false;
    this.open();
  }

  open() {
    const ws = new WebSocket(socketUrl(this.url, "/v1/watch", this.device, this.token));
    this.ws = ws;
    this.on.status("connecting");
    ws.onopen = () => this.on.status("watching " + this.device);
    ws.onmessage = (ev) => {
      const msg = JSON.parse(ev.data);
      if (msg.type === "watching") this.attempt = 0;
      this.on.message(msg);
    };
    ws.onclose = (ev) => {
      // 1008: a bad device id or a refused token, which retrying cannot fix.
      if (this.stopped || ev.code === 1008) {
        this.on.status(`closed (${ev.code}${ev.reason ? ": " + ev.reason : ""})`);
        this.on.closed();
        return;
      }
      const wait = BACKOFF_MS[Math.min(this.attempt++, BACKOFF_MS.length - 1)];
      this.on.status(`offline, retrying in ${(wait / 1000).toFixed(1)} s`);
      this.retry = setTimeout(() => this.open(), wait);
    };
  }

  stop() {
    this.stopped = true;
    clearTimeout(this.retry);
    // Between retries the socket is already closed and no close event will come.
    if (this.ws.readyState === WebSocket.CLOSED) {
      this.on.status("stopped");
      this.on.closed();
    } else {
      this.ws.close(1000, "stopped by the user");
    }
  }
}
