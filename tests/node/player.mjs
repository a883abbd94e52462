// What Lichtblick's RosbridgePlayer does on connecting, with its own libraries, against a run.
//
//   node player.mjs '{"url": "ws://...", "topics": ["/odom"], "count": 3, "within_ms": 20000,
//                     "publish": {"topic": "/cmd_vel", "type": "geometry_msgs/Twist", "msg": {...}}}'
//
// It calls /rosapi/topics_and_raw_types, parses every definition with @lichtblick/rosmsg,
// builds a ROS 1 MessageReader per type, calls /rosapi/nodes and /rosapi/node_details, then
// subscribes to each topic twice, on two connections: as plain JSON, then (once JSON came)
// with compression "cbor-raw", decoded with the reader as the player does; optionally advertises and publishes
// one message (the teleop panel). It prints one JSON object: what it listed, what it decoded
// and what the JSON carried, each message with the time it arrived (ms since the epoch).
import { createRequire } from "node:module";

const require = createRequire(import.meta.url);
// the package's build expects the browser's WebSocket (node 20 has none): the ws package's
globalThis.WebSocket ??= require("ws");
const roslib = require("@lichtblick/roslibjs");
const { parse } = require("@lichtblick/rosmsg");
const { MessageReader } = require("@lichtblick/rosmsg-serialization");

const options = JSON.parse(process.argv[2]);

function connect(url) {
  return new Promise((resolve, reject) => {
    const ros = new roslib.Ros({ url, transportLibrary: "websocket" });
    ros.on("connection", () => resolve(ros));
    ros.on("error", (error) => reject(new Error(`connection failed: ${error?.message ?? error}`)));
  });
}

function call(fn) {
  return new Promise((resolve, reject) => fn(resolve, reject));
}

// JSON-safe: bytes as base64, typed arrays as plain arrays, ROS 1 times as {secs, nsecs}
function plain(value) {
  if (value instanceof Uint8Array) return { base64: Buffer.from(value).toString("base64") };
  if (ArrayBuffer.isView(value)) return Array.from(value);
  if (Array.isArray(value)) return value.map(plain);
  if (value && typeof value === "object") {
    const keys = Object.keys(value);
    if (keys.length === 2 && "sec" in value && "nsec" in value) {
      return { secs: value.sec, nsecs: value.nsec };
    }
    return Object.fromEntries(keys.map((key) => [key, plain(value[key])]));
  }
  return value;
}

const raw = await connect(options.url);
const json = await connect(options.url);
const listing = await call((ok, fail) => raw.getTopicsAndRawTypes(ok, fail));
const readers = {};
const parseErrors = [];
for (let i = 0; i < listing.topics.length; i++) {
  const type = listing.types[i];
  try {
    readers[type] ??= new MessageReader(parse(listing.typedefs_full_text[i], { ros2: false }));
  } catch (error) {
    parseErrors.push(`${listing.topics[i]} (${type}): ${error.message}`);
  }
}
const nodes = await call((ok, fail) => raw.getNodes(ok, fail));
const details = {};
for (const node of nodes) {
  details[node] = await call((ok, fail) =>
    raw.getNodeDetails(node, (subscribing, publishing, services) =>
      ok({ subscribing, publishing, services }), fail),
  );
}

const decoded = {};
const carried = {};
const done = [];
for (const name of options.topics) {
  decoded[name] = [];
  carried[name] = [];
  const type = listing.types[listing.topics.indexOf(name)];
  const reader = readers[type];
  // JSON first: every message cbor-raw then decodes has come (or is coming) as JSON too
  const heard = new Promise((resolve) => {
    new roslib.Topic({ ros: json, name }).subscribe((message) => {
      carried[name].push({ at: Date.now(), message });
      resolve();
    });
  });
  done.push(
    heard.then(
      () =>
        new Promise((resolve) => {
          if (!reader) {
            decoded[name].push({ error: `no reader for ${name} (${type})` });
            resolve();
            return;
          }
          new roslib.Topic({ ros: raw, name, compression: "cbor-raw" }).subscribe((message) => {
            if (decoded[name].length >= options.count) return;
            const bytes = new Uint8Array(message.bytes);
            decoded[name].push({
              at: Date.now(),
              secs: message.secs,
              message: plain(reader.readMessage(bytes)),
            });
            if (decoded[name].length === options.count) resolve();
          });
        }),
    ),
  );
}

let publishedAt = null;
if (options.publish) {
  const { topic, type, msg } = options.publish;
  const teleop = new roslib.Topic({ ros: raw, name: topic, messageType: type });
  teleop.advertise();
  teleop.publish(msg);
  publishedAt = Date.now();
}

// A message's stamp (its header's, or an event's own) names it on both connections.
const stampOf = (message) => {
  const stamp = message?.header?.stamp ?? message?.stamp;
  return stamp === undefined ? undefined : `${stamp.secs}.${stamp.nsecs}`;
};
const deadline = Date.now() + options.within_ms;
const timeout = new Promise((resolve) => setTimeout(() => resolve("timeout"), options.within_ms));
const outcome = await Promise.race([Promise.all(done).then(() => "done"), timeout]);
// The JSON connection is another socket: it may be behind. Wait (to the deadline) until it
// has carried every decoded message, then report only those it carried (pictures are big).
const wanted = (name) =>
  new Set(decoded[name].filter((item) => !item.error).map((item) => stampOf(item.message)));
const caughtUp = () =>
  options.topics.every((name) => {
    const have = new Set(carried[name].map((item) => stampOf(item.message)));
    return [...wanted(name)].every((stamp) => have.has(stamp));
  });
while (!caughtUp() && Date.now() < deadline) {
  await new Promise((resolve) => setTimeout(resolve, 50));
}
for (const name of options.topics) {
  const keep = wanted(name);
  if (!keep.has(undefined)) {
    carried[name] = carried[name].filter((item) => keep.has(stampOf(item.message)));
  }
}
const report = { outcome, listing, parseErrors, nodes, details, decoded, carried, publishedAt };
raw.close();
json.close();
// exit once the report is written (a pipe takes it in parts)
process.stdout.write(JSON.stringify(report) + "\n", () => process.exit(0));
