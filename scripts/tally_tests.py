#!/usr/bin/env python3
"""Counts the test cases in the JUnit XML reports under a directory.

Usage: tally_tests.py REPORT_DIR [BROKEN_SUITE ...]
Prints the failures by name, then one line "N passed, N failed"; exits 1 if any test
failed, errored or a suite is named as broken (it could not run), else 0.
"""

import sys
import xml.etree.ElementTree as ET
from pathlib import Path


def tally(report_dir: Path):
    passed, failed, skipped = 0, [], 0
    for xml in sorted(report_dir.rglob("*.xml")):
        try:
            root = ET.parse(xml).getroot()
        except ET.ParseError as e:
            failed.append(f"{xml.name}: unreadable report ({e})")
            continue
        # rostest writes one report per test node, plus a summary of the launch itself.
        for case in root.iter("testcase"):
            name = f"{case.get('classname', '')}.{case.get('name', '')}".strip(".")
            bad = case.find("failure") is not None or case.find("error") is not None
            if case.get("classname", "").startswith("rostest.runner"):
                # rostest's own record of a test node: its cases are in the node's report;
                # it only counts when the node failed to run or report.
                if bad:
                    failed.append(f"{xml.name}: {name}")
                continue
            if bad:
                failed.append(f"{xml.name}: {name}")
            elif case.find("skipped") is not None:
                skipped += 1
            else:
                passed += 1
    return passed, failed, skipped


def main(argv):
    if len(argv) < 2 or argv[1] in ("-h", "--help"):
        print(__doc__)
        return 0 if len(argv) >= 2 else 2
    passed, failed, skipped = tally(Path(argv[1]))
    broken = argv[2:]
    for f in failed:
        print(f"FAILED {f}")
    for b in broken:
        print(f"BROKEN {b}")
    line = f"{passed} passed, {len(failed) + len(broken)} failed"
    if skipped:
        line += f", {skipped} skipped"
    print(line)
    return 1 if failed or broken else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
