// The daemon's /ws event stream, reconnecting by itself with exponential backoff (0.5 s doubling
// to 10 s, with jitter) after the daemon restarts or the network drops.

export class LiveLink {
  constructor(url, { onMessage, onState }) {
    this.url = url;
    this.onMessage = onMessage;
    this.onState = onState;
    this.attempt = 0;
    this.connects = 0;
    this.timer = null;
    this.ws = null;
    this.pingTimer = null;
  }

  start() {
    this.open();
    // A hidden tab that comes back retries at once instead of waiting out its backoff.
    document.addEventListener('visibilitychange', () => {
      if (!document.hidden && (!this.ws || this.ws.readyState === WebSocket.CLOSED)) this.retryNow();
    });
  }

  retryNow() {
    if (this.ws && (this.ws.readyState === WebSocket.OPEN || this.ws.readyState === WebSocket.CONNECTING)) return;
    clearTimeout(this.timer);
    this.attempt = 0;
    this.open();
  }

  open() {
    this.onState(this.connects ? 'reconnecting' : 'connecting', { attempt: this.attempt });
    let ws;
    try {
      ws = new WebSocket(this.url);
    } catch {
      this.schedule();
      return;
    }
    this.ws = ws;
    ws.onopen = () => {
      this.attempt = 0;
      this.connects += 1;
      this.onState('open', { connects: this.connects });
      clearInterval(this.pingTimer);
      this.pingTimer = setInterval(() => {
        if (ws.readyState === WebSocket.OPEN) ws.send(JSON.stringify({ type: 'ping' }));
      }, 60000);
    };
    ws.onmessage = (e) => {
      let m;
      try { m = JSON.parse(e.data); } catch { return; }
      this.onMessage(m);
    };
    ws.onclose = () => {
      clearInterval(this.pingTimer);
      if (this.ws !== ws) return;
      this.ws = null;
      this.schedule();
    };
    ws.onerror = () => { /* onclose follows and schedules the retry */ };
  }

  schedule() {
    const base = Math.min(10000, 500 * 2 ** this.attempt);
    const delay = Math.round(base * (0.75 + Math.random() * 0.5));
    this.attempt += 1;
    this.onState('reconnecting', { attempt: this.attempt, delay_ms: delay });
    clearTimeout(this.timer);
    this.timer = setTimeout(() => this.open(), delay);
  }

  get isOpen() { return !!this.ws && this.ws.readyState === WebSocket.OPEN; }
}
