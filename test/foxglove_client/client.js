// A Foxglove WebSocket client for the mc_ros tests, driven through stdin/stdout.
//
//   node client.js ws://127.0.0.1:8765
//
// It connects with @foxglove/ws-protocol's FoxgloveClient (the protocol library of the
// Foxglove app) over the `ws` package and prints every server event as one JSON line on
// stdout: {"event": "serverInfo" | "advertise" | "advertiseServices" | "status" |
// "parameterValues" | "message" | "time" | "serviceCallResponse" | "serviceCallFailure" |
// "playbackState" | "open" | "close" | "error", ...}. Binary payloads are base64 ("data").
// It reads one JSON command per line on stdin:
//   {"op": "subscribeAll"}                      subscribe to every advertised channel
//   {"op": "subscribe", "topics": [...]}        subscribe to these topics
//   {"op": "getParameters", "names": [...], "id": "..."}
//   {"op": "setParameters", "parameters": [{"name", "value", "type"?}], "id": "..."}
//   {"op": "subscribeParameterUpdates", "names": [...]}
//   {"op": "callService", "name": "...", "callId": N, "encoding": "cdr", "data": base64}
//   {"op": "playbackControl", "command": "play" | "pause", "speed": S, "seekTime": "ns" | null,
//    "requestId": "..."}
//   {"op": "close"}                             close the connection and exit
// Playback control is not in ws-protocol 0.8.0's client: its binary messages (client opcode 3,
// server opcode 5) are written and read here, beside the library, on the same socket.
"use strict";

const readline = require("readline");
const WebSocket = require("ws");
const { FoxgloveClient } = require("@foxglove/ws-protocol");

const url = process.argv[2];
// The SDK server speaks protocol v1 under the subprotocol name "foxglove.sdk.v1"; ws-protocol
// 0.8.0 names it "foxglove.websocket.v1". Both are offered, as the Foxglove app does.
const ws = new WebSocket(url, ["foxglove.sdk.v1", FoxgloveClient.SUPPORTED_SUBPROTOCOL]);

function out(obj) {
  process.stdout.write(JSON.stringify(obj) + "\n");
}

function b64(view) {
  return Buffer.from(view.buffer, view.byteOffset, view.byteLength).toString("base64");
}

// The IWebSocket handed to FoxgloveClient: everything passes through, except the server's
// PlaybackState binary messages (opcode 5), which are decoded here.
const PLAYBACK_STATE = 5;
const STATUS_NAMES = ["playing", "paused", "buffering", "ended"];
const proxy = {
  binaryType: "arraybuffer",
  get protocol() {
    return ws.protocol;
  },
  onerror: null,
  onopen: null,
  onclose: null,
  onmessage: null,
  close() {
    ws.close();
  },
  send(data, options) {
    ws.send(data, options);
  },
};
ws.binaryType = "arraybuffer";
ws.onopen = (ev) => proxy.onopen && proxy.onopen(ev);
ws.onerror = (ev) => proxy.onerror && proxy.onerror(ev);
ws.onclose = (ev) => proxy.onclose && proxy.onclose(ev);
ws.onmessage = (ev) => {
  if (ev.data instanceof ArrayBuffer) {
    const view = new DataView(ev.data);
    if (view.byteLength >= 19 && view.getUint8(0) === PLAYBACK_STATE) {
      const idLen = view.getUint32(15, true);
      const requestId = Buffer.from(ev.data, 19, idLen).toString("utf8");
      out({
        event: "playbackState",
        status: STATUS_NAMES[view.getUint8(1)] || String(view.getUint8(1)),
        currentTime: view.getBigUint64(2, true).toString(),
        speed: view.getFloat32(10, true),
        didSeek: view.getUint8(14) !== 0,
        requestId,
      });
      return;
    }
  }
  proxy.onmessage && proxy.onmessage(ev);
};

const client = new FoxgloveClient({ ws: proxy });
const channels = new Map(); // channel id -> channel
const subscriptions = new Map(); // subscription id -> channel
const services = new Map(); // name -> service

