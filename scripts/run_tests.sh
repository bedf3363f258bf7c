#!/usr/bin/env bash
# Runs every test of the workspace (gtest, pytest, rostest) and ends with one line
# "N passed, N failed". Exits non-zero when a test failed or a suite could not run.
# Usage: scripts/run_tests.sh [--fast]   (--fast skips the rostest suites)
set -uo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
fast=0
for arg in "$@"; do
  case "$arg" in
    --fast) fast=1 ;;
    -h|--help) sed -n '2,4p' "$0"; exit 0 ;;
    *) echo "run_tests.sh: unknown argument '$arg'" >&2; exit 2 ;;
  esac
done
# ROS's setup scripts read unset variables, and parse the arguments of whoever sources them.
set +u
set --
# shellcheck disable=SC1091
source scripts/env.sh
set -u
out="$root/build/test_reports"
rm -rf "$out"
mkdir -p "$out"
export ROS_TEST_RESULTS_DIR="$out/rostest"
export ROS_HOME="$out/ros_home"
broken=()

echo "== gtest"
while IFS= read -r -d '' bin; do
  name=$(basename "$bin")
  echo "-- $name"
  timeout 900 "$bin" --gtest_output="xml:$out/gtest-$name.xml" > "$out/gtest-$name.log" 2>&1
  rc=$?
  tail -3 "$out/gtest-$name.log"
  if [[ $rc -ne 0 && $rc -ne 1 ]] || [[ ! -f "$out/gtest-$name.xml" ]]; then broken+=("gtest $name (exit $rc)"); fi
done < <(find devel/lib -maxdepth 2 -type f -name 'test_*' -perm -u+x -print0 | sort -z)

echo "== pytest"
mapfile -t pydirs < <(find src tests -type d -name test -path '*/test' -not -path '*/node_modules/*' | sort)
existing=()
for d in "${pydirs[@]}"; do [[ -d "$d" ]] && ls "$d"/test_*.py >/dev/null 2>&1 && existing+=("$d"); done
if ((${#existing[@]})); then
  timeout 1800 python -m pytest -q -p no:cacheprovider --junitxml="$out/pytest.xml" "${existing[@]}" 2>&1 | tail -15
  rc=${PIPESTATUS[0]}
  if [[ $rc -ne 0 && $rc -ne 1 ]]; then broken+=("pytest (exit $rc)"); fi
fi

if ((!fast)); then
  echo "== rostest"
  for t in tests/rostest/*.test; do
    [[ -f "$t" ]] || continue
    name=$(basename "$t" .test)
    echo "-- $name"
    timeout 900 rostest --results-base-dir "$ROS_TEST_RESULTS_DIR" "$t" > "$out/rostest-$name.log" 2>&1
    rc=$?
    grep -E "^\[ROSTEST\]|SUMMARY|RESULT|Tests run|^ \* " "$out/rostest-$name.log" | tail -6
    if ! ls "$ROS_TEST_RESULTS_DIR"/*/rostest-*"$name"*.xml >/dev/null 2>&1 && [[ $rc -ne 0 ]]; then
      broken+=("rostest $name (exit $rc, log $out/rostest-$name.log)")
    fi
  done
fi

python "$root/scripts/tally_tests.py" "$out" "${broken[@]+"${broken[@]}"}"
