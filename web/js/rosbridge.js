/**
 * A small rosbridge v2 client over one websocket: subscribe, advertise/publish, call_service.
 * It reconnects with backoff (1 s doubling to 30 s) and restores its subscriptions and
 * advertisements; publishes made while disconnected are dropped (teleop must not replay a
 * stale stream), service calls fail at once. It keeps each topic's message rate and latest
 * message (`stats`) for the topic list and the inspector.
 */

/** @typedef {"connecting" | "open" | "closed" | "failed"} LinkSocketState */

export class Rosbridge {
  /**
   * @param {string} url ws:// or wss:// address
   * @param {{onState?: (state: LinkSocketState, detail: string) => void, onStatus?: (msg: any) => void}} [hooks]
   * @param {{statusLevel?: "error" | "warning" | "info"}} [options] which status frames to ask for
   *   ("info" adds the server's "queued" answer to each publish, with its message id and due time)
   */
  constructor(url, hooks = {}, { statusLevel = "error" } = {}) {
    this.url = url;
    this.hooks = hooks;
    this.statusLevel = statusLevel;
    /** @type {Map<string, {type: string, callbacks: Set<(msg: any, frame?: any) => void>, options: object}>} */
    this.topics = new Map();
    /** @type {Map<string, string>} */
    this.advertised = new Map();
    /** @type {Map<string, {resolve: (v: any) => void, reject: (e: Error) => void, timer: number}>} */
    this.calls = new Map();
    this.nextId = 1;
    this.backoffMs = 1000;
    this.everOpened = false;
    this.closedByUs = false;
    /** @type {WebSocket | null} */
    this.socket = null;
    this.retryTimer = 0;
    this.stats = new TopicStats();
    /** @type {[LinkSocketState, string] | null} the last state, for hooks set later */
    this.lastState = null;
  }

  /**
   * Hooks set after `connect()` (a page that opened its link while its modules loaded): the
   * state so far is told at once. @param {{onState?: (state: LinkSocketState, detail: string) => void, onStatus?: (msg: any) => void}} hooks
   */
  setHooks(hooks) {
    this.hooks = hooks;
    if (this.lastState) hooks.onState?.(...this.lastState);
  }

  /** @param {LinkSocketState} state @param {string} detail */
  tell(state, detail) {
    this.lastState = [state, detail];
    this.hooks.onState?.(state, detail);
  }

  connect() {
    this.closedByUs = false;
    this.tell("connecting", this.url);
    let socket;
    try {
      socket = new WebSocket(this.url);
    } catch (error) {
      this.tell("failed", String(error));
      return;
    }
    this.socket = socket;
    socket.addEventListener("open", () => {
      this.everOpened = true;
      this.backoffMs = 1000;
      // ask for status messages, so errors come back with the offending id
      this.send({ op: "set_level", level: this.statusLevel });
      for (const [topic, entry] of this.topics) this.sendSubscribe(topic, entry.type, entry.options);
      for (const [topic, type] of this.advertised) this.send({ op: "advertise", topic, type });
      this.tell("open", this.url);
    });
    socket.addEventListener("message", (event) => this.receive(event.data));
    socket.addEventListener("close", (event) => {
      this.socket = null;
      for (const [id, call] of this.calls) {
        window.clearTimeout(call.timer);
        call.reject(new Error("the link closed before the answer came"));
        this.calls.delete(id);
      }
      if (this.closedByUs) return;
      const why = event.reason || (event.code === 1006 ? "no connection" : `code ${event.code}`);
      this.tell(this.everOpened ? "closed" : "failed", why);
      this.retryTimer = window.setTimeout(() => this.connect(), this.backoffMs);
      this.backoffMs = Math.min(this.backoffMs * 2, 30000);
    });
  }

  close() {
    this.closedByUs = true;
    window.clearTimeout(this.retryTimer);
    this.socket?.close(1000, "page closed");
    this.socket = null;
  }

  get isOpen() {
    return this.socket !== null && this.socket.readyState === WebSocket.OPEN;
  }

  /** @param {object} message */
  send(message) {
    if (!this.isOpen) return false;
    /** @type {WebSocket} */ (this.socket).send(JSON.stringify(message));
    return true;
  }

  /** @param {string} data */
  receive(data) {
    let message;
    try {
      message = JSON.parse(data);
    } catch {
      return;
    }
    if (message.op === "publish") {
      this.stats.record(message.topic, message.msg, data.length);
      const entry = this.topics.get(message.topic);
      // the frame too: a durable message's id (its line id) lets a page tell it from a recorded one
      if (entry) for (const callback of entry.callbacks) callback(message.msg, message);
    } else if (message.op === "service_response") {
      const call = this.calls.get(message.id);
      if (!call) return;
      this.calls.delete(message.id);
      window.clearTimeout(call.timer);
      if (message.result === false) call.reject(new Error(typeof message.values === "string" ? message.values : JSON.stringify(message.values)));
      else call.resolve(message.values);
    } else if (message.op === "status") {
      this.hooks.onStatus?.(message);
      const call = message.id ? this.calls.get(message.id) : undefined;
      if (call && message.level === "error") {
        this.calls.delete(message.id);
        window.clearTimeout(call.timer);
        call.reject(new Error(message.msg));
      }
    }
  }

