// An independent reader for tests/test_foxglove.py: Foxglove's own MCAP reader
// (@mcap/core) and message schemas (@foxglove/schemas) check our MCAP files.
//
//   node validate_mcap.mjs FILE.mcap...   ->  one JSON report on stdout
//
// For every channel: every message is validated (ajv, JSON Schema 2020-12)
// against Foxglove's published schema when the schema name is foxglove.*,
// else against the schema stored in the file; the stored foxglove.* schemas
// are compared with Foxglove's (descriptions aside). SceneUpdate and
// FrameTransforms messages are checked for well-formedness: ids, frame ids,
// {sec, nsec} timestamps equal to the message's log time, unit quaternions,
// index ranges, colours in [0, 1], and one parent per frame (a tree rooted at
// "world"), and every stored schema is checked to lie in the subset of JSON
// Schema that Foxglove's JSON-channel parser reads (foxgloveParseError).
import { readFile } from "node:fs/promises";
import { McapIndexedReader } from "@mcap/core";
import { createRequire } from "node:module";
import Ajv2020 from "ajv/dist/2020.js";
import { decompress } from "fzstd";

const foxglove = createRequire(import.meta.url)("@foxglove/schemas/jsonschema");
const QUAT_TOL = 1e-6;
const ajv = new Ajv2020({ strict: false, allErrors: false });

function strip(o) {
  if (Array.isArray(o)) return o.map(strip);
  if (o && typeof o === "object") {
    return Object.fromEntries(
      Object.entries(o)
        .filter(([k]) => k !== "description" && k !== "$comment")
        .map(([k, v]) => [k, strip(v)]),
    );
  }
  return o;
}

function sameJson(a, b) {
  if (Array.isArray(a) !== Array.isArray(b)) return false;
  if (a && b && typeof a === "object" && typeof b === "object") {
    const ka = Object.keys(a).sort(), kb = Object.keys(b).sort();
    return ka.length === kb.length && ka.every((k, i) => k === kb[i] && sameJson(a[k], b[k]));
  }
  return a === b;
}

// The subset of JSON Schema that Foxglove's (and Lichtblick's) JSON-channel
// parser turns into message datatypes, as its source states it: the root and
// every nested object has "type": "object" and "properties"; every field has one
// "type" string among boolean, string, number, integer, object, array (strings
// may be base64 "contentEncoding"); array items are boolean, string, number,
// integer or object; "oneOf" only lists numeric consts (enums). A schema outside
// it makes the whole channel unreadable there. Returns the first violation or null.
function foxgloveParseError(schema, path = "") {
  if (schema.type !== "object") return `${path || "root"}: type ${JSON.stringify(schema.type)}`;
  if (!schema.properties || typeof schema.properties !== "object") return `${path}: no properties`;
  for (const [name, f] of Object.entries(schema.properties)) {
    const p = path ? `${path}.${name}` : name;
    if (Array.isArray(f.oneOf)) {
      if (!f.oneOf.every((a) => typeof a.const === "number")) return `${p}: non-numeric oneOf`;
      continue;
    }
    if (f.type === "object") {
      const e = foxgloveParseError(f, p);
      if (e) return e;
    } else if (f.type === "array") {
      const it = f.items ?? {};
      if (it.type === "object") {
        const e = foxgloveParseError(it, `${p}[]`);
        if (e) return e;
      } else if (!["boolean", "string", "number", "integer"].includes(it.type)) {
        return `${p}[]: item type ${JSON.stringify(it.type)}`;
      } else if (it.contentEncoding !== undefined) return `${p}[]: contentEncoding`;
    } else if (f.type === "string") {
      if (f.contentEncoding !== undefined && f.contentEncoding !== "base64") return `${p}: encoding`;
    } else if (!["boolean", "number", "integer"].includes(f.type)) {
      return `${p}: type ${JSON.stringify(f.type)}`;
    }
  }
  return null;
}

const timeNs = (t) => BigInt(t.sec) * 1000000000n + BigInt(t.nsec);

function checkQuat(q, where, errs) {
  const n = Math.hypot(q.x, q.y, q.z, q.w);
  if (!(Math.abs(n - 1) < QUAT_TOL)) errs.push(`${where}: quaternion norm ${n}`);
}

function checkColor(c, where, errs) {
  for (const k of ["r", "g", "b", "a"]) {
    if (!(c[k] >= 0 && c[k] <= 1)) errs.push(`${where}: colour ${k}=${c[k]}`);
  }
}

