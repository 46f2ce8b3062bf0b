// A Foxglove WebSocket client nobody here wrote (@foxglove/ws-protocol over the `ws`
// package), for tests/tests/viewer.rs. Two ways:
//
// - `tour`: it connects to the viewer, subscribes to the scene, the metrics and the
//   events, counts what arrives, then clicks — a point appended to a route the CCL does
//   not have (refused), a point that becomes the route (accepted), a point outside the
//   world (refused by the viewer) — reads the parameters, sets an unknown one (refused),
//   and waits up to 20 s for a first `/events` message (a Log), then up to 1 s for the
//   obstacles to change (`obstacle_sets`: each set of obstacle ids drawn, in order).
// - `steer`: it connects (as a page of ORIGIN, `-` for none, when given), clicks the
//   point once, sets each NAME=VALUE given (one request each, in order), reads the
//   parameters, and waits for an answer to each.
// - `app`: what Lichtblick's and Foxglove Studio's 3D panel does (FoxgloveWebSocketPlayer,
//   ThreeDeeRender.tsx, publish.ts): as a page of ORIGIN, it offers its Publish tool
//   only if the server info's metadata has ROS_DISTRO (`publish_offered`), picks the
//   first of the server's supportedEncodings among json, ros1 and cdr (json when none
//   is listed), advertises the panel's three topics one by one, and publishes a click
//   as makePointMessage builds it (ROS time of now, the display frame `world`); then it
//   reads the parameters.
//
// VIEW_SUBPROTOCOLS (comma-separated) replaces the subprotocols offered
// (default foxglove.sdk.v1,foxglove.websocket.v1). It prints one JSON line of what it
// saw (`closed` when the server closed first: code and reason) and exits 0; any
// failure to connect exits 1.
//
// usage: node view_client.mjs tour URL X Y [LISTEN_SECONDS]
//        node view_client.mjs steer URL X Y [ORIGIN [NAME=VALUE ...]]
//        node view_client.mjs app URL X Y [ORIGIN]
import wsProtocol from "@foxglove/ws-protocol";
import WebSocket from "ws";

const { FoxgloveClient } = wsProtocol;

const [mode, url, xs, ys, ...rest] = process.argv.slice(2);
const point = { x: Number(xs), y: Number(ys), z: 0 };
const listen = Number(mode === "tour" ? (rest[0] ?? 3) : 0) * 1000;
const origin = mode !== "tour" && rest[0] && rest[0] !== "-" ? rest[0] : undefined;
const sets = mode === "steer" ? rest.slice(1) : [];
if (!["tour", "steer", "app"].includes(mode)) {
  console.log(JSON.stringify({ error: `unknown mode ${mode}` }));
  process.exit(1);
}
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
const seen = {
  server: null,
  protocol: null,
  metadata: null,
  closed: null,
  capabilities: [],
  topics: [],
  counts: {},
  rate_hz: {},
  metrics_last: null,
  events: [],
  statuses: [],
  obstacle_sets: [],
  parameters: null,
  // Each parameterValues answer by request id: the names and values it carried.
  answers: {},
};
const bail = (why) => {
  console.log(JSON.stringify({ error: why, ...seen }));
  process.exit(1);
};
setTimeout(() => bail("timed out"), 60_000).unref();

// The Foxglove SDK's server names the protocol `foxglove.sdk.v1` (the same messages as
// the spec's `foxglove.websocket.v1`, the one this client names); offer both.
const offered = (process.env.VIEW_SUBPROTOCOLS ?? `foxglove.sdk.v1,${FoxgloveClient.SUPPORTED_SUBPROTOCOL}`)
  .split(",")
  .filter((p) => p !== "");
