#!/usr/bin/python3
"""ctest `python_example`: runs calibrate_and_localize.py with its defaults and checks its output.

  check_calibrate_and_localize.py PARENT_DIR

The example writes into a temporary folder under PARENT_DIR (removed afterwards). Exits 77 when
the example does (shared data absent), 1 when a check fails. Checks: exit status 0, every expected
line, the files written, the filter file's channel count against the printed one, recall@1 of
Gardens Point night_right vs day_left at tolerance 3 (measured 0.51 with the filter, 0.555 without,
SqueezeNet fire9/concat) above 0.3, and the frame-by-frame localization agreeing with the
evaluation's recall@1 (both rank references by cosine distance).
"""

import json
import re
import subprocess
import sys
import tempfile
from pathlib import Path

EXAMPLE = Path(__file__).resolve().parent / "calibrate_and_localize.py"
MIN_RECALL_AT_1 = 0.3


def fail(message, output):
    print(output)
    print("FAILED: " + message, file=sys.stderr)
    sys.exit(1)


def main():
    parent = Path(sys.argv[1] if len(sys.argv) > 1 else ".")
    parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="python_example.", dir=parent) as out:
        done = subprocess.run([sys.executable, str(EXAMPLE), "--out", out],
                              capture_output=True, text=True)
        output = done.stdout + done.stderr
        if done.returncode == 77:
            print(output)
            return 77
        if done.returncode != 0:
            fail("the example exited with {}".format(done.returncode), output)

        def line(pattern):
            match = re.search(pattern, done.stdout, re.MULTILINE)
            if not match:
                fail("no line matching {!r}".format(pattern), output)
            return match

        calibrated = line(r"^calibrated: (\d+) of (\d+) maps of fire9/concat removed")
        line(r"^database: 200 references x 2560 dims in ")
        localized = line(r"^localized 200 frames against 200 references: (\d+) within 3 frames")
        number = r"(\d\.\d{3})"
        with_filter = line(r"^with filter: +recall@1 " + number + ", max F1 " + number + "$")
        without = line(r"^without filter: +recall@1 " + number + ", max F1 " + number + "$")
        line(r"^filter: recall@1 {0} -> {1}, max F1 {2} -> {3} \(without -> with\)$".format(
            *(re.escape(m) for m in (without.group(1), with_filter.group(1), without.group(2),
                                     with_filter.group(2)))))

        record = json.loads((Path(out) / "filter.json").read_text())
        removed = len(record["removed_channels"])
        if removed != int(calibrated.group(1)) or int(calibrated.group(2)) != 512:
            fail("filter.json removes {} channels, the example printed {} of {}".format(
                removed, calibrated.group(1), calibrated.group(2)), output)
        if not 0 < removed < 512:
            fail("the filter removes {} of 512 maps".format(removed), output)
        if not (Path(out) / "references.vpr").is_file():
            fail("references.vpr was not written", output)
        for name, match in (("with", with_filter), ("without", without)):
            if float(match.group(1)) < MIN_RECALL_AT_1:
                fail("recall@1 {} the filter is {} < {}".format(name, match.group(1),
                                                                 MIN_RECALL_AT_1), output)
        # Localizer (library search) and the numpy distance matrix may break near-ties apart.
        if abs(int(localized.group(1)) / 200 - float(with_filter.group(1))) > 0.02:
            fail("localization ({} of 200 correct) disagrees with recall@1 {}".format(
                localized.group(1), with_filter.group(1)), output)
    print(output)
    return 0


if __name__ == "__main__":
    sys.exit(main())
