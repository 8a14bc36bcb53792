// Open an MCAP file the way Foxglove does (indexed reader: header, footer, summary, chunk
// indexes, zstd/lz4 chunks) and check every JSON message against its channel's JSON Schema.
//
//   node check_mcap.mjs FILE.mcap [--foxglove-schemas]
//
// Prints one JSON object on stdout:
//   {profile, library, channels: [{id, topic, messageEncoding, schemaName, schemaEncoding, count}],
//    metadata: [{name, metadata}], attachments, messageCount, statistics, errors: [...],
//    errorCount}
// and exits 1 if there is any error (errors lists the first 20), 0 otherwise.
//
// --foxglove-schemas: a channel whose schema name is a Foxglove type ("foxglove.Log", ...) is also
// validated against the official schema from @foxglove/schemas, because Foxglove's panels expect
// exactly that shape whatever schema the file itself embeds.
import { McapIndexedReader } from "@mcap/core";
import { FileHandleReadable } from "@mcap/nodejs";
import { loadDecompressHandlers } from "@mcap/support";
import Ajv from "ajv";
import Ajv2019 from "ajv/dist/2019.js";
import Ajv2020 from "ajv/dist/2020.js";
import foxgloveJsonSchemas from "@foxglove/schemas/jsonschema.js"; // CJS, no exports map
import { open } from "node:fs/promises";

const MAX_ERRORS = 20;

const argv = process.argv.slice(2);
const foxgloveSchemas = argv.includes("--foxglove-schemas");
const files = argv.filter((a) => !a.startsWith("--"));
const unknown = argv.filter((a) => a.startsWith("--") && a !== "--foxglove-schemas");
if (files.length !== 1 || unknown.length > 0) {
  process.stderr.write("usage: node check_mcap.mjs FILE.mcap [--foxglove-schemas]\n");
  process.exit(2);
}

const errors = [];
let errorCount = 0;
function addError(err) {
  errorCount++;
  if (errors.length < MAX_ERRORS) errors.push(err);
}

// BigInt does not survive JSON.stringify: keep exact values, as numbers when they fit.
const num = (v) => (typeof v === "bigint" && v <= BigInt(Number.MAX_SAFE_INTEGER) ? Number(v) : String(v));

// strict: false because real schemas carry annotation keywords ajv's strict mode rejects
// (e.g. contentEncoding on draft-07); allErrors so one report shows every problem.
const ajvOptions = { strict: false, allErrors: true };
const ajvs = {
  draft7: new Ajv(ajvOptions),
  2019: new Ajv2019(ajvOptions),
  2020: new Ajv2020(ajvOptions),
};
function ajvFor(schema) {
  const id = typeof schema.$schema === "string" ? schema.$schema : "";
  if (id.includes("2020-12")) return ajvs[2020];
  if (id.includes("2019-09")) return ajvs[2019];
  // draft-07/06 and schemas without $schema (Foxglove's own have none) use the draft-07 validator.
  if (id === "" || id.includes("draft-07") || id.includes("draft-06")) return ajvs.draft7;
  throw new Error(`unsupported JSON Schema dialect ${id}`);
}

// Official Foxglove schemas by their type name; the module exports objects titled "foxglove.X".
const officialByName = new Map();
for (const schema of Object.values(foxgloveJsonSchemas)) {
  if (schema && typeof schema.title === "string") officialByName.set(schema.title, schema);
}

function ajvMessage(validate) {
  return validate.errors
    .map((e) => `${e.instancePath || "/"} ${e.message}${e.params ? ` ${JSON.stringify(e.params)}` : ""}`)
    .join("; ");
}

async function check(path) {
  const handle = await open(path, "r");
  try {
    const reader = await McapIndexedReader.Initialize({
      readable: new FileHandleReadable(handle),
      decompressHandlers: await loadDecompressHandlers(),
    });
    return await inspect(reader);
  } finally {
    await handle.close();
  }
}

