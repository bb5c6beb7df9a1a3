#!/usr/bin/env bash
# `make bench`: every benchmark in benchmarks/, each printing its ratio against a baseline
# measured in the same run plus the absolute numbers.
set -euo pipefail
for b in benchmarks/bench_*.py; do
  echo "== $b"
  python "$b"
done
