#!/usr/bin/env bash
# `make demo`: the whole pipeline on the embedded synthetic sample, into demo-out/.
set -euo pipefail
OUT=${DEMO_OUT:-demo-out}
mkdir -p "$OUT"
echo "== isgmt demo -> $OUT/"
isgmt-data synth --dataset inD --location heckstrasse --out "$OUT/inD-dataset-v1.1" --recordings 1 --duration 600 --seed 0
isgmt-data inspect "$OUT/inD-dataset-v1.1"
isgmt-data extract --dataset inD --location heckstrasse --root "$OUT/inD-dataset-v1.1" --out "$OUT/betas.parquet"
isgmt-data fit-kde "$OUT/betas.parquet" --out "$OUT/kde.pkl" --plot "$OUT/kde.png"
isgmt-data inspect "$OUT/kde.pkl"
echo "== done: see $OUT/"
