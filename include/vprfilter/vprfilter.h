#pragma once

// vprfilter: visual place recognition with CNN feature-map filtering ("Filter Early, Match
// Late", Hausler, Jacobson, Milford, IROS 2019). The public facade:
//   Describer      images -> descriptors (model, extraction layer, optional filter)
//   PlaceDatabase  reference descriptors with names; exact search; save/load
//   Localizer      Describer + PlaceDatabase: online localisation of single frames
//   RunMatchPipeline, CalibrateFilter, Evaluate: the batch jobs of the CLI
//   EvaluateFiles, EvaluateDistanceMatrix: the evaluation of a distance matrix (`evaluate`)
//   LocalizeImages: a Localizer over a list of images (`localize --images`)
//   MatchSequences, SequenceMatcher: sequence matching (SeqSLAM) on any distance matrix
// The method is in docs/method.md, the file formats in docs/formats.md.

#include "vprfilter/calibration/calibrated_filter.h"
#include "vprfilter/calibration/calibration_run.h"
#include "vprfilter/calibration/calibration_set.h"
#include "vprfilter/core/error.h"
#include "vprfilter/core/index_range.h"
#include "vprfilter/evaluation/evaluation_outputs.h"
#include "vprfilter/evaluation/ground_truth.h"
#include "vprfilter/evaluation/ground_truth_source.h"
#include "vprfilter/evaluation/metrics.h"
#include "vprfilter/evaluation/paired_comparison.h"
#include "vprfilter/facade/calibrate.h"
#include "vprfilter/facade/describer.h"
#include "vprfilter/facade/evaluate_distances.h"
#include "vprfilter/facade/localize_images.h"
#include "vprfilter/facade/localizer.h"
#include "vprfilter/facade/match_pipeline.h"
#include "vprfilter/facade/place_database.h"
#include "vprfilter/facade/store_database.h"
#include "vprfilter/filtering/feature_map_filter.h"
#include "vprfilter/parallel/communicator.h"
#include "vprfilter/parallel/distribute.h"
#include "vprfilter/sequence/seqslam.h"
#include "vprfilter/sequence/sequence_matcher.h"
