#pragma once

// SequenceOptions as JSON, keyed by field name (docs/sequence.md): the record of how sequence
// results were made (summary.json's protocol, experiment rows) and the experiment config's form.

#include <string>

#include <nlohmann/json.hpp>

#include "vprfilter/sequence/seqslam.h"

namespace vprfilter {

// Every field (placement by name, num_threads left out) plus "ds_used", the even ds searched.
nlohmann::json SequenceOptionsToJson(const SequenceOptions& options);

// The fields present in `object` (the others keep their defaults), then Check(). Error naming
// `where` and the key for an unknown key, a wrong type or a bad value.
SequenceOptions SequenceOptionsFromJson(const nlohmann::json& object, const std::string& where);

}  // namespace vprfilter
