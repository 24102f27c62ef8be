// Writes a Caffe model with random weights for an architecture prototxt, so that networks shipped
// without weights (HybridNet) can run through the CLI and the experiment in benchmarks.
//
//   random_caffemodel DEPLOY.prototxt OUT.caffemodel [--seed 1]

#include <fmt/format.h>

#include <string>

#include "vprfilter/importers/caffe_importer.h"
#include "vprfilter/network/random_weights.h"

int main(int argc, char** argv) {
  if (argc != 3 && !(argc == 5 && std::string(argv[3]) == "--seed")) {
    fmt::print(stderr, "usage: random_caffemodel DEPLOY.prototxt OUT.caffemodel [--seed N]\n");
    return 2;
  }
  try {
    vprfilter::NetworkDef def = vprfilter::ImportCaffePrototxt(argv[1]);
    vprfilter::FillRandomWeights(def, argc == 5 ? std::stoull(argv[4]) : 1);
    vprfilter::WriteCaffeModel(def, argv[2]);
  } catch (const std::exception& e) {
    fmt::print(stderr, "error: {}\n", e.what());
    return 1;
  }
  return 0;
}