async function inspect(reader) {
  const decoder = new TextDecoder("utf-8", { fatal: true }); // Foxglove rejects non-UTF-8 JSON
  const counts = new Map();
  // Per channel: [{source, validate}] compiled once; a schema that fails to compile is an error.
  const validators = new Map();
  for (const [id, channel] of reader.channelsById) {
    counts.set(id, 0);
    const schema = reader.schemasById.get(channel.schemaId);
    const list = [];
    if (channel.messageEncoding === "json" && schema?.encoding === "jsonschema") {
      try {
        const parsed = JSON.parse(decoder.decode(schema.data));
        list.push({ source: "schema", validate: ajvFor(parsed).compile(parsed) });
      } catch (e) {
        addError({ topic: channel.topic, source: "schema", message: `bad schema ${schema.name}: ${e.message}` });
      }
    }
    if (foxgloveSchemas && channel.messageEncoding === "json" && schema?.name.startsWith("foxglove.")) {
      const official = officialByName.get(schema.name);
      if (official === undefined) {
        addError({ topic: channel.topic, source: "foxglove", message: `no Foxglove schema named ${schema.name}` });
      } else {
        list.push({ source: "foxglove", validate: ajvs.draft7.compile(official) });
      }
    }
    validators.set(id, list);
  }

  let messageCount = 0;
  for await (const msg of reader.readMessages()) {
    messageCount++;
    counts.set(msg.channelId, (counts.get(msg.channelId) ?? 0) + 1);
    const channel = reader.channelsById.get(msg.channelId);
    if (channel === undefined) {
      addError({ logTime: num(msg.logTime), source: "mcap", message: `message on unknown channel ${msg.channelId}` });
      continue;
    }
    if (channel.messageEncoding !== "json") continue;
    let value;
    try {
      value = JSON.parse(decoder.decode(msg.data));
    } catch (e) {
      addError({ topic: channel.topic, logTime: num(msg.logTime), source: "json", message: e.message });
      continue;
    }
    for (const { source, validate } of validators.get(msg.channelId)) {
      if (!validate(value)) {
        addError({ topic: channel.topic, logTime: num(msg.logTime), source, message: ajvMessage(validate) });
      }
    }
  }

  const metadata = [];
  for await (const m of reader.readMetadata()) {
    metadata.push({ name: m.name, metadata: Object.fromEntries(m.metadata) });
  }
  let attachments = 0;
  for await (const _ of reader.readAttachments()) attachments++; // reading checks their CRCs

  const st = reader.statistics;
  const statistics = st && {
    messageCount: num(st.messageCount),
    schemaCount: st.schemaCount,
    channelCount: st.channelCount,
    attachmentCount: st.attachmentCount,
    metadataCount: st.metadataCount,
    chunkCount: st.chunkCount,
    messageStartTime: num(st.messageStartTime),
    messageEndTime: num(st.messageEndTime),
    channelMessageCounts: Object.fromEntries([...st.channelMessageCounts].map(([k, v]) => [k, num(v)])),
  };
  // The summary is what Foxglove shows before reading data; it must agree with the data (a file
  // written without chunk indexes, for one, has statistics but yields no messages here).
  if (st) {
    if (st.messageCount !== BigInt(messageCount)) {
      addError({ source: "summary", message: `statistics say ${st.messageCount} messages, read ${messageCount}` });
    }
    for (const [id, n] of st.channelMessageCounts) {
      if (n !== BigInt(counts.get(id) ?? 0)) {
        addError({ source: "summary", message: `statistics say ${n} messages on channel ${id}, read ${counts.get(id) ?? 0}` });
      }
    }
  }

  const channels = [...reader.channelsById.values()].map((c) => {
    const schema = reader.schemasById.get(c.schemaId);
    return {
      id: c.id,
      topic: c.topic,
      messageEncoding: c.messageEncoding,
      schemaName: schema?.name ?? null,
      schemaEncoding: schema?.encoding ?? null,
      count: counts.get(c.id) ?? 0,
    };
  });
  return {
    profile: reader.header.profile,
    library: reader.header.library,
    channels,
    metadata,
    attachments,
    messageCount,
    statistics: statistics ?? null,
  };
}

let result = {};
try {
  result = await check(files[0]);
} catch (e) {
  // Unreadable for Foxglove: no summary, bad CRC, truncated, not MCAP at all.
  addError({ source: "reader", message: e.message });
}
process.stdout.write(`${JSON.stringify({ ...result, errors, errorCount })}\n`);
process.exitCode = errorCount > 0 ? 1 : 0;
