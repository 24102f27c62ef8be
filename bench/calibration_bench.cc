// One calibration set with the fast exact search against the naive OpenCV dnn approach (the tail
// of the network per candidate, 7 images a batch), measured in the same run, and the hot loop's
// GFLOP/s against "peak": bare oneDNN fp32 convolutions with the same shapes and batch. Then the
// gradient-screened search for each M of --screen beside the exact one: seconds, speed-up,
// agreement (iterations removing exactly the exact search's maps, Jaccard index of the
// selections), and, along the exact search's own path, the estimate's rank of its winners
// (the M an iteration would have needed to find them). Then, with --soft-sets n > 0, the soft
// filter's whole calibration (TrainSoftFilter with its default validation grid) on n sets of the
// same size: seconds, seconds per Adam step, the validation's choice.
//
//   calibration_bench [--model hybridnet|squeezenet] [--naive-samples 40] [--cap 0.5]
//                     [--candidates 32] [--screen 8,16,24,32] [--ranks 1] [--exact 1]
//                     [--soft-sets 5]
//
// HybridNet: architecture prototxt with random weights, relu2 -> relu5, 227x227, batch size 4,
// cap 0.5. SqueezeNet: fire3/concat -> fire9/concat. Images: Gardens Point from $VPRFILTER_SHARED.

#include <fmt/format.h>
#include <fmt/ranges.h>
#include <omp.h>
#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <sstream>

#include <dnnl.hpp>
#include <opencv2/dnn.hpp>

#include "bench_support.h"
#include "vprfilter/calibration/filter_search.h"
#include "vprfilter/calibration/soft_filter.h"
#include "vprfilter/core/paths.h"
#include "vprfilter/importers/caffe_importer.h"
#include "vprfilter/network/network.h"
#include "vprfilter/network/random_weights.h"
#include "vprfilter/preprocessing/image_folder.h"
#include "vprfilter/preprocessing/preprocessing.h"

