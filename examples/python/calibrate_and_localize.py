#!/usr/bin/python3
"""Calibrate a feature-map filter, build a place database with it, localize, and evaluate.

The Python counterpart of examples/cpp/calibrate_and_localize.cc, plus an evaluation:

  1. calibrate a filter on a few query/reference image pairs (vprfilter.calibrate);
  2. describe the reference folder with a Describer that applies the filter, put the descriptors
     into a PlaceDatabase (which records the describer) and save it;
  3. open a Localizer from the saved file alone (Localizer.open) and localize every query frame
     on its own, as a robot would (frames read with cv2.imread and passed as numpy arrays);
  4. describe the whole query folder in one call and evaluate it against the database and the
     frame-aligned ground truth (PlaceDatabase.evaluate), with and without the filter.

Needs Debian's Python (/usr/bin/python3, 3.11) with python3-numpy and python3-opencv, and the
vprfilter package: installed with pip (see README.md, "Python") or, from a build folder,
  PYTHONPATH=build/python /usr/bin/python3 examples/python/calibrate_and_localize.py

The defaults use Gardens Point Walking under $VPRFILTER_SHARED (default ../shared beside the
repository root): reference day_left, query night_right, SqueezeNet v1.0 with fire9/concat as both
the filter layer and the extraction layer. Filtering at the extraction layer itself calibrates in
under a second per set; the paper's early-layer pair (--filter-layer fire3/concat, extraction
layer fire9/concat) takes about 80 s per calibration set on 2 cores.

With the defaults (measured 2026-12-16) the calibration removes 257 of the 512 maps and recall@1
goes from 0.555 without the filter to 0.510 with it (max F1 0.714 -> 0.675): a filter calibrated
on three sets at the extraction layer itself does not help here; the script shows how the pieces
fit together, not a tuned result. About 20 s with OMP_NUM_THREADS=1; a second run takes a few
seconds, as the Describer caches the descriptors of image files ($XDG_CACHE_HOME/vprfilter).

Exits 77 (with a message) when the data or the model is missing, 1 on a library error.
"""

import argparse
import os
import sys
import time
from pathlib import Path

# vprfilter before cv2: it sets the OpenMP wait policy, which cv2 would otherwise fix first
# (README.md, "Python").
import vprfilter

import cv2  # noqa: E402  (after vprfilter, see above)

ROOT = Path(__file__).resolve().parents[2]
SHARED = Path(os.environ.get("VPRFILTER_SHARED", ROOT.parent / "shared"))
GARDENS_POINT = SHARED / "data" / "GardensPointWalking"
SKIP = 77  # "skipped" for ctest (SKIP_RETURN_CODE)



def metric(value):
    """A metric of the summary dict: None when undefined (0/0)."""
    return "n/a" if value is None else "{:.3f}".format(value)


def parse_arguments():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", default=str(ROOT / "models" / "squeezenet_v1.0_caffe.json"),
                        help="model card, .onnx or .prototxt (default: SqueezeNet v1.0)")
    parser.add_argument("--filter-layer", default="fire9/concat",
                        help="layer whose feature maps the filter removes")
    parser.add_argument("--extract-layer", default="fire9/concat",
                        help="layer whose output is the descriptor")
    parser.add_argument("--reference", default=str(GARDENS_POINT / "day_left"),
                        help="reference image folder (the map)")
    parser.add_argument("--query", default=str(GARDENS_POINT / "night_right"),
                        help="query image folder, frame-aligned with the references")
    parser.add_argument("--calib", default="20:80:180",
                        help="calibration query indices S:T:E")
    parser.add_argument("--hard-offset", type=int, default=10,
                        help="frame offset of the hard negative of each calibration set")
    parser.add_argument("--tolerance", type=int, default=3,
                        help="a match within this many frames of the query's index is correct")
    parser.add_argument("--out", default="calibrate_and_localize_out",
                        help="folder for filter.json and references.vpr")
    return parser.parse_args()


def main():
    args = parse_arguments()
    for path in (args.model, args.reference, args.query):
        if not Path(path).exists():
            print("skipped: {} does not exist (set VPRFILTER_SHARED to the shared data folder)"
                  .format(path), file=sys.stderr)
            return SKIP
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    # 1. Calibrate: which maps of the filter layer hurt matching at the extraction layer. The
    #    filter file is written to out/filter.json; the record comes back as a dict.
    start = time.perf_counter()
    record = vprfilter.calibrate(args.model, args.filter_layer, args.extract_layer,
                                 query=args.query, reference=args.reference, calib=args.calib,
                                 hard_offset=args.hard_offset, gt_tolerance=args.tolerance,
                                 out=str(out / "filter.json"))
    print("calibrated: {} of {} maps of {} removed ({:.1f} s)".format(
        len(record["removed_channels"]), record["channels"], args.filter_layer,
        time.perf_counter() - start))

    # 2. A place database of the reference traverse, described with the filter, saved and loaded.
    describer = vprfilter.Describer(args.model, layer=args.extract_layer,
                                    filter=str(out / "filter.json"))
    references = vprfilter.list_images(args.reference)
    reference_descriptors = describer.describe(references)  # float32, N x dim
    database = vprfilter.PlaceDatabase(reference_descriptors, names=references,
                                       describer=describer)
    database.save(str(out / "references.vpr"))
    print("database: {} references x {} dims in {}".format(len(database), database.dim,
                                                           out / "references.vpr"))

    # 3. Localize every query frame, one at a time, as a robot would: the saved file alone opens
    #    the localizer (the database records its describer).
    localizer = vprfilter.Localizer.open(str(out / "references.vpr"), k=3, window=args.tolerance)
    queries = vprfilter.list_images(args.query)
    correct = 0
    for i, path in enumerate(queries):
        frame = cv2.imread(path)  # uint8, H x W x 3, BGR
        result = localizer.localize(frame)
        correct += abs(result["best"] - i) <= args.tolerance
    print("localized {} frames against {} references: {} within {} frames ({:.1f} %)".format(
        len(queries), len(database), correct, args.tolerance, 100.0 * correct / len(queries)))

    # 4. Evaluate: all queries described in one call and compared with the database, against
    #    the ground truth of frame-aligned traverses (reference j matches query i if |i - j| <= T).
    ground_truth = vprfilter.GroundTruth.from_frame_tolerance(len(references), len(queries),
                                                              args.tolerance)
    filtered = database.evaluate(describer.describe(queries), ground_truth, window=args.tolerance)
    print("with filter:    recall@1 {}, max F1 {}".format(metric(filtered["recall_at_1"]),
                                                          metric(filtered["max_f1_paper"])))

    # The same without the filter, for comparison.
    plain = vprfilter.Describer(args.model, layer=args.extract_layer)
    plain_database = vprfilter.PlaceDatabase(plain.describe(references), describer=plain)
    unfiltered = plain_database.evaluate(plain.describe(queries), ground_truth,
                                         window=args.tolerance)
    print("without filter: recall@1 {}, max F1 {}".format(metric(unfiltered["recall_at_1"]),
                                                          metric(unfiltered["max_f1_paper"])))
    print("filter: recall@1 {} -> {}, max F1 {} -> {} (without -> with)".format(
        metric(unfiltered["recall_at_1"]), metric(filtered["recall_at_1"]),
        metric(unfiltered["max_f1_paper"]), metric(filtered["max_f1_paper"])))
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except vprfilter.Error as error:
        print("error: {}".format(error), file=sys.stderr)
        sys.exit(1)
