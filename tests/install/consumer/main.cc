// Uses the installed library through its umbrella header and its public dependencies (OpenCV
// core, nlohmann_json) on tiny problems with known answers. Exits non-zero when a number is
// wrong.
#include <cstdio>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "vprfilter/core/paths.h"
#include "vprfilter/vprfilter.h"

int main() {
  // 4 queries, 5 references: query q nearest to reference q except query 3 (nearest to 0).
  vprfilter::Tensor distances({4, 5}, 0.9f);
  for (int q = 0; q < 3; ++q) distances.data()[q * 5 + q] = 0.1f;
  distances.data()[3 * 5 + 0] = 0.2f;
  const vprfilter::GroundTruth truth = vprfilter::GroundTruth::FromFrameTolerance(5, 4, 0);
  const auto matches = vprfilter::MatchPlaces(distances, 0, 5);
  const nlohmann::json summary = vprfilter::MetricsToJson(vprfilter::Evaluate(matches, truth));
  const double recall1 = summary.at("recall_at_1").get<double>();

  // A database of three 2-D descriptors; the query (1, 0.1) is nearest to reference "b" = (1, 0).
  vprfilter::PlaceDatabase database(2);
  const std::vector<float> references = {0, 1, 1, 0, -1, 0};
  database.Add(references.data(), 3, {"a", "b", "c"});
  const std::vector<float> query = {1, 0.1f};
  const vprfilter::PlaceSearchResult found = database.Search(query.data(), 1);

  const cv::Mat m = cv::Mat::eye(2, 2, CV_32F);
  bool error_caught = false;
  try {
    vprfilter::GroundTruth::FromFrameTolerance(5, 4, 0).CheckShape(6, 4, "consumer");
  } catch (const vprfilter::Error&) {
    error_caught = true;
  }
  std::printf("vprfilter %s: recall_at_1 %.2f, nearest %s\n", vprfilter::ToolkitVersion(), recall1,
              database.names().at(found.indices.at(0)).c_str());
  if (recall1 != 0.75 || found.indices.at(0) != 1 || m.at<float>(1, 1) != 1.0f || !error_caught) {
    std::printf("unexpected result\n");
    return 1;
  }
  return 0;
}
