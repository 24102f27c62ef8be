// vprfilter.PlaceDatabase: reference descriptors with names, the describer that made them, exact
// or indexed search, the full distance matrix and evaluation against a ground truth.

#include <pybind11/numpy.h>
#include <pybind11/stl.h>

#include <memory>
#include <optional>

#include "bindings.h"
#include "facade_binding.h"
#include "numpy_convert.h"
#include "options_binding.h"
#include "vprfilter/facade/place_database.h"
#include "vprfilter/matching/distance.h"

namespace vprfilter::python {
namespace {

std::vector<std::string> Names(const py::object& names, int64_t count) {
  if (names.is_none()) return {};
  std::vector<std::string> result = names.cast<std::vector<std::string>>();
  if (static_cast<int64_t>(result.size()) != count) {
    throw py::value_error("names: expected " + std::to_string(count) +
                          " names (one per row), got " + std::to_string(result.size()));
  }
  return result;
}

void AddRows(PlaceDatabase& db, const py::object& descriptors, const py::object& names) {
  const auto rows = RequireFloat32(descriptors, "descriptors", 2, "N x D");
  if (rows.shape(1) != db.dim()) {
    throw py::value_error("descriptors: expected " + std::to_string(db.dim()) +
                          " columns (the database's dim), got shape " + ShapeText(rows));
  }
  const std::vector<std::string> list = Names(names, rows.shape(0));
  py::gil_scoped_release release;
  db.Add(rows.data(), rows.shape(0), list);
}

// Queries as a float32 N x dim array (ValueError naming the database's dim otherwise).
py::array_t<float, py::array::c_style> Queries(const PlaceDatabase& db, const py::object& queries) {
  auto q = RequireFloat32(queries, "queries", 2, "N x D");
  if (q.shape(1) != db.dim()) {
    throw py::value_error("queries: expected " + std::to_string(db.dim()) +
                          " columns (the database's dim), got shape " + ShapeText(q));
  }
  return q;
}

// The full matrix by `distance` ("cosine" | "sad"), or by the kind the database records.
Tensor FullDistances(const PlaceDatabase& db, const py::object& queries,
                     const std::optional<std::string>& distance) {
  const auto q = Queries(db, queries);
  const DistanceKind kind =
      distance ? DistanceKindFromString(*distance) : DistanceFor(db.identity().descriptor);
  py::gil_scoped_release release;
  return db.Distances(q.data(), q.shape(0), kind);
}

}  // namespace

void BindPlaceDatabase(py::module_& m) {
  py::class_<PlaceDatabase, std::shared_ptr<PlaceDatabase>>(
      m, "PlaceDatabase",
      "Reference descriptors with one name each; exact cosine search, or through an "
      "approximate FAISS index (build_index).")
      .def(py::init([](const py::object& descriptors, const py::object& names,
                       const std::shared_ptr<Describer>& describer,
                       const std::optional<int64_t>& dim) {
             std::shared_ptr<PlaceDatabase> db;
             if (describer) {
               // Records the describer, so that the saved file opens alone (Localizer.open).
               db = std::make_shared<PlaceDatabase>(*describer);
             } else if (!descriptors.is_none()) {
               db = std::make_shared<PlaceDatabase>(
                   RequireFloat32(descriptors, "descriptors", 2, "N x D").shape(1));
             } else if (dim) {
               db = std::make_shared<PlaceDatabase>(*dim);
             } else {
               throw py::type_error("PlaceDatabase: give descriptors, dim= or describer=");
             }
             if (!descriptors.is_none()) AddRows(*db, descriptors, names);
             return db;
           }),
           py::arg("descriptors") = py::none(), py::kw_only(), py::arg("names") = py::none(),
           py::arg("describer") = nullptr, py::arg("dim") = py::none(),
           "describer=: the Describer that made the descriptors; the database records it (its "
           "identity and how to open it), so that a Localizer checks it and Localizer.open needs "
           "only the saved file.")
      .def("add", &AddRows, py::arg("descriptors"), py::arg("names") = py::none())
      .def(
          "build_index",
          [](PlaceDatabase& db, const std::string& factory, int64_t train_size, int64_t pca) {
            PlaceIndexOptions options;
            options.factory = factory;
            options.train_size = train_size;
            options.pca_dim = pca;
            py::gil_scoped_release release;
            db.BuildIndex(options);
          },
          py::arg("factory"), py::kw_only(), py::arg("train_size") = PlaceIndexOptions{}.train_size,
          py::arg("pca") = PlaceIndexOptions{}.pca_dim,
          "Builds an approximate FAISS index (factory string, e.g. 'IVF4096,PQ32' or 'HNSW32'; "
          "docs/index.md) over the references; search then uses it and save stores it.")
      .def_property_readonly("index",
                             [](const PlaceDatabase& db) -> py::object {
                               if (db.index() == nullptr) return py::none();
                               return JsonToPython(db.index()->info());
                             })
      .def(
          "search",
          [](const PlaceDatabase& db, const py::object& queries, const py::object& options,
             bool return_quality, const py::kwargs& keywords) -> py::object {
            const auto q = Queries(db, queries);
            const PlaceSearchOptions search =
                OptionsFrom<PlaceSearchOptions>(options, keywords, "PlaceDatabase.search");
            PlaceSearchResult result;
            {
              py::gil_scoped_release release;
              result = db.Search(q.data(), q.shape(0), search);
            }
            const py::ssize_t n = result.num_queries, kk = result.k;
            py::object distances = VectorToNumpy(std::move(result.distances), {n, kk});
            py::object indices = VectorToNumpy(std::move(result.indices), {n, kk});
            if (!return_quality) return py::make_tuple(distances, indices);
            return py::make_tuple(distances, indices,
                                  VectorToNumpy(std::move(result.quality), {n}));
          },
          py::arg("queries"), py::arg("options") = py::none(), py::kw_only(),
          py::arg("return_quality") = false,
          "(distances float32 N x k, indices int64 N x k) of the k nearest references, nearest "
          "first; with return_quality=True also the paper's quality of each best match. "
          "options: a PlaceSearchOptions; its fields are also keywords (k, window, block_size, "
          "distance, nprobe, ef_search, far_lists), over options or the defaults.")
      .def(
          "distances",
          [](const PlaceDatabase& db, const py::object& queries,
             const std::optional<std::string>& distance) {
            return TensorToNumpy(FullDistances(db, queries, distance));
          },
          py::arg("queries"), py::kw_only(), py::arg("distance") = py::none(),
          "The full queries x references float32 distance matrix (exact): what `vprfilter match` "
          "writes as distances.npy, what evaluate takes. distance: 'cosine' or 'sad'; by default "
          "the one for the descriptor kind the database records (cosine for a Describer's and "
          "for bare descriptors: give 'sad' for seqslam-pixels rows).")
      .def(
          "evaluate",
          [](const PlaceDatabase& db, const py::object& queries, const py::object& ground_truth,
             const std::optional<std::string>& distance, const py::kwargs& keywords) {
            return py::module_::import("vprfilter._vprfilter")
                .attr("evaluate")(TensorToNumpy(FullDistances(db, queries, distance)), ground_truth,
                                  **keywords);
          },
          py::arg("queries"), py::arg("ground_truth"), py::kw_only(),
          py::arg("distance") = py::none(),
          "vprfilter.evaluate(db.distances(queries, distance=distance), ground_truth, "
          "**keywords): the queries' descriptors evaluated against this database (references x "
          "queries ground truth).")
      .def(
          "save",
          [](const PlaceDatabase& db, const std::string& path) {
            py::gil_scoped_release release;
            db.Save(path);
          },
          py::arg("path"))
      .def_static(
          "load",
          [](const std::string& path) {
            py::gil_scoped_release release;
            return std::make_shared<PlaceDatabase>(PlaceDatabase::Load(path));
          },
          py::arg("path"))
      .def("__len__", &PlaceDatabase::size)
      .def_property_readonly("size", &PlaceDatabase::size)
      .def_property_readonly("dim", &PlaceDatabase::dim)
      .def_property_readonly("names", &PlaceDatabase::names)
      .def_property_readonly(
          "descriptors",
          [](const std::shared_ptr<PlaceDatabase>& db) {
            // A read-only view of the database's own buffer, keeping the database alive.
            py::array_t<float> view(
                {static_cast<py::ssize_t>(db->size()), static_cast<py::ssize_t>(db->dim())},
                db->descriptors(), py::cast(db));
            py::detail::array_proxy(view.ptr())->flags &=
                ~py::detail::npy_api::NPY_ARRAY_WRITEABLE_;
            return view;
          },
          "size x dim float32, a read-only view of the database's memory (for a loaded "
          "database, of its memory-mapped file)")
      .def_property_readonly("identity",
                             [](const PlaceDatabase& db) {
                               return JsonToPython(DescriptorIdentityToJson(db.identity()));
                             })
      .def_property_readonly(
          "describer",
          [](const PlaceDatabase& db) -> py::object {
            if (db.describer().is_null()) return py::none();
            return JsonToPython(db.describer());
          },
          "How the descriptors' Describer opens again (a dict: model files, preprocessing, "
          "layer, filter), or None when the database was made without one.")
      .def(
          "set_describer",
          [](PlaceDatabase& db, const Describer& describer) { db.SetDescriber(describer); },
          py::arg("describer"),
          "Records the Describer that made these descriptors (its dim, and its identity if the "
          "database has one, must agree).")
      .def_property(
          "metadata", [](const PlaceDatabase& db) { return JsonToPython(db.metadata()); },
          [](PlaceDatabase& db, const py::object& value) {
            db.metadata() = PythonToJson(value, "metadata");
          });
}

}  // namespace vprfilter::python