client.on("open", () => out({ event: "open" }));
client.on("error", (err) => out({ event: "error", message: String(err && err.message) }));
client.on("close", (ev) => {
  out({ event: "close", code: ev && ev.code });
  process.exit(0);
});
let ready = false; // commands wait for the server's serverInfo
const pending = [];
client.on("serverInfo", (info) => {
  out({ event: "serverInfo", ...info });
  ready = true;
  for (const line of pending.splice(0)) handle(line);
});
client.on("status", (s) => out({ event: "status", ...s }));
client.on("advertise", (chs) => {
  for (const ch of chs) channels.set(ch.id, ch);
  out({ event: "advertise", channels: chs });
});
client.on("unadvertise", (ids) => out({ event: "unadvertise", channelIds: ids }));
client.on("advertiseServices", (svcs) => {
  for (const s of svcs) services.set(s.name, s);
  out({ event: "advertiseServices", services: svcs });
});
client.on("parameterValues", (pv) => out({ event: "parameterValues", ...pv }));
client.on("time", (t) => out({ event: "time", timestamp: t.timestamp.toString() }));
client.on("message", (m) => {
  const ch = subscriptions.get(m.subscriptionId);
  out({
    event: "message",
    topic: ch ? ch.topic : null,
    logTime: m.timestamp.toString(),
    data: b64(m.data),
  });
});
client.on("serviceCallResponse", (r) =>
  out({
    event: "serviceCallResponse",
    serviceId: r.serviceId,
    callId: r.callId,
    encoding: r.encoding,
    data: b64(r.data),
  }),
);
client.on("serviceCallFailure", (f) => out({ event: "serviceCallFailure", ...f }));

function subscribe(ch) {
  const id = client.subscribe(ch.id);
  subscriptions.set(id, ch);
}

function playbackControl(cmd) {
  const idBytes = Buffer.from(cmd.requestId || "", "utf8");
  const buf = Buffer.alloc(1 + 1 + 4 + 1 + 8 + 4 + idBytes.length);
  let o = 0;
  buf.writeUInt8(3, o); // client binary opcode: playback control request
  o += 1;
  buf.writeUInt8(cmd.command === "pause" ? 1 : 0, o);
  o += 1;
  buf.writeFloatLE(cmd.speed === undefined ? 1.0 : cmd.speed, o);
  o += 4;
  const seek = cmd.seekTime === undefined || cmd.seekTime === null ? null : BigInt(cmd.seekTime);
  buf.writeUInt8(seek === null ? 0 : 1, o);
  o += 1;
  buf.writeBigUInt64LE(seek === null ? 0n : seek, o);
  o += 8;
  buf.writeUInt32LE(idBytes.length, o);
  o += 4;
  idBytes.copy(buf, o);
  ws.send(buf);
}

const rl = readline.createInterface({ input: process.stdin });
rl.on("line", (line) => {
  if (!line.trim()) return;
  if (ready) handle(line);
  else pending.push(line);
});

function handle(line) {
  let cmd;
  try {
    cmd = JSON.parse(line);
  } catch (err) {
    out({ event: "error", message: `bad command: ${line}` });
    return;
  }
  switch (cmd.op) {
    case "subscribeAll":
      for (const ch of channels.values()) subscribe(ch);
      out({ event: "subscribed", topics: [...channels.values()].map((c) => c.topic) });
      break;
    case "subscribe":
      for (const ch of channels.values()) if (cmd.topics.includes(ch.topic)) subscribe(ch);
      out({ event: "subscribed", topics: cmd.topics });
      break;
    case "getParameters":
      client.getParameters(cmd.names || [], cmd.id);
      break;
    case "setParameters":
      client.setParameters(cmd.parameters, cmd.id);
      break;
    case "subscribeParameterUpdates":
      client.subscribeParameterUpdates(cmd.names);
      break;
    case "callService": {
      const svc = services.get(cmd.name);
      if (!svc) {
        out({ event: "error", message: `no service ${cmd.name}` });
        break;
      }
      client.sendServiceCallRequest({
        serviceId: svc.id,
        callId: cmd.callId || 1,
        encoding: cmd.encoding || "cdr",
        data: new Uint8Array(Buffer.from(cmd.data || "", "base64")),
      });
      break;
    }
    case "playbackControl":
      playbackControl(cmd);
      break;
    case "close":
      client.close();
      break;
    default:
      out({ event: "error", message: `unknown op ${cmd.op}` });
  }
}
rl.on("close", () => client.close());
