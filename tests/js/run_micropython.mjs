// Run a driver script under the real MicroPython interpreter (wasm build) with the given modules
// on its import path.
//
//   node run_micropython.mjs --files DIR_OR_FILE... --script DRIVER.py [--out OUT.bin]
//                            [--heapsize BYTES]
//
// Every --files entry lands in the MicroPython FS root "/" (the interpreter's cwd, which is on
// sys.path as ''), so `import binary_protocol` works.  A directory contributes its .py files
// (recursively, keeping sub-packages).  Text the driver prints goes to our stdout unchanged.
//
// Binary channel: the driver writes raw bytes to the file "/out.bin" in the MicroPython FS; with
// --out we copy that file byte for byte to the host.  A file, not stdout, because the stdout
// hook hands us a text stream that mixes with print() output; a file keeps every byte exact.
//
// Exit status: 0 on success (or SystemExit(0)), the SystemExit code if the driver raised it,
// 1 with the MicroPython traceback on stderr if it raised anything else, 2 if the harness itself
// broke (bad arguments, wasm abort).
import fs from "node:fs";
import path from "node:path";
import { loadMicroPython } from "@micropython/micropython-webassembly-pyscript";

const OUT_FILE = "/out.bin";
const DRIVER_DIR = "/.driver"; // outside the import path root's namespace: can't shadow a module

function usage(msg) {
  process.stderr.write(`run_micropython: ${msg}\n`);
  process.stderr.write(
    "usage: node run_micropython.mjs --files DIR_OR_FILE... --script DRIVER.py [--out OUT.bin]" +
      " [--heapsize BYTES]\n",
  );
  process.exit(2);
}

function parseArgs(argv) {
  const args = { files: [], script: null, out: null, heapsize: 1024 * 1024 };
  for (let i = 0; i < argv.length; i++) {
    const a = argv[i];
    if (a === "--files") {
      while (i + 1 < argv.length && !argv[i + 1].startsWith("--")) args.files.push(argv[++i]);
    } else if (a === "--script" || a === "--out" || a === "--heapsize") {
      if (i + 1 >= argv.length) usage(`${a} needs a value`);
      const v = argv[++i];
      if (a === "--heapsize") args.heapsize = Number.parseInt(v, 10);
      else args[a.slice(2)] = v;
    } else {
      usage(`unknown argument ${a}`);
    }
  }
  if (!args.script) usage("--script is required");
  if (!Number.isInteger(args.heapsize) || args.heapsize <= 0) usage("bad --heapsize");
  return args;
}

// [hostPath, mpPath] pairs for everything that goes into the MicroPython FS.
function collectFiles(entries) {
  const pairs = [];
  const walk = (dir, rel) => {
    for (const ent of fs.readdirSync(dir, { withFileTypes: true })) {
      if (ent.name === "__pycache__" || ent.name.startsWith(".")) continue;
      const host = path.join(dir, ent.name);
      const mp = `${rel}/${ent.name}`;
      if (ent.isDirectory()) walk(host, mp);
      else if (ent.name.endsWith(".py")) pairs.push([host, mp]);
    }
  };
  for (const e of entries) {
    if (!fs.existsSync(e)) usage(`no such file or directory: ${e}`);
    if (fs.statSync(e).isDirectory()) walk(e, "");
    else pairs.push([e, `/${path.basename(e)}`]);
  }
  return pairs;
}

function mkdirs(FS, mpPath) {
  let cur = "";
  for (const part of path.posix.dirname(mpPath).split("/").filter(Boolean)) {
    cur += `/${part}`;
    try {
      FS.mkdir(cur);
    } catch {
      // already there
    }
  }
}

const args = parseArgs(process.argv.slice(2));
const mp = await loadMicroPython({
  heapsize: args.heapsize,
  linebuffer: false, // byte by byte: nothing held back if the driver ends without a newline
  stdout: (bytes) => process.stdout.write(bytes),
  stderr: (bytes) => process.stderr.write(bytes),
});

for (const [host, mpPath] of collectFiles(args.files)) {
  mkdirs(mp.FS, mpPath);
  mp.FS.writeFile(mpPath, fs.readFileSync(host));
}
const driverName = path.basename(args.script);
mp.FS.mkdir(DRIVER_DIR);
mp.FS.writeFile(`${DRIVER_DIR}/${driverName}`, fs.readFileSync(args.script));

// compile() with the real file name so tracebacks point at the driver's own lines; a fresh
// globals dict with __name__ == "__main__" so `if __name__ == "__main__":` drivers run.
const launcher =
  `exec(compile(open(${JSON.stringify(`${DRIVER_DIR}/${driverName}`)}).read(), ` +
  `${JSON.stringify(driverName)}, "exec"), {"__name__": "__main__"})`;

let status = 0;
try {
  mp.runPython(launcher);
} catch (e) {
  if (e.name !== "PythonError") {
    process.stderr.write(`run_micropython: interpreter failure: ${e.stack || e}\n`);
    status = 2;
  } else if (e.type === "SystemExit") {
    // The message is the traceback text; its last line is "SystemExit" or "SystemExit: CODE".
    const m = /SystemExit(?::\s*(.*))?\s*$/.exec(e.message);
    const arg = m && m[1] !== undefined ? m[1].trim() : "";
    if (arg === "" || arg === "0" || arg === "None") status = 0;
    else if (/^-?\d+$/.test(arg)) status = Number(arg) & 0xff || 1;
    else {
      process.stderr.write(`${arg}\n`);
      status = 1;
    }
  } else {
    process.stderr.write(e.message);
    status = 1;
  }
}

if (args.out) {
  // Only copy what the driver really wrote: a missing /out.bin leaves no --out file behind, so
  // the caller can tell "wrote nothing" from "wrote zero bytes".
  let data = null;
  try {
    data = mp.FS.readFile(OUT_FILE);
  } catch {
    data = null;
  }
  if (data !== null) fs.writeFileSync(args.out, data);
}

// exitCode, not process.exit(): lets piped stdout/stderr drain completely first.
process.exitCode = status;
