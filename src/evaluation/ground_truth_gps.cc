// Ground truth from positions within a radius (method.md section 8).

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <numeric>

#include "evaluation/csv_table.h"
#include "vprfilter/core/error.h"
#include "vprfilter/evaluation/ground_truth.h"

namespace vprfilter {
namespace {

constexpr double kEarthRadiusM = 6371000.0;
constexpr double kPi = 3.14159265358979323846;

struct Positions {
  bool geographic = false;   // lat/lon degrees (haversine) rather than easting/northing metres
  std::vector<double> a, b;  // lat, lon or easting, northing
};

Positions ReadPositions(const std::string& path) {
  const internal::CsvTable table = internal::ReadCsvTable(path);
  Positions p;
  int a_col = table.Column("lat"), b_col = table.Column("lon");
  p.geographic = a_col >= 0 && b_col >= 0;
  if (!p.geographic) {
    a_col = table.Column("easting");
    b_col = table.Column("northing");
    if (a_col < 0 || b_col < 0) {
      throw Error("positions " + path +
                  ": expected a header with columns 'lat,lon' (degrees) or 'easting,northing' "
                  "(metres)");
    }
  }
  for (size_t row = 0; row < table.rows.size(); ++row) {
    p.a.push_back(internal::CsvNumber(table, path, row, a_col));
    p.b.push_back(internal::CsvNumber(table, path, row, b_col));
    if (p.geographic && std::fabs(p.a.back()) > 90) {
      throw Error("positions " + path + " line " + std::to_string(table.row_lines[row]) +
                  ": latitude must be within -90..90 degrees");
    }
  }
  return p;
}

double Radians(double degrees) { return degrees * kPi / 180.0; }

double HaversineM(double lat1, double lon1, double lat2, double lon2) {
  const double dlat = Radians(lat2 - lat1), dlon = Radians(lon2 - lon1);
  const double h =
      std::sin(dlat / 2) * std::sin(dlat / 2) +
      std::cos(Radians(lat1)) * std::cos(Radians(lat2)) * std::sin(dlon / 2) * std::sin(dlon / 2);
  return 2 * kEarthRadiusM * std::asin(std::min(1.0, std::sqrt(h)));
}

}  // namespace

GroundTruth GroundTruth::FromGps(const std::string& reference_csv, const std::string& query_csv,
                                 double radius_m) {
  if (!(radius_m >= 0)) {
    throw Error("GroundTruth::FromGps(radius_m) must be >= 0 metres, got " +
                fmt::format("{}", radius_m));
  }
  const Positions refs = ReadPositions(reference_csv);
  const Positions queries = ReadPositions(query_csv);
  if (refs.geographic != queries.geographic) {
    throw Error("positions " + reference_csv + " and " + query_csv +
                " must both be lat,lon or both easting,northing");
  }
  // References sorted by the first coordinate: a reference within the radius differs from the
  // query by at most the radius in easting (or radius / R radians in latitude), so only that band
  // of the sorted list needs the exact distance. Keeps 2000 x 100000 cheap.
  std::vector<int64_t> order(refs.a.size());
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(),
            [&](int64_t x, int64_t y) { return refs.a[x] < refs.a[y]; });
  std::vector<double> sorted_a(order.size());
  for (size_t i = 0; i < order.size(); ++i) sorted_a[i] = refs.a[order[i]];
  const double band = refs.geographic ? radius_m / kEarthRadiusM * 180.0 / kPi * (1 + 1e-9)
                                      : radius_m * (1 + 1e-12);

  std::vector<std::vector<int64_t>> columns(queries.a.size());
#pragma omp parallel for schedule(dynamic, 64)
  for (int64_t q = 0; q < static_cast<int64_t>(queries.a.size()); ++q) {
    const double qa = queries.a[q], qb = queries.b[q];
    auto it = std::lower_bound(sorted_a.begin(), sorted_a.end(), qa - band);
    for (; it != sorted_a.end() && *it <= qa + band; ++it) {
      const int64_t r = order[it - sorted_a.begin()];
      const double d = refs.geographic ? HaversineM(qa, qb, refs.a[r], refs.b[r])
                                       : std::hypot(qa - refs.a[r], qb - refs.b[r]);
      if (d <= radius_m) columns[q].push_back(r);
    }
  }
  return GroundTruth(static_cast<int64_t>(refs.a.size()), columns);
}

}  // namespace vprfilter