function checkScene(msg, logTime, where, errs, frameIds) {
  const ids = new Set();
  for (const d of msg.deletions) {
    if (timeNs(d.timestamp) !== logTime) errs.push(`${where}: deletion timestamp != log time`);
  }
  for (const e of msg.entities) {
    const w = `${where} entity ${JSON.stringify(e.id)}`;
    if (!e.id) errs.push(`${w}: empty id`);
    if (ids.has(e.id)) errs.push(`${w}: duplicate id`);
    ids.add(e.id);
    if (!e.frame_id) errs.push(`${w}: empty frame_id`);
    frameIds.add(e.frame_id);
    if (timeNs(e.timestamp) !== logTime) errs.push(`${w}: timestamp != log time`);
    let n = 0;
    for (const kind of ["arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models"]) {
      for (const p of e[kind]) {
        n += 1;
        checkQuat(p.pose.orientation, `${w} ${kind}`, errs);
        checkColor(p.color, `${w} ${kind}`, errs);
        if (kind === "lines" && p.points.length < 2) errs.push(`${w}: line with < 2 points`);
        if (kind === "triangles") {
          const m = p.indices.length > 0 ? p.indices.length : p.points.length;
          if (m === 0 || m % 3 !== 0) errs.push(`${w}: ${m} triangle vertices`);
          if (p.indices.some((i) => i >= p.points.length)) errs.push(`${w}: index out of range`);
        }
      }
    }
    if (n === 0) errs.push(`${w}: entity without primitives`);
  }
}

function checkTransforms(msg, logTime, where, errs, parents) {
  for (const t of msg.transforms) {
    const w = `${where} ${t.parent_frame_id}->${t.child_frame_id}`;
    if (!t.parent_frame_id || !t.child_frame_id) errs.push(`${w}: empty frame id`);
    if (t.parent_frame_id === t.child_frame_id) errs.push(`${w}: frame is its own parent`);
    if (timeNs(t.timestamp) !== logTime) errs.push(`${w}: timestamp != log time`);
    checkQuat(t.rotation, w, errs);
    const p = parents.get(t.child_frame_id);
    if (p !== undefined && p !== t.parent_frame_id) errs.push(`${w}: second parent ${p}`);
    parents.set(t.child_frame_id, t.parent_frame_id);
  }
}

function treeErrors(parents) {
  const errs = [];
  for (const start of parents.keys()) {
    let f = start;
    const seen = new Set();
    while (parents.has(f)) {
      if (seen.has(f)) {
        errs.push(`frame cycle through ${f}`);
        break;
      }
      seen.add(f);
      f = parents.get(f);
    }
    if (f !== "world") errs.push(`frame ${start} is rooted at ${f}, not world`);
  }
  return errs;
}

async function validate(path) {
  const bytes = new Uint8Array(await readFile(path));
  const readable = {
    size: async () => BigInt(bytes.length),
    read: async (offset, size) => bytes.subarray(Number(offset), Number(offset + size)),
  };
  const reader = await McapIndexedReader.Initialize({
    readable,
    decompressHandlers: { zstd: (buf, size) => decompress(buf, new Uint8Array(Number(size))) },
  });
  const channels = {};
  const validators = new Map();
  const errors = [];
  const parents = new Map();
  const frameIds = new Set();
  for (const [id, ch] of reader.channelsById) {
    const schema = reader.schemasById.get(ch.schemaId);
    const stored = JSON.parse(new TextDecoder().decode(schema.data));
    const info = {
      schema: schema.name,
      message_encoding: ch.messageEncoding,
      schema_encoding: schema.encoding,
      count: 0,
      invalid: 0,
      first_error: null,
      typed_properties: Object.keys(stored.properties ?? {}).length,
      foxglove_parse_error: foxgloveParseError(stored),
    };
    let reference = stored;
    if (schema.name.startsWith("foxglove.")) {
      reference = foxglove[schema.name.slice("foxglove.".length)];
      info.foxglove_schema_known = reference !== undefined;
      info.matches_foxglove = reference !== undefined && sameJson(strip(stored), strip(reference));
    }
    validators.set(id, reference ? ajv.compile(reference) : null);
    channels[ch.topic] = info;
  }
  for await (const m of reader.readMessages()) {
    const ch = reader.channelsById.get(m.channelId);
    const info = channels[ch.topic];
    info.count += 1;
    const where = `${ch.topic} @${m.logTime}`;
    let msg;
    try {
      msg = JSON.parse(new TextDecoder().decode(m.data));
    } catch (e) {
      info.invalid += 1;
      info.first_error ??= `${where}: not JSON (${e.message})`;
      continue;
    }
    const v = validators.get(m.channelId);
    if (v && !v(msg)) {
      info.invalid += 1;
      info.first_error ??= `${where}: ${ajv.errorsText(v.errors)}`;
      continue;
    }
    if (info.schema === "foxglove.SceneUpdate") checkScene(msg, m.logTime, where, errors, frameIds);
    if (info.schema === "foxglove.FrameTransforms") {
      checkTransforms(msg, m.logTime, where, errors, parents);
    }
  }
  errors.push(...treeErrors(parents));
  for (const f of frameIds) {
    if (f !== "world" && !parents.has(f)) errors.push(`entity frame ${f} has no transform`);
  }
  return {
    file: path,
    channels,
    errors: errors.slice(0, 20),
    error_count: errors.length,
    frames: [...parents.keys()].sort(),
  };
}

const reports = [];
for (const path of process.argv.slice(2)) {
  try {
    reports.push(await validate(path));
  } catch (e) {
    reports.push({ file: path, fatal: String(e && e.stack ? e.stack : e) });
  }
}
process.stdout.write(JSON.stringify(reports) + "\n");
