// Subscribes to a live autopilot with the official Foxglove WebSocket client (@foxglove/ws-protocol)
// and prints, as one JSON object on stdout, what it received: each channel as advertised, and for
// each subscribed topic the message count, bytes, arrival span and the first and last messages
// decoded; for /tick also the ticks missing between those received (the server drops a slow
// client's oldest messages: this is where they are counted).
//
//   node subscribe.mjs --url ws://127.0.0.1:8765 [--topics /tick,/pose] [--seconds S] [--idle S]
//                      [--connect-timeout S] [--stall-after N]
//
// It retries the connection until --connect-timeout (the autopilot may start after it), says
// "subscribed" on stderr once it has asked for its topics, and stops after --seconds from the
// first message, after --idle seconds without one, or when the server closes the connection.
// --stall-after N: a slow client; after N messages it stops reading its socket until a line
// comes on stdin.
import wsProtocol from "@foxglove/ws-protocol";
import WebSocket from "ws";

const { FoxgloveClient } = wsProtocol;
const SDK_SUBPROTOCOL = "foxglove.sdk.v1";

function option(name, fallback) {
  const at = process.argv.indexOf(`--${name}`);
  return at >= 0 && at + 1 < process.argv.length ? process.argv[at + 1] : fallback;
}

const url = option("url", "ws://127.0.0.1:8765");
const wanted = option("topics", "all");
const seconds = Number(option("seconds", "Infinity"));
const idle = Number(option("idle", "Infinity"));
const stallAfter = Number(option("stall-after", "Infinity"));
const connectBy = Date.now() + 1000 * Number(option("connect-timeout", "30"));
const now = () => Number(process.hrtime.bigint()) / 1e9;
const decoder = new TextDecoder();

const report = { url, server: null, channels: {}, topics: {}, tick_gaps: 0, ended: null, errors: [] };
const bySubscription = new Map();
let lastTickNs = null;
let tickPeriodNs = null;
let finished = false;
let received = 0;
let idleTimer = null;
let stalled = false;

function awaitIdle(client) {
  clearTimeout(idleTimer);
  if (Number.isFinite(idle) && !stalled) idleTimer = setTimeout(() => finish("idle", client), idle * 1000);
}

function finish(reason, client) {
  if (finished) return;
  finished = true;
  report.ended = reason;
  process.stdout.write(JSON.stringify(report) + "\n");
  if (client) client.close();
  process.exit(0);
}

function countTick(timestampNs) {
  if (lastTickNs !== null) {
    const step = timestampNs - lastTickNs;
    if (step > 0n && (tickPeriodNs === null || step < tickPeriodNs)) tickPeriodNs = step;
    if (tickPeriodNs !== null) report.tick_gaps += Number((step + tickPeriodNs / 2n) / tickPeriodNs) - 1;
  }
  lastTickNs = timestampNs;
}

function connect() {
  // foxglove-sdk's server speaks the same protocol under the name "foxglove.sdk.v1" and refuses a
  // client that does not offer it; the Foxglove app offers both names, and so does this client
  const ws = new WebSocket(url, [FoxgloveClient.SUPPORTED_SUBPROTOCOL, SDK_SUBPROTOCOL]);
  const client = new FoxgloveClient({ ws });
  let opened = false;
  client.on("open", () => { opened = true; });
  client.on("serverInfo", (info) => { report.server = { name: info.name, capabilities: info.capabilities }; });
  client.on("advertise", (channels) => {
    const before = bySubscription.size;
    for (const channel of channels) {
      report.channels[channel.topic] = { encoding: channel.encoding, schemaName: channel.schemaName,
        schemaEncoding: channel.schemaEncoding, schema: JSON.parse(channel.schema) };
      if (wanted === "all" || wanted.split(",").includes(channel.topic)) {
        const topic = { count: 0, bytes: 0, first_s: null, last_s: null, first: null, last: null };
        report.topics[channel.topic] = topic;
        bySubscription.set(client.subscribe(channel.id), [channel.topic, topic]);
      }
    }
    if (before === 0 && bySubscription.size > 0) process.stderr.write("subscribed\n");
  });
  client.on("message", ({ subscriptionId, timestamp, data }) => {
    const entry = bySubscription.get(subscriptionId);
    if (!entry) return;
    const [name, topic] = entry;
    const message = JSON.parse(decoder.decode(data));
    const at = now();
    topic.count += 1;
    topic.bytes += data.byteLength;
    topic.first_s ??= at;
    topic.last_s = at;
    topic.first ??= message;
    topic.last = message;
    if (name === "/tick") countTick(timestamp);
    received += 1;
    if (received === 1 && Number.isFinite(seconds)) setTimeout(() => finish("seconds", client), seconds * 1000);
    if (received === stallAfter) {
      stalled = true;
      ws._socket.pause();  // ws's own net.Socket: the server's writes back up until it resumes
      process.stdin.once("data", () => { stalled = false; ws._socket.resume(); awaitIdle(client); });
    }
    awaitIdle(client);
  });
  client.on("error", (error) => {
    const text = String(error?.message ?? error);
    if (!report.errors.includes(text)) report.errors.push(text);
  });
  client.on("close", () => {
    if (opened) finish("server closed", null);
    else if (Date.now() < connectBy) setTimeout(connect, 100);
    else finish("could not connect", null);
  });
}

connect();
