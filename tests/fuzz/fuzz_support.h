#pragma once

// Shared pieces of the fuzz targets (docs/fuzzing.md). Each target defines
// LLVMFuzzerTestOneInput; it is linked with libFuzzer (-DVPRFILTER_FUZZ=ON, clang) or with
// replay_main.cc, which runs it once over every file of a corpus (the regression tests).

#include <cstddef>
#include <cstdint>
#include <string>

#include "vprfilter/core/error.h"
#include "vprfilter/network/network_def.h"

namespace vprfilter::fuzz {

// Writes the input to a file of this process (the readers take paths), named with `suffix`
// (some readers choose the format by the extension), and returns its path.
std::string WriteInput(const uint8_t* data, size_t size, const std::string& suffix);

// Runs `f`. A vprfilter::Error is the answer the library owes a bad file and is swallowed;
// anything else (another exception, a crash, a sanitizer report) escapes and is a finding.
// With VPRFILTER_FUZZ_TRACE=1 in the environment the targets say on stderr how far each input
// got (the error, or the forward pass that ran): for checking that the seeds reach deep.
bool Tracing();
void Trace(const std::string& what);

template <class F>
void ExpectOnlyErrors(F&& f) {
  try {
    f();
  } catch (const Error& e) {
    if (Tracing()) Trace(std::string("error: ") + e.what());
  }
}

// The network the caffemodel target reads weights for (make_seeds writes its seeds): every layer
// kind the Caffe importer takes blobs for.
extern const char* const kCaffemodelPrototxt;

// Takes a parsed network as far as it goes: shape inference, then, on an input shrunk to at most
// 64 x 64 (when the network allows it and stays small), random weights where it has none, the
// engine's plan and a forward pass to its last layer. Errors are vprfilter::Error.
void ExerciseNetwork(NetworkDef def, bool fill_random_weights);

}  // namespace vprfilter::fuzz