namespace vprfilter {
namespace {

using bench::BareConvolutionSeconds;
using bench::Clock;
using bench::Seconds;
using Conv = bench::ConvShape;

// A Caffe prototxt for the layers after `after` up to `to`, with `after`'s output as input.
std::string TailPrototxt(const std::string& prototxt, const NetworkDef& def,
                         const std::string& after, const Shape& input) {
  std::ifstream in(prototxt);
  std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  // Keep the layer blocks after `after`; Caffe blob names of HybridNet equal the conv names, the
  // in-place ReLUs keep them, so the tail reads blob "conv2" (= relu2's output).
  const size_t start = text.find("name: \"" + def.layers[def.FindLayer(after) + 1].name + "\"");
  const size_t block = text.rfind("layer", start);
  std::string tail = text.substr(block);
  return fmt::format(
      "name: \"tail\"\ninput: \"conv2\"\ninput_dim: {}\ninput_dim: {}\n"
      "input_dim: {}\ninput_dim: {}\n{}",
      input[0], input[1], input[2], input[3], tail);
}

double Jaccard(const std::vector<int64_t>& a, const std::vector<int64_t>& b) {
  std::vector<int64_t> x = a, y = b, both, either;
  std::sort(x.begin(), x.end());
  std::sort(y.begin(), y.end());
  std::set_intersection(x.begin(), x.end(), y.begin(), y.end(), std::back_inserter(both));
  std::set_union(x.begin(), x.end(), y.begin(), y.end(), std::back_inserter(either));
  return either.empty() ? 1.0 : static_cast<double>(both.size()) / either.size();
}

// The screened search beside the exact `exact` (timed `exact_seconds`) for every M.
// FLOPs of the screened search: the exact evaluations of the hot loop (`per_candidate` each) and
// per iteration one forward and one backward-data pass through every convolution from F to E
// (`tail_flops` for the set's images; backward data costs what forward does).
struct ScreenedFlops {
  double per_candidate = 0, tail_flops = 0, peak_gflops = 0;
};

void CompareScreened(Network& network, const FilterSearchOptions& exact_options,
                     const Tensor& images, const CalibrationSet& set, const SetResult& exact,
                     double exact_seconds, const std::vector<int64_t>& screens, bool ranks,
                     const ScreenedFlops& flops) {
  const int64_t channels = network.OutputShape(exact_options.filter_layer)[1];
  FilterSearchOptions options = exact_options;
  options.search = SearchMode::kScreened;
  if (ranks) {
    // Screening every map is the exact search, recording where the estimate ranked its winners.
    options.screen = channels;
    const SetResult path = FilterSearch(network, options).Run(images, set);
    std::vector<int64_t> needed;
    for (const IterationRecord& r : path.curve) {
      needed.push_back(1 + *std::max_element(r.screen_ranks.begin(), r.screen_ranks.end()));
    }
    std::vector<int64_t> sorted = needed;
    std::sort(sorted.begin(), sorted.end());
    fmt::print(
        "exact path: the estimate ranks the exact winners within the top M of the remaining maps "
        "with M = {} (median over iterations), {} (90th percentile), {} (max); per iteration: "
        "{}\n",
        sorted[sorted.size() / 2], sorted[(sorted.size() * 9) / 10], sorted.back(),
        fmt::join(needed, " "));
  }
  fmt::print("{:>8} {:>10} {:>9} {:>9} {:>8} {:>14} {:>8} {:>10} {:>10}\n", "screen M", "s per set",
             "speed-up", "GFLOP/s", "of peak", "same removals", "Jaccard", "best J", "exact J");
  for (int64_t m : screens) {
    options.screen = m;
    FilterSearch search(network, options);
    const auto t = Clock::now();
    const SetResult screened = search.Run(images, set);
    const double seconds = Seconds(t);
    // Iterations whose removed maps equal the exact search's in the same iteration.
    int64_t same = 0;
    const int64_t b = options.batch_size;
    for (size_t k = 0; k < exact.curve.size(); ++k) {
      std::vector<int64_t> x(exact.removal_order.begin() + k * b,
                             exact.removal_order.begin() + (k + 1) * b);
      std::vector<int64_t> y(screened.removal_order.begin() + k * b,
                             screened.removal_order.begin() + (k + 1) * b);
      std::sort(x.begin(), x.end());
      std::sort(y.begin(), y.end());
      same += x == y;
    }
    // J({}), then per iteration the screened candidates and the stored selection.
    double evaluations = 1;
    for (size_t k = 0; k < exact.curve.size(); ++k) {
      evaluations += std::min<double>(m, channels - static_cast<double>(k * b)) + 1;
    }
    const double gflops = (evaluations * flops.per_candidate +
                           static_cast<double>(exact.curve.size()) * 2 * flops.tail_flops) /
                          seconds / 1e9;
    fmt::print(
        "{:>8} {:>10.2f} {:>8.1f}x {:>9.1f} {:>7.0f}% {:>8}/{:<5} {:>8.3f} {:>10.4f} {:>10.4f}\n",
        m, seconds, exact_seconds / seconds, gflops, 100 * gflops / flops.peak_gflops, same,
        exact.curve.size(), Jaccard(screened.selected_channels, exact.selected_channels),
        screened.curve[screened.best_iteration].objective,
        exact.curve[exact.best_iteration].objective);
  }
}

// The soft filter's calibration on `sets` sets of 7 Gardens Point images (night_right queries
// spread over the traverse, day_left references, the same five negatives' offsets).
void RunSoft(Network& network, const FilterSearchOptions& search, const PreprocessOptions& p,
             const std::vector<std::string>& night, const std::vector<std::string>& day,
             int64_t sets) {
  std::vector<Tensor> images;
  const int64_t n = static_cast<int64_t>(day.size());
  for (int64_t i = 0; i < sets; ++i) {
    const int64_t q = (20 + i * 40) % n;
    std::vector<std::string> paths{night[q], day[q]};
    for (int64_t offset : {50, 110, 140, 70, 99}) paths.push_back(day[(q + offset) % n]);
    images.push_back(LoadBatch(paths, p));
  }
  const SoftFilterOptions options;
  int64_t steps = 0;
  SoftFilterHooks hooks;
  hooks.progress = [&](const SoftFilterProgress& progress) { steps = progress.done; };
  const auto t = Clock::now();
  const SoftFilterResult result = TrainSoftFilter(network, search, options, images, hooks);
  const double seconds = Seconds(t);
  // One step's work on all sets (objective and gradient), timed alone: sets one a pass, and
  // all stacked in one pass.
  std::vector<size_t> all(images.size());
  for (size_t i = 0; i < all.size(); ++i) all[i] = i;
  double step_seconds = 0;
  for (int64_t per_pass : {int64_t{1}, static_cast<int64_t>(images.size())}) {
    SoftFilterObjective objective(network, search, images, per_pass);
    std::vector<double> theta(objective.channels(), 3.0), gradient;
    objective.Evaluate(theta, all, &gradient);  // warm-up (plans)
    const auto ts = Clock::now();
    for (int r = 0; r < 3; ++r) objective.Evaluate(theta, all, &gradient);
    step_seconds = Seconds(ts) / 3;
    fmt::print("soft filter step on {} sets, {} a pass: {:.3f} s\n", images.size(), per_pass,
               step_seconds);
  }
  fmt::print(
      "soft filter, {} sets of 7 images ({} folds, {} step sizes x {} penalties, {} steps "
      "each, {} steps in all): {:.1f} s ({:.1f} validation, {:.1f} training), {:.3f} s per "
      "step on all sets; chose step size {}, penalty {}, {} steps (held-out gain {:.4f}); "
      "soft-hard "
      "removes {} maps\n",
      sets, result.folds, options.step_sizes.size(), options.penalties.size(), options.max_steps,
      steps, seconds, result.validation_seconds, result.training_seconds, step_seconds,
      result.step_size, result.penalty, result.steps, result.held_out_gain,
      result.hard_removed_channels.size());
}

void Run(const std::string& which, int naive_samples, double cap, int64_t per_pass,
         const std::vector<int64_t>& screens, bool ranks, bool exact_search, int64_t soft_sets) {
  const auto shared = SharedDataDir();
  const auto models = shared / "models";
  const auto gp = shared / "data/GardensPointWalking";
  const bool hybrid = which == "hybridnet";
  const std::string prototxt =
      hybrid ? (models / "hybridnet_architecture/HybridNet_deploy.prototxt").string()
             : (models / "squeezenet_v1.0/SqueezeNet_deploy.prototxt").string();
  const std::string filter = hybrid ? "relu2" : "fire3/concat";
  const std::string extract = hybrid ? "relu5" : "fire9/concat";
  NetworkDef def;
  std::string weights;
  if (hybrid) {
    def = ImportCaffePrototxt(prototxt);
    FillRandomWeights(def, 1);
    weights =
        (std::filesystem::temp_directory_path() / "vprfilter_calib_bench.caffemodel").string();
    WriteCaffeModel(def, weights);
  } else {
    weights = (models / "squeezenet_v1.0/squeezenet_v1.0_dc.caffemodel").string();
    def = ImportCaffe(prototxt, weights);
  }
  def.input_shape[0] = 7;
  Network network(def);
  PreprocessOptions p;
  p.width = p.height = 227;
  p.mean = hybrid ? std::vector<float>{121.5f, 122.4f, 121.3f} : std::vector<float>{104, 117, 123};
  const auto night = ListImages((gp / "night_right").string());
  const auto day = ListImages((gp / "day_left").string());
  const Tensor images =
      LoadBatch({night[100], day[100], day[150], day[10], day[40], day[170], day[199]}, p);
  const CalibrationSet set{100, 100, {150, 10, 40, 170, 199}};

  FilterSearchOptions options{filter, extract, 4, cap, ScoreMode::kTrue, per_pass};
  if (!exact_search) {
    if (soft_sets > 0) RunSoft(network, options, p, night, day, soft_sets);
    return;
  }
  FilterSearch search(network, options);
  const int64_t channels = search.channels(), iterations = search.iterations();
  int64_t evaluations = 1;  // J({})
  for (int64_t k = 0; k < iterations; ++k) evaluations += channels - 4 * k + 1;
  fmt::print(
      "\n== {} {} -> {}: C = {}, {} iterations, {} candidate evaluations of 7 images, "
      "strategy {}, {} candidates per pass ==\n",
      hybrid ? "HybridNet (random weights)" : "SqueezeNet v1.0", filter, extract, channels,
      iterations, evaluations, SearchStrategyName(search.strategy()), per_pass);

  const auto cpu_seconds = [] {
    rusage u{};
    getrusage(RUSAGE_SELF, &u);
    return u.ru_utime.tv_sec + u.ru_stime.tv_sec + 1e-6 * (u.ru_utime.tv_usec + u.ru_stime.tv_usec);
  };
  const double cpu_before = cpu_seconds();
  const auto t = Clock::now();
  const SetResult result = search.Run(images, set);
  const double fast = Seconds(t);
  // Marks the end of the search in the output, for bench/calibration_profile.py, which reads
  // oneDNN's verbose lines (ONEDNN_VERBOSE=1) printed before it; the CPU seconds of all threads
  // against wall x threads show how long the cores sat idle.
  fmt::print("-- end of the search ({:.3f} s, {:.3f} CPU s on {} threads)\n", fast,
             cpu_seconds() - cpu_before, omp_get_max_threads());
  std::fflush(stdout);

  // FLOPs of the hot loop: per candidate and image the convolutions after C1 up to E, plus the
  // correction of C1 from the changed channels (window x all outputs, as computed).
  const std::vector<Conv> convs = bench::Convolutions(def, filter, extract);
  double rest_flops = 0;
  for (size_t i = 1; i < convs.size(); ++i) rest_flops += convs[i].Flops();
  const Conv& c1 = convs.front();
  const double window = hybrid ? 5 : 1;
  const double delta_flops = c1.Flops() / (c1.in[1] / c1.p.groups) * window * c1.p.groups;
  const double per_candidate = 7 * (rest_flops + delta_flops);
  const double total_flops = per_candidate * evaluations;
  const double gflops = total_flops / fast / 1e9;

  // Peak: the same convolutions, bare, at the batch the hot loop runs them.
  double peak_flops = 0, peak_seconds = 0;
  for (size_t i = 1; i < convs.size(); ++i) {
    peak_flops += convs[i].Flops() * 7 * per_pass;
    peak_seconds += BareConvolutionSeconds(convs[i], 7 * per_pass, 3);
  }
  const double peak = peak_flops / peak_seconds / 1e9;

  // Naive OpenCV dnn: the tail from F for each candidate (sampled, extrapolated).
  double naive_per_candidate = 0;
  if (hybrid) {
    const Tensor relu2 = network.Forward(images, {filter})[0];
    const std::string tail_path =
        (std::filesystem::temp_directory_path() / "vprfilter_calib_tail.prototxt").string();
    std::ofstream(tail_path) << TailPrototxt(prototxt, def, filter, relu2.shape());
    cv::dnn::Net net = cv::dnn::readNetFromCaffe(tail_path, weights);
    net.setPreferableBackend(cv::dnn::DNN_BACKEND_OPENCV);
    std::vector<int> dims(relu2.shape().begin(), relu2.shape().end());
    cv::Mat blob(4, dims.data(), CV_32F);
    const int64_t plane = relu2.size() / (7 * channels);
    auto candidate = [&](int64_t j) {
      std::copy(relu2.data(), relu2.data() + relu2.size(), blob.ptr<float>());
      for (int64_t i = 0; i < 7; ++i) {
        std::fill_n(blob.ptr<float>() + (i * channels + j) * plane, plane, 0.0f);
      }
      net.setInput(blob);
      net.forward(extract == "relu5" ? "conv5" : extract);
    };
    candidate(0);  // warm-up
    const auto tn = Clock::now();
    for (int s = 0; s < naive_samples; ++s) candidate(s % channels);
    naive_per_candidate = Seconds(tn) / naive_samples;
    std::filesystem::remove(tail_path);
    std::filesystem::remove(weights);
  }

  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  fmt::print(
      "fast exact search: {:.1f} s per set ({:.2f} ms per candidate), {:.2f} TFLOP, "
      "{:.1f} GFLOP/s\n",
      fast, 1e3 * fast / evaluations, total_flops / 1e12, gflops);
  fmt::print(
      "peak (bare oneDNN convs after C1, batch {}): {:.1f} GFLOP/s; hot loop at {:.0f} % "
      "of peak\n",
      7 * per_pass, peak, 100 * gflops / peak);
  if (naive_per_candidate > 0) {
    fmt::print(
        "naive OpenCV dnn tail per candidate: {:.1f} ms ({} samples) -> {:.0f} s per set; "
        "speed-up {:.1f}x\n",
        1e3 * naive_per_candidate, naive_samples, naive_per_candidate * evaluations,
        naive_per_candidate * evaluations / fast);
  }
  fmt::print("selected {} maps (best iteration {}), J {:.4f} -> {:.4f}; peak memory {:.2f} GiB\n",
             result.selected_channels.size(), result.best_iteration, result.objective_unfiltered,
             result.curve[result.best_iteration].objective, usage.ru_maxrss / (1024.0 * 1024.0));
  if (!screens.empty() || ranks) {
    double tail_flops = 0;
    for (const Conv& conv : convs) tail_flops += 7 * conv.Flops();
    CompareScreened(network, options, images, set, result, fast, screens, ranks,
                    {per_candidate, tail_flops, peak});
  }
  if (soft_sets > 0) RunSoft(network, options, p, night, day, soft_sets);
}

}  // namespace
}  // namespace vprfilter

