#!/usr/bin/env bash
# The embedded example (`make demo`): the whole pipeline on data the project makes itself.
#   1. ingest a Kinova-driver ROS1 bag shipped in examples/ (JointAngles in degrees, annotations)
#   2. a simulated person teaches the "table" feature (the shared data has none): an MCAP recording
#   3. ingest -> states -> learn-feature (3 seeds, automatic subspace) -> testset -> evaluate
set -euo pipefail
OUT=${1:-build/demo}
BIN=${BIN:-.venv/bin}
here=$(dirname "$0")
mkdir -p "$OUT"
run() { echo; echo "\$ ferlctl $*"; "$BIN/ferlctl" "$@"; }

run ingest "$here/teaching_session.bag" --scene "$here/scenes/laptop.yaml" -o "$OUT/kinova_traces.parquet"
run simulate traces --gt table --scene "$here/scenes/laptop.yaml" -n 10 --seed 0 -o "$OUT/table_session.mcap"
run ingest "$OUT/table_session.mcap" -o "$OUT/table_traces.parquet"
run states "$OUT/table_traces.parquet" -o "$OUT/table_states.parquet"
run learn-feature "$OUT/table_states.parquet" --seeds 0-2 -o "$OUT/table_feature"
run show "$OUT/table_feature/seed-0"
run testset --scene "$here/scenes/laptop.yaml" --above-table -n 10000 -o "$OUT/testset.parquet"
run evaluate "$OUT"/table_feature/seed-* --gt table --testset "$OUT/testset.parquet" -o "$OUT/report"
echo
echo "open $OUT/report/report.html"