  /**
   * @param {string} topic
   * @param {string} type
   * @param {object} options
   */
  sendSubscribe(topic, type, options) {
    this.send({ op: "subscribe", id: `sub:${topic}`, topic, type, ...options });
  }

  /**
   * Subscribe to a topic; returns a function that unsubscribes this callback.
   * @param {string} topic
   * @param {string} type
   * @param {(msg: any, frame?: any) => void} callback
   * `replay`: hand this callback the topic's latest message at once, if one came already (a
   * picture asked for while the page loaded).
   * @param {{throttle_rate?: number, queue_length?: number, replay?: boolean}} [options]
   */
  subscribe(topic, type, callback, options = {}) {
    const { replay = false, ...wire } = options;
    let entry = this.topics.get(topic);
    if (!entry) {
      entry = { type, callbacks: new Set(), options: wire };
      this.topics.set(topic, entry);
      this.sendSubscribe(topic, type, wire);
    }
    entry.callbacks.add(callback);
    const latest = replay ? this.stats.topics.get(topic)?.last : undefined;
    if (latest !== undefined && latest !== null) queueMicrotask(() => entry?.callbacks.has(callback) && callback(latest));
    return () => {
      const current = this.topics.get(topic);
      if (!current) return;
      current.callbacks.delete(callback);
      if (!current.callbacks.size) {
        this.topics.delete(topic);
        this.send({ op: "unsubscribe", id: `sub:${topic}`, topic });
      }
    };
  }

  /**
   * Publish (advertising the topic first, once). False when the link is down.
   * @param {string} topic
   * @param {string} type
   * @param {object} msg
   * @param {string} [id] the frame's id, which the server's status answers (queued, refused) carry
   */
  publish(topic, type, msg, id) {
    if (!this.advertised.has(topic)) {
      this.advertised.set(topic, type);
      this.send({ op: "advertise", topic, type });
    }
    return this.send(id ? { op: "publish", id, topic, msg } : { op: "publish", topic, msg });
  }

  /**
   * Call a service; resolves with its `values`.
   * @param {string} service
   * @param {object} args
   * @param {number} [timeoutMs]
   */
  callService(service, args, timeoutMs = 10000) {
    const id = `call:${this.nextId++}`;
    return new Promise((resolve, reject) => {
      if (!this.send({ op: "call_service", id, service, args })) {
        reject(new Error("the live link is not connected"));
        return;
      }
      const timer = window.setTimeout(() => {
        this.calls.delete(id);
        reject(new Error(`no answer from ${service} within ${timeoutMs / 1000} s`));
      }, timeoutMs);
      this.calls.set(id, { resolve, reject, timer });
    });
  }
}

/** The websocket address of a path on this origin. @param {string} path */
export function socketUrl(path) {
  const scheme = location.protocol === "https:" ? "wss:" : "ws:";
  return `${scheme}//${location.host}${path}`;
}

const RATE_WINDOW_MS = 5000;

/** Per topic: arrival times over the last few seconds (the rate), the latest message, bytes. */
export class TopicStats {
  constructor() {
    /** @type {Map<string, {times: number[], last: any, lastAt: number, firstAt: number, count: number, bytes: number}>} */
    this.topics = new Map();
  }

  /** @param {string} topic @param {any} msg @param {number} bytes */
  record(topic, msg, bytes) {
    let entry = this.topics.get(topic);
    if (!entry) this.topics.set(topic, (entry = { times: [], last: null, lastAt: 0, firstAt: performance.now(), count: 0, bytes: 0 }));
    const now = performance.now();
    entry.times.push(now);
    while (entry.times.length && entry.times[0] < now - RATE_WINDOW_MS) entry.times.shift();
    entry.last = msg;
    entry.lastAt = Date.now();
    entry.count += 1;
    entry.bytes += bytes;
  }

  /** Messages per second over the last few seconds. @param {string} topic */
  rate(topic) {
    const entry = this.topics.get(topic);
    if (!entry) return 0;
    const now = performance.now();
    const recent = entry.times.filter((t) => t >= now - RATE_WINDOW_MS).length;
    // over the window, or since the topic was first seen if that is more recent
    const span = Math.min(RATE_WINDOW_MS, now - entry.firstAt) / 1000;
    return span < 1 ? recent : recent / span;
  }
}
