#!/bin/bash
# Submits a sharded vfaug run: an array of N shard tasks, then the merge, chained with
# --dependency=afterok (and --kill-on-invalid-dep, so a failed shard cancels the merge instead of
# leaving it pending forever). Prints "ARRAY_JOB_ID MERGE_JOB_ID".
#
#   deploy/slurm/submit.sh N RUN_DIR [extra sbatch options...]
#
# Environment passed to the jobs: VFAUG (the binary, default `vfaug` on PATH), VFAUG_CONFIG,
# VFAUG_SEED, VFAUG_VARIANT (w-aug, wo-aug, rnd). RUN_DIR must be on storage every node sees.
set -euo pipefail
if (( $# < 2 )); then
  echo "usage: $0 N RUN_DIR [sbatch options...]" >&2
  exit 2
fi
n=$1
run_dir=$(realpath -m "$2")
shift 2
[[ $n =~ ^[1-9][0-9]*$ ]] || { echo "N must be a positive integer, got '$n'" >&2; exit 2; }
here=$(cd "$(dirname "$0")" && pwd)
mkdir -p "$run_dir"
export VFAUG_RUN_DIR=$run_dir
array=$(sbatch --parsable --array="0-$((n - 1))" --chdir="$run_dir" "$@" "$here/generate.sbatch")
array=${array%%;*}
merge=$(sbatch --parsable --dependency="afterok:$array" --kill-on-invalid-dep=yes \
  --chdir="$run_dir" "$@" "$here/merge.sbatch")
merge=${merge%%;*}
echo "$array $merge"
