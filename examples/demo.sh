#!/usr/bin/env bash
# The embedded example: the README's `make demo` runs this with OUT=build/demo.
set -euo pipefail
OUT=${1:-build/demo}
BIN=${BIN:-.venv/bin}
mkdir -p "$OUT"
here=$(dirname "$0")
echo "== ingest: ROS1 bag of Kinova JointAngles (degrees) with annotations -> $OUT/traces.parquet"
"$BIN/ferlctl" ingest "$here/teaching_session.bag" --scene "$here/scenes/laptop.yaml" -o "$OUT/traces.parquet"
