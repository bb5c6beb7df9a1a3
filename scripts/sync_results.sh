#!/usr/bin/env bash
# Copy the small result files of a running or finished experiment into results/NAME
# (what results/README.md says is committed), so that a later session resumes from them.
# Usage: scripts/sync_results.sh SRC_OUT_DIR results/NAME
set -euo pipefail
src=${1:?experiment --out folder}
dst=$(realpath -m "${2:?results/NAME}")
mkdir -p "$dst"
cd "$src"
# finished runs only (an interrupted one is a hidden .partial folder), and the tables
find . -path '*/.*' -prune -o -type f \( -name '*.json' -o -name '*.csv' -o -name '*.md' \
    -o -name '*.pkl' -o -path './*.png' \) -print | while read -r f; do
  case "$f" in
    ./runs/*/*.png) continue ;;
    ./data/*/kde/*) ;;        # table3 / iterations: the fitted densities, not the recordings
    ./data/*) continue ;;
  esac
  mkdir -p "$dst/$(dirname "$f")"
  cp -p "$f" "$dst/$f"
done
