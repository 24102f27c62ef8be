#pragma once

// SequenceOptions read from JSON keyed by field name (docs/sequence.md): the experiment config's
// form and Python's sequence dicts. The keys are the field names; SequenceOptionsToJson
// (seqslam.h) writes the record summary.json keeps, with ds_used and without num_threads, so its
// output is a record, not an input for this reader.

#include <string>

#include <nlohmann/json.hpp>

#include "vprfilter/sequence/seqslam.h"

namespace vprfilter {

// `base` with the fields present in `object` (keyed by field name, num_threads included), then
// Check(). The one reader of sequence options as keys: the experiment config and Python's dicts.
// Error naming `where` and the key for an unknown key, a wrong type or a bad value.
SequenceOptions SequenceOptionsFromJson(const nlohmann::json& object, const std::string& where,
                                        SequenceOptions base = {});

}  // namespace vprfilter
