// Uses the installed library and its public dependencies (OpenCV core, nlohmann_json) on a tiny
// problem with a known answer: 4 queries, 5 references, query q nearest to reference q except
// query 3 (nearest to reference 0). Exits non-zero when a number is wrong.
#include <cstdio>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "vprfilter/core/error.h"
#include "vprfilter/core/paths.h"
#include "vprfilter/core/tensor.h"
#include "vprfilter/evaluation/ground_truth.h"
#include "vprfilter/evaluation/metrics.h"
#include "vprfilter/evaluation/place_matching.h"

int main() {
  vprfilter::Tensor distances({4, 5}, 0.9f);
  for (int q = 0; q < 3; ++q) distances.data()[q * 5 + q] = 0.1f;
  distances.data()[3 * 5 + 0] = 0.2f;
  const vprfilter::GroundTruth truth = vprfilter::GroundTruth::FromFrameTolerance(5, 4, 0);
  const auto matches = vprfilter::MatchPlaces(distances, 0, 5);
  const nlohmann::json summary = vprfilter::MetricsToJson(vprfilter::Evaluate(matches, truth));
  const double recall1 = summary.at("recall_at_1").get<double>();
  const cv::Mat m = cv::Mat::eye(2, 2, CV_32F);
  bool error_caught = false;
  try {
    vprfilter::GroundTruth::FromFrameTolerance(5, 4, 0).CheckShape(6, 4, "consumer");
  } catch (const vprfilter::Error&) {
    error_caught = true;
  }
  std::printf("vprfilter %s: recall_at_1 %.2f\n", vprfilter::ToolkitVersion(), recall1);
  if (recall1 != 0.75 || m.at<float>(1, 1) != 1.0f || !error_caught) {
    std::printf("unexpected result\n");
    return 1;
  }
  return 0;
}
