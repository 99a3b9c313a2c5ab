#!/bin/bash
# Merges the shards of a job array into VFAUG_RUN_DIR/merged/dataset.mcap, byte for byte the file
# an unsharded `vfaug generate` writes. submit.sh runs it with --dependency=afterok on the array.
# `vfaug merge` itself refuses a missing, duplicated or foreign shard.
#SBATCH --job-name=vfaug-merge
#SBATCH --cpus-per-task=1
#SBATCH --output=vfaug-merge-%j.out
set -euo pipefail
: "${VFAUG_RUN_DIR:?set VFAUG_RUN_DIR to the directory the shards were written to}"
VFAUG=${VFAUG:-vfaug}
shopt -s nullglob
shards=("$VFAUG_RUN_DIR"/shard-*)
if (( ${#shards[@]} == 0 )); then
  echo "no shard directories in $VFAUG_RUN_DIR" >&2
  exit 1
fi
"$VFAUG" merge "${shards[@]}" --out "$VFAUG_RUN_DIR/merged" --workers "${SLURM_CPUS_PER_TASK:-1}" --quiet --json
"$VFAUG" verify "$VFAUG_RUN_DIR/merged"
