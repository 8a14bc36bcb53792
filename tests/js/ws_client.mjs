// A real Foxglove WebSocket client (@foxglove/ws-protocol over ws): connects, subscribes to
// every channel the server advertises and prints what it saw as JSON lines on stdout:
//   {"kind":"serverInfo","name":…,"capabilities":[…]}
//   {"kind":"channel","id":…,"topic":…,"encoding":…,"schemaName":…,"schemaEncoding":…,"schema":…}
//   {"kind":"subscribed","channels":N}
//   {"kind":"message","topic":…,"logTime":"ns as a decimal string","body":"base64","data":{…}}
//   {"kind":"closed","code":…}                                   (then exits 0)
//
//   node ws_client.mjs --url ws://127.0.0.1:8765 [--connect-timeout 20] [--timeout 60]
//                      [--stall | --stall-after N]
//
// --connect-timeout: keep trying to connect for that long (the server may not be up yet).
// --stall: after subscribing, stop reading the socket (ws.pause()): a client that never reads;
//   it prints {"kind":"stalled"} and waits to be killed. --stall-after N: the same after N
//   messages (so the caller knows the subscription is live).
// Exit 2 (and a line on stderr) if nothing connects in time or the overall timeout passes.
import wsProtocol from "@foxglove/ws-protocol"; // CommonJS under Node: its exports object
import WebSocket from "ws";

const { FoxgloveClient } = wsProtocol;

function parseArgs(argv) {
  const args = { url: null, connectTimeout: 20, timeout: 60, stallAfter: null };
  for (let i = 0; i < argv.length; i++) {
    const a = argv[i];
    if (a === "--url") args.url = argv[++i];
    else if (a === "--connect-timeout") args.connectTimeout = Number(argv[++i]);
    else if (a === "--timeout") args.timeout = Number(argv[++i]);
    else if (a === "--stall") args.stallAfter = 0;
    else if (a === "--stall-after") args.stallAfter = Number(argv[++i]);
    else throw new Error(`unknown argument ${a}`);
  }
  if (!args.url) throw new Error("--url is required");
  return args;
}

const args = parseArgs(process.argv.slice(2));
const out = (obj) => process.stdout.write(JSON.stringify(obj) + "\n");
const fail = (text) => {
  process.stderr.write(`ws_client: ${text}\n`);
  process.exit(2);
};
setTimeout(() => fail(`no close within ${args.timeout} s`), args.timeout * 1000).unref();

// The 0.30 foxglove-sdk server accepts only foxglove.sdk.v1; FoxgloveClient's own constant is
// foxglove.websocket.v1 (what older servers want): offer both.
const SUBPROTOCOLS = ["foxglove.sdk.v1", FoxgloveClient.SUPPORTED_SUBPROTOCOL];

const deadline = Date.now() + args.connectTimeout * 1000;
const decoder = new TextDecoder();

// One connection attempt; a refused one is tried again until --connect-timeout. The client is
// built with its socket, before any event: the server sends its serverInfo and advertise at
// once, and a handler set a tick later would miss them.
function attempt() {
  const ws = new WebSocket(args.url, SUBPROTOCOLS);
  const client = new FoxgloveClient({ ws });
  const bySubscription = new Map();
  let opened = false;
  let received = 0;
  const stall = () => {
    ws.pause(); // never reads again: the server's queue for this client fills
    setInterval(() => {}, 1 << 30); // a paused socket keeps no event loop alive: stay until killed
    out({ kind: "stalled" });
  };

  client.on("open", () => {
    opened = true;
  });
  client.on("error", (err) => {
    if (opened) {
      process.stderr.write(`ws_client: ${err?.message ?? err}\n`);
    } else if (Date.now() > deadline) {
      fail(`cannot connect to ${args.url}: ${err?.message ?? err}`);
    }
  });
  client.on("close", (event) => {
    if (!opened) {
      setTimeout(attempt, 50);
      return;
    }
    out({ kind: "closed", code: event?.code ?? null });
    process.exit(0);
  });
  client.on("serverInfo", (info) => {
    out({ kind: "serverInfo", name: info.name, capabilities: info.capabilities });
  });
  client.on("advertise", (channels) => {
    for (const ch of channels) {
      out({
        kind: "channel",
        id: ch.id,
        topic: ch.topic,
        encoding: ch.encoding,
        schemaName: ch.schemaName,
        schemaEncoding: ch.schemaEncoding,
        schema: ch.schema,
      });
      bySubscription.set(client.subscribe(ch.id), ch);
    }
    out({ kind: "subscribed", channels: bySubscription.size });
    if (args.stallAfter === 0) stall();
  });
  client.on("message", ({ subscriptionId, timestamp, data }) => {
    const ch = bySubscription.get(subscriptionId);
    const bytes = Buffer.from(data.buffer, data.byteOffset, data.byteLength);
    out({
      kind: "message",
      topic: ch ? ch.topic : null,
      logTime: timestamp.toString(),
      body: bytes.toString("base64"),
      data: ch && ch.encoding === "json" ? JSON.parse(decoder.decode(bytes)) : null,
    });
    received += 1;
    if (received === args.stallAfter) stall();
  });
}

attempt();
