// ONNX Runtime's forward pass, timed as bench/onnx_forward_bench.cc times ours: a fixed random
// batch, two warm-up runs, then the best of `repeats` runs to `output` (a graph output: see
// onnx_add_output.py). Prints one line: "<images per second>".
//
//   node ort_forward.js MODEL.onnx INPUT OUTPUT C H W [batch 16] [threads 2] [repeats 5]
'use strict';
const ort = require('onnxruntime-node');

async function main() {
  const [model, input, output, c, h, w] = process.argv.slice(2, 8);
  const batch = Number(process.argv[8] || 16);
  const threads = Number(process.argv[9] || 2);
  const repeats = Number(process.argv[10] || 5);
  if (!w) throw new Error('usage: node ort_forward.js MODEL INPUT OUTPUT C H W [batch] [threads] [repeats]');
  const session = await ort.InferenceSession.create(model, {
    intraOpNumThreads: threads,
    interOpNumThreads: 1,
    executionMode: 'sequential',
    graphOptimizationLevel: 'all',
  });
  const dims = [batch, Number(c), Number(h), Number(w)];
  const data = new Float32Array(dims.reduce((a, b) => a * b, 1));
  let seed = 1;  // a fixed pseudo-random batch (the values do not change the work)
  for (let i = 0; i < data.length; ++i) {
    seed = (seed * 1103515245 + 12345) % 2147483648;
    data[i] = seed / 2147483648;
  }
  const feeds = { [input]: new ort.Tensor('float32', data, dims) };
  for (let i = 0; i < 2; ++i) await session.run(feeds, [output]);
  let best = Infinity;
  for (let i = 0; i < repeats; ++i) {
    const start = process.hrtime.bigint();
    await session.run(feeds, [output]);
    best = Math.min(best, Number(process.hrtime.bigint() - start) / 1e9);
  }
  console.log((batch / best).toFixed(2));
}

main().catch((e) => {
  console.error('ort_forward.js: ' + e.message);
  process.exit(1);
});
