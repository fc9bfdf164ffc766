#!/usr/bin/python3
"""Summarise catkin's JUnit test results; exit 1 on any failure or no tests."""
import glob
import os
import sys
import xml.etree.ElementTree as ET


def main(results_dir):
    files = sorted(glob.glob(os.path.join(results_dir, "**", "*.xml"), recursive=True))
    passed = failed = skipped = 0
    failures = []
    for path in files:
        try:
            root = ET.parse(path).getroot()
        except ET.ParseError as e:
            failed += 1
            failures.append(f"{os.path.basename(path)}: unreadable result ({e})")
            continue
        for case in root.iter("testcase"):
            name = f"{case.get('classname', '')}.{case.get('name', '')}"
            if case.find("failure") is not None or case.find("error") is not None:
                failed += 1
                node = case.find("failure") if case.find("failure") is not None else case.find("error")
                msg = (node.get("message") or node.text or "").strip().splitlines()
                failures.append(f"{name}: {' | '.join(msg[:3]) if msg else 'failed'}")
            elif case.find("skipped") is not None or case.get("status") == "notrun":
                skipped += 1
            else:
                passed += 1
    print(f"\ntest result files: {len(files)} in {results_dir}")
    for f in failures:
        print(f"FAILED {f}")
    print(f"tests: {passed} passed, {failed} failed, {skipped} skipped")
    if not files or passed + failed == 0:
        print("no test results found: the test binaries did not run")
        return 1
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1] if len(sys.argv) > 1 else "."))
