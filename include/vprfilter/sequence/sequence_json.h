#pragma once

// SequenceOptions read from JSON keyed by field name (docs/sequence.md), the experiment config's
// form; SequenceOptionsToJson (seqslam.h) writes the same keys.

#include <string>

#include <nlohmann/json.hpp>

#include "vprfilter/sequence/seqslam.h"

namespace vprfilter {

// The fields present in `object` (the others keep their defaults), then Check(). Error naming
// `where` and the key for an unknown key, a wrong type or a bad value.
SequenceOptions SequenceOptionsFromJson(const nlohmann::json& object, const std::string& where);

}  // namespace vprfilter
