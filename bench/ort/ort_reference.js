// ONNX Runtime's (CPU) outputs for a float32 .npy input, written as .npy files: the reference
// that vprfilter's ONNX tests compare against (issue 22).
//
//   node ort_reference.js MODEL.onnx INPUT.npy OUT_DIR [names...]
//
// INPUT.npy: float32, C order, N x 3 x H x W (the model's single input). Each name is a graph
// output or any tensor a node produces (e.g. the intermediates export_onnx.py lists in the model's
// "vprfilter" metadata); without names, every graph output. Tensors that are not graph outputs
// are exposed first by onnx_add_output.py --keep (beside this file; $PYTHON, default
// /usr/bin/python3 with python3-onnx) into a temporary copy of the model. Each tensor goes to
// OUT_DIR/<name with characters other than [A-Za-z0-9._-] replaced by _>.npy, float32, C order.
// $ORT_THREADS (default 1: a reference need not be fast, and the results do not depend on it)
// and $ORT_OPT_LEVEL (disabled|basic|extended|all, default all) configure the session.
'use strict';
const fs = require('fs');
const os = require('os');
const path = require('path');
const { spawnSync } = require('child_process');
const ort = require('onnxruntime-node');

function readNpy(file) {
  const buf = fs.readFileSync(file);
  if (buf.toString('latin1', 0, 6) !== '\x93NUMPY') throw new Error(`${file}: not a .npy file`);
  const major = buf[6];
  const headerLen = major === 1 ? buf.readUInt16LE(8) : buf.readUInt32LE(8);
  const start = major === 1 ? 10 : 12;
  const header = buf.toString('latin1', start, start + headerLen);
  const descr = /'descr':\s*'([^']*)'/.exec(header);
  const fortran = /'fortran_order':\s*(True|False)/.exec(header);
  const shape = /'shape':\s*\(([^)]*)\)/.exec(header);
  if (!descr || !fortran || !shape) throw new Error(`${file}: unreadable header ${header}`);
  if (descr[1] !== '<f4') throw new Error(`${file}: dtype ${descr[1]}, want float32 (<f4)`);
  if (fortran[1] === 'True') throw new Error(`${file}: Fortran order, want C order`);
  const dims = shape[1].split(',').map((s) => s.trim()).filter((s) => s).map(Number);
  const count = dims.reduce((a, b) => a * b, 1);
  const offset = start + headerLen;
  if (buf.length < offset + 4 * count) throw new Error(`${file}: truncated`);
  // A copy: the data's byte offset need not be a multiple of 4.
  const data = new Float32Array(buf.buffer.slice(buf.byteOffset + offset,
                                                 buf.byteOffset + offset + 4 * count));
  return { dims, data };
}

function writeNpy(file, dims, data) {
  const shape = dims.length === 1 ? `(${dims[0]},)` : `(${dims.join(', ')})`;
  let header = `{'descr': '<f4', 'fortran_order': False, 'shape': ${shape}, }`;
  // Version 1.0: magic, version, uint16 length; the data starts at a multiple of 64.
  header += ' '.repeat(63 - ((10 + header.length) % 64)) + '\n';
  const head = Buffer.alloc(10);
  head.write('\x93NUMPY', 0, 'latin1');
  head[6] = 1;
  head[7] = 0;
  head.writeUInt16LE(header.length, 8);
  const values = data instanceof Float32Array ? data : Float32Array.from(data, Number);
  fs.writeFileSync(file, Buffer.concat([head, Buffer.from(header, 'latin1'),
    Buffer.from(values.buffer, values.byteOffset, values.byteLength)]));
}

const sanitise = (name) => name.replace(/[^A-Za-z0-9._-]/g, '_');

function session(model) {
  return ort.InferenceSession.create(model, {
    intraOpNumThreads: Number(process.env.ORT_THREADS || 1),
    interOpNumThreads: 1,
    executionMode: 'sequential',
    graphOptimizationLevel: process.env.ORT_OPT_LEVEL || 'all',
  });
}

async function main() {
  const [model, input, outDir, ...requested] = process.argv.slice(2);
  if (!outDir) {
    throw new Error('usage: node ort_reference.js MODEL.onnx INPUT.npy OUT_DIR [names...]');
  }
  let sess = await session(model);
  if (sess.inputNames.length !== 1) {
    throw new Error(`${model}: ${sess.inputNames.length} inputs, want 1`);
  }
  const names = requested.length ? requested : sess.outputNames;
  const missing = names.filter((n) => !sess.outputNames.includes(n));
  let tmp = null;
  try {
    if (missing.length) {
      tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'ort_reference-'));
      const exposed = path.join(tmp, 'exposed.onnx');
      const python = process.env.PYTHON || '/usr/bin/python3';
      const r = spawnSync(python, [path.join(__dirname, 'onnx_add_output.py'), '--keep', model,
        ...missing, exposed], { stdio: ['ignore', 'inherit', 'inherit'] });
      if (r.status !== 0) throw new Error(`onnx_add_output.py failed (${r.error || r.status})`);
      sess = await session(exposed);
    }
    const { dims, data } = readNpy(input);
    const feeds = { [sess.inputNames[0]]: new ort.Tensor('float32', data, dims) };
    const results = await sess.run(feeds, names);
    fs.mkdirSync(outDir, { recursive: true });
    for (const name of names) {
      const t = results[name];
      const file = path.join(outDir, sanitise(name) + '.npy');
      writeNpy(file, t.dims, t.data);
      console.log(`${name} ${t.type} [${t.dims.join(', ')}] -> ${file}`);
    }
  } finally {
    if (tmp) fs.rmSync(tmp, { recursive: true, force: true });
  }
}

main().catch((e) => {
  console.error('ort_reference.js: ' + e.message);
  process.exit(1);
});
