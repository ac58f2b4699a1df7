// A viewer of `helictl fly --live`: the Foxglove WebSocket client of @foxglove/ws-protocol
// over the `ws` package. It subscribes to every advertised channel, collects the messages
// until the server closes the connection, and writes them to a JSON file for check.py.
//
//   node client.mjs ws://127.0.0.1:PORT OUT.json [--slow] [--timeout-ms N]
//
// --slow: a viewer that stops reading once subscribed (its socket paused), to show that
// it does not delay the flight. Every wait is bounded by --timeout-ms (default 60 s).

import { writeFileSync } from "node:fs";
import wsProtocol from "@foxglove/ws-protocol";
import WebSocket from "ws";

// the package is CommonJS: its named exports hang off the default one
const { FoxgloveClient } = wsProtocol;

const [url, out, ...rest] = process.argv.slice(2);
if (!url || !out) {
  console.error("usage: node client.mjs ws://HOST:PORT OUT.json [--slow] [--timeout-ms N]");
  process.exit(2);
}
const slow = rest.includes("--slow");
const t = rest.indexOf("--timeout-ms");
const timeoutMs = t >= 0 ? Number(rest[t + 1]) : 60000;

const ws = new WebSocket(url, [FoxgloveClient.SUPPORTED_SUBPROTOCOL]);
const client = new FoxgloveClient({ ws });
const decoder = new TextDecoder();
const result = { protocol: null, serverInfo: null, channels: [], messages: [], errors: [] };
const topics = new Map();

function finish(code) {
  writeFileSync(out, JSON.stringify(result));
  process.exit(code);
}

const timer = setTimeout(() => {
  result.errors.push(`timed out after ${timeoutMs} ms`);
  finish(slow ? 0 : 1);
}, timeoutMs);

client.on("open", () => {
  result.protocol = ws.protocol;
});
client.on("serverInfo", (info) => {
  result.serverInfo = info;
});
client.on("advertise", (channels) => {
  for (const ch of channels) {
    result.channels.push(ch);
    const id = client.subscribe(ch.id);
    topics.set(id, ch.topic);
  }
  if (slow) {
    // stop reading: the server's writes to this client pile up, then stall
    setTimeout(() => ws._socket.pause(), 50);
  }
});
client.on("message", ({ subscriptionId, timestamp, data }) => {
  result.messages.push({
    topic: topics.get(subscriptionId),
    timestamp: timestamp.toString(),
    json: decoder.decode(data),
  });
});
client.on("status", (s) => result.errors.push(`status ${s.level}: ${s.message}`));
client.on("error", (e) => result.errors.push(String(e && e.message ? e.message : e)));
client.on("close", () => {
  clearTimeout(timer);
  finish(0);
});