int main(int argc, char** argv) {
  std::string model = "hybridnet";
  int samples = 40;
  double cap = 0.5;
  int64_t per_pass = 32;
  std::vector<int64_t> screens = {8, 16, 24, 32};
  bool ranks = true, exact = true;
  int64_t soft_sets = 0;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string flag = argv[i], value = argv[i + 1];
    if (flag == "--model")
      model = value;
    else if (flag == "--naive-samples")
      samples = std::stoi(value);
    else if (flag == "--cap")
      cap = std::stod(value);
    else if (flag == "--candidates")
      per_pass = std::stoll(value);
    else if (flag == "--screen") {
      screens.clear();
      std::stringstream list(value);
      for (std::string m; std::getline(list, m, ',');) {
        if (!m.empty() && m != "0") screens.push_back(std::stoll(m));
      }
    } else if (flag == "--ranks")
      ranks = value != "0";
    else if (flag == "--exact")
      exact = value != "0";
    else if (flag == "--soft-sets")
      soft_sets = std::stoll(value);
    else {
      fmt::print(stderr, "unknown flag {}\n", flag);
      return 2;
    }
  }
  try {
    vprfilter::Run(model, samples, cap, per_pass, screens, ranks, exact, soft_sets);
  } catch (const std::exception& e) {
    fmt::print(stderr, "error: {}\n", e.what());
    return 1;
  }
  return 0;
}
