// The dashboard's only way to the rig: the public API, by relative URLs (same origin), with the
// session cookie the daemon set (credentials: 'same-origin'). No private route acts.

/** An answer of the API that is not 2xx: `status`, and the API's `{error, field, reason}`. */
export class ApiError extends Error {
  constructor(status, body, what) {
    const reason = (body && body.reason) || `HTTP ${status}`;
    super(`${what}: ${reason}`);
    this.status = status;
    this.error = body && body.error;
    this.field = body && body.field;
    this.reason = reason;
  }
}

async function answer(response, what) {
  const type = response.headers.get('content-type') || '';
  const body = type.includes('application/json') ? await response.json() : await response.text();
  if (!response.ok) throw new ApiError(response.status, typeof body === 'object' ? body : null, what);
  return body;
}

/** GET `path` (JSON, or text for other content types). */
export async function get(path) {
  const response = await fetch(path, { credentials: 'same-origin', cache: 'no-store' });
  return answer(response, `GET ${path}`);
}

/** POST `body` (default `{}`) as JSON to `path`; throws ApiError with the loop's reason on 409. */
export async function post(path, body = {}) {
  const response = await fetch(path, {
    method: 'POST',
    credentials: 'same-origin',
    headers: { 'Content-Type': 'application/json' },
    body: JSON.stringify(body),
  });
  return answer(response, `POST ${path}`);
}

/**
 * A WebSocket stream of the API that reconnects when it drops (1 s, doubling up to 10 s).
 *
 * @param {string} path e.g. `/v1/stream/telemetry?rate=30`
 * @param {(message: object) => void} onMessage each JSON message
 * @param {(open: boolean, why: string) => void} onState told when it opens or drops
 * @returns {{close: () => void, url: () => string}}
 */
export function stream(path, onMessage, onState) {
  let socket = null;
  let delay = 1000;
  let closed = false;
  let timer = 0;
  const scheme = location.protocol === 'https:' ? 'wss' : 'ws';
  const url = () => `${scheme}://${location.host}${typeof path === 'function' ? path() : path}`;

  function open() {
    socket = new WebSocket(url());
    socket.onopen = () => {
      delay = 1000;
      onState(true, '');
    };
    socket.onmessage = (event) => {
      let message;
      try {
        message = JSON.parse(event.data);
      } catch (err) {
        console.error(`${path}: not JSON`, err);
        return;
      }
      onMessage(message);
    };
    socket.onclose = (event) => {
      if (closed) return;
      onState(false, event.reason || `closed (code ${event.code})`);
      timer = setTimeout(open, delay);
      delay = Math.min(10000, delay * 2);
    };
  }
  open();
  return {
    close() {
      closed = true;
      clearTimeout(timer);
      if (socket) socket.close();
    },
    url,
  };
}