const ws = new WebSocket(url, offered, { origin });
const client = new FoxgloveClient({ ws });
let finished = false;
const finish = () => {
  finished = true;
  client.close();
  console.log(JSON.stringify(seen));
  process.exit(0);
};
client.on("close", (e) => {
  if (finished) return;
  // Closed by the server (the gate's refusal in the protocol): what it said, and stop.
  seen.closed = { code: e.code, reason: String(e.reason ?? "") };
  finish();
});
const bySub = new Map();
const wanted = ["/swarm/robots", "/swarm/links", "/metrics", "/world/obstacles", "/events"];
const schemas = new Map();
client.on("error", (e) => bail(`websocket: ${e?.message ?? e}`));
client.on("serverInfo", (info) => {
  seen.server = info.name;
  seen.capabilities = info.capabilities;
  seen.metadata = info.metadata ?? null;
  seen.encodings = info.supportedEncodings ?? null;
});
client.on("advertise", (channels) => {
  for (const ch of channels) {
    seen.topics.push(ch.topic);
    schemas.set(ch.topic, ch.schemaName);
    if (wanted.includes(ch.topic)) {
      bySub.set(client.subscribe(ch.id), ch.topic);
      seen.counts[ch.topic] = 0;
    }
  }
});
client.on("message", ({ subscriptionId, data }) => {
  const topic = bySub.get(subscriptionId);
  if (!topic) return;
  seen.counts[topic] += 1;
  if (topic === "/metrics") {
    seen.metrics_last = JSON.parse(new TextDecoder().decode(data));
  }
  if (topic === "/events") {
    seen.events.push({ schema: schemas.get(topic), log: logMessage(data) });
  }
  if (topic === "/world/obstacles") {
    // Each distinct set of obstacles drawn, in order (events add and remove them).
    const ids = sceneIds(data).filter((id) => id.startsWith("obstacle/")).join(",");
    if (seen.obstacle_sets.at(-1) !== ids) seen.obstacle_sets.push(ids);
  }
});
client.on("status", (s) => seen.statuses.push({ level: s.level, message: s.message, id: s.id }));
client.on("parameterValues", (p) => {
  if (p.id === "get") seen.parameters = p.parameters.map((q) => q.name);
  seen.answers[p.id] = p.parameters.map((q) => [q.name, q.value]);
});

// The fields of a protobuf message: [field, wire type, value] (varint, or the bytes of
// a length-delimited field); fixed-size fields skipped.
function fields(bytes) {
  const out = [];
  let i = 0;
  const varint = () => {
    let v = 0;
    for (let shift = 0; ; shift += 7) {
      const b = bytes[i++];
      v += (b & 0x7f) * 2 ** shift;
      if (b < 0x80) return v;
    }
  };
  while (i < bytes.length) {
    const key = varint();
    const [field, wire] = [key >>> 3, key & 7];
    if (wire === 0) out.push([field, wire, varint()]);
    else if (wire === 2) {
      const len = varint();
      out.push([field, wire, bytes.subarray(i, i + len)]);
      i += len;
    } else if (wire === 1) i += 8;
    else if (wire === 5) i += 4;
    else return out;
  }
  return out;
}

// The entity ids of a foxglove.SceneUpdate (2 entities; an entity's 3 id).
function sceneIds(data) {
  const bytes = new Uint8Array(data.buffer, data.byteOffset, data.byteLength);
  return fields(bytes)
    .filter(([f, w]) => f === 2 && w === 2)
    .map(([, , e]) => fields(e).find(([f, w]) => f === 3 && w === 2))
    .map((id) => (id ? new TextDecoder().decode(id[2]) : ""));
}

// foxglove.Log as protobuf: the fields a Log panel shows (2 level, 3 message, 4 name).
function logMessage(data) {
  const bytes = new Uint8Array(data.buffer, data.byteOffset, data.byteLength);
  const out = {};
  let i = 0;
  const varint = () => {
    let v = 0;
    for (let shift = 0; ; shift += 7) {
      const b = bytes[i++];
      v += (b & 0x7f) * 2 ** shift;
      if (b < 0x80) return v;
    }
  };
  while (i < bytes.length) {
    const key = varint();
    const [field, wire] = [key >>> 3, key & 7];
    if (wire === 0) {
      const v = varint();
      if (field === 2) out.level = v;
    } else if (wire === 2) {
      const len = varint();
      const text = new TextDecoder().decode(bytes.subarray(i, i + len));
      if (field === 3) out.message = text;
      if (field === 4) out.name = text;
      i += len;
    } else if (wire === 1) {
      i += 8;
    } else if (wire === 5) {
      i += 4;
    } else {
      return { error: `wire type ${wire}` };
    }
  }
  return out;
}

