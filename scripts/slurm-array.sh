#!/usr/bin/env bash
# Write (and with --submit, submit) a Slurm job array over a batch's per-run targets.
#
#   scripts/slurm-array.sh [-f MAKEFILE] [-o DIR] [--final GOAL] [--submit] [--sbatch "ARGS"] [VAR=value ...]
#
# MAKEFILE defaults to experiments/paper.mk, DIR to runs/slurm, GOAL to paper-features; VAR=value
# are make variables (RUNS=, SEEDS=, CONFIG=, ...) given to every make (GRAIN=seed unless given:
# one seed per array task). It writes into DIR:
#   targets.txt     `make list-targets`: one per-run target (learn-feature run) per line
#   prepare.sbatch  make prepare      (ingest, states, test sets, subspace selection: shared inputs)
#   array.sbatch    --array=0-(n-1): task i runs `make <line i+1 of targets.txt>`
#   final.sbatch    make GOAL         (reports and index, from the finished runs)
# --submit chains them with afterok dependencies and writes the job ids to DIR/jobs.txt.
set -euo pipefail
MK=experiments/paper.mk OUT=runs/slurm FINAL=paper-features SUBMIT= SBATCH_ARGS= VARS=()
while [ $# -gt 0 ]; do
  case "$1" in
    -f) MK=$2; shift 2;;
    -o) OUT=$2; shift 2;;
    --final) FINAL=$2; shift 2;;
    --submit) SUBMIT=1; shift;;
    --sbatch) SBATCH_ARGS=$2; shift 2;;
    -h|--help) sed -n '2,14p' "$0"; exit 0;;
    *=*) VARS+=("$1"); shift;;
    *) echo "slurm-array: unexpected argument $1" >&2; exit 2;;
  esac
done
# an array task has one CPU: one seed per task unless GRAIN= is given
case " ${VARS[*]:-} " in *" GRAIN="*) ;; *) VARS=(GRAIN=seed "${VARS[@]}");; esac
unset MAKEFLAGS MFLAGS MAKELEVEL
MAKE_BIN=${MAKE:-make}
mkdir -p "$OUT/logs"
OUT=$(cd "$OUT" && pwd)
"$MAKE_BIN" -s --no-print-directory -f "$MK" "${VARS[@]}" list-targets > "$OUT/targets.txt"
n=$(wc -l < "$OUT/targets.txt")
[ "$n" -gt 0 ] || { echo "slurm-array: no targets" >&2; exit 1; }
vars=$(printf ' %q' "${VARS[@]}")
head="#!/usr/bin/env bash
#SBATCH --chdir=$(printf %q "$PWD")
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=1"
body="set -euo pipefail
unset MAKEFLAGS MFLAGS MAKELEVEL"
cat > "$OUT/prepare.sbatch" <<S
$head
#SBATCH --job-name=ferl-prepare
#SBATCH --output=$OUT/logs/prepare-%j.out
$body
$MAKE_BIN -f $(printf %q "$MK")$vars THREADS=1 prepare
S
cat > "$OUT/array.sbatch" <<S
$head
#SBATCH --job-name=ferl-runs
#SBATCH --array=0-$((n - 1))
#SBATCH --output=$OUT/logs/run-%A_%a.out
$body
target=\$(sed -n "\$((SLURM_ARRAY_TASK_ID + 1))p" $(printf %q "$OUT/targets.txt"))
echo "\${SLURM_ARRAY_JOB_ID}_\${SLURM_ARRAY_TASK_ID} job=\${SLURM_JOB_ID} \$target" >> $(printf %q "$OUT/tasks.log")
$MAKE_BIN -f $(printf %q "$MK")$vars THREADS=1 "\$target"
S
cat > "$OUT/final.sbatch" <<S
$head
#SBATCH --job-name=ferl-final
#SBATCH --output=$OUT/logs/final-%j.out
$body
$MAKE_BIN -f $(printf %q "$MK")$vars THREADS=1 $(printf %q "$FINAL")
S
echo "slurm-array: $n targets; $OUT/{prepare,array,final}.sbatch" >&2
if [ -n "$SUBMIT" ]; then
  # shellcheck disable=SC2086
  p=$(sbatch --parsable $SBATCH_ARGS "$OUT/prepare.sbatch")
  # shellcheck disable=SC2086
  a=$(sbatch --parsable $SBATCH_ARGS --dependency=afterok:$p "$OUT/array.sbatch")
  # shellcheck disable=SC2086
  f=$(sbatch --parsable $SBATCH_ARGS --dependency=afterok:$a "$OUT/final.sbatch")
  printf 'prepare %s\narray %s\nfinal %s\n' "$p" "$a" "$f" | tee "$OUT/jobs.txt"
fi