await new Promise((resolve) => client.on("open", resolve));
seen.protocol = ws.protocol;
await sleep(listen);
for (const [topic, n] of Object.entries(seen.counts)) {
  seen.rate_hz[topic] = n / (listen / 1000);
}

const enc = (v) => new TextEncoder().encode(JSON.stringify(v));
const stamped = (p) => ({
  header: { stamp: { sec: 0, nsec: 0 }, frame_id: "world" },
  point: p,
});
const waitStatus = async (n) => {
  for (let i = 0; i < 100 && seen.statuses.length < n; i++) await sleep(100);
};
if (mode === "app") {
  // The server info first: the app decides on it.
  for (let i = 0; i < 50 && seen.server === null; i++) await sleep(100);
  seen.publish_offered = Boolean(seen.metadata?.ROS_DISTRO) && seen.capabilities.includes("clientPublish");
  if (!seen.publish_offered) {
    // An app stays connected; a second is enough for a server that closes to do so.
    await sleep(1000);
    finish();
  }
  seen.encoding = seen.encodings
    ? seen.encodings.find((e) => ["json", "ros1", "cdr"].includes(e))
    : "json";
  if (seen.encoding !== "json") finish();
  const channels = {};
  for (const [topic, schemaName] of [
    ["/move_base_simple/goal", "geometry_msgs/PoseStamped"],
    ["/clicked_point", "geometry_msgs/PointStamped"],
    ["/initialpose", "geometry_msgs/PoseWithCovarianceStamped"],
  ]) {
    channels[topic] = client.advertise({ topic, encoding: seen.encoding, schemaName });
  }
  await sleep(200);
  const ms = Date.now();
  const stamp = { sec: Math.floor(ms / 1000), nsec: (ms % 1000) * 1e6 };
  const msg = { header: { stamp, frame_id: "world" }, point: { x: point.x, y: point.y, z: 0 } };
  seen.published = msg;
  client.sendMessage(channels["/clicked_point"], new TextEncoder().encode(JSON.stringify(msg)));
  for (let i = 0; i < 100 && seen.statuses.filter((s) => !s.id).length < 1; i++) await sleep(100);
  client.getParameters([], "get");
  for (let i = 0; i < 100 && !("get" in seen.answers); i++) await sleep(100);
  finish();
}
const schemaName = "geometry_msgs/PointStamped";
const append = client.advertise({ topic: "/clicked_point/append", encoding: "json", schemaName });
const route = client.advertise({ topic: "/clicked_point", encoding: "json", schemaName });
await sleep(200);
if (mode === "steer") {
  // Statuses that answer a command: the viewer's gate check (an id of its own) is not one.
  const answers = () => seen.statuses.filter((s) => !s.id).length;
  const waitAnswer = async (n) => {
    for (let i = 0; i < 100 && answers() < n; i++) await sleep(100);
  };
  client.sendMessage(route, enc(stamped(point)));
  await waitAnswer(1);
  for (const [i, kv] of sets.entries()) {
    const [name, value] = kv.split("=");
    client.setParameters([{ name, value: Number(value) }], `set${i}`);
    for (let j = 0; j < 100 && !(`set${i}` in seen.answers); j++) await sleep(100);
  }
  client.getParameters([], "get");
  for (let i = 0; i < 100 && !("get" in seen.answers); i++) await sleep(100);
  finish();
}
client.sendMessage(append, enc(stamped(point)));
await waitStatus(1);
client.sendMessage(route, enc(stamped(point)));
await waitStatus(2);
client.sendMessage(route, enc(stamped({ x: 1e6, y: 0, z: 0 })));
await waitStatus(3);
client.getParameters([], "get");
for (let i = 0; i < 50 && seen.parameters === null; i++) await sleep(100);
client.setParameters([{ name: "fluid.no_such_parameter", value: 1 }], "set");
await waitStatus(4);
for (let i = 0; i < 200 && seen.events.length === 0; i++) await sleep(100);
// An event that changes the world is drawn at once; the periodic resend is 2 s away.
for (let i = 0; i < 10 && seen.obstacle_sets.length < 2; i++) await sleep(100);
finish();
