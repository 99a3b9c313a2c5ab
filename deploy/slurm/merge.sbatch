#!/bin/bash
# Merges the shards of a job array into VFAUG_RUN_DIR/merged/dataset.mcap, byte for byte the file
# an unsharded `vfaug generate` writes. submit.sh runs it with --dependency=afterok on the array.
# `vfaug merge` itself refuses a missing, duplicated or foreign shard.
#SBATCH --job-name=vfaug-merge
#SBATCH --cpus-per-task=1
#SBATCH --time=01:00:00
#SBATCH --mem=2G
#SBATCH --signal=B:TERM@60
#SBATCH --requeue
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
# --signal=B:TERM reaches this shell, which would only act on it after the step in flight: hand
# it to the running vfaug instead (it stops with exit 130 and no partial file).
child=
trap '[[ -n $child ]] && kill -TERM "$child" 2>/dev/null' TERM
run() {
  "$@" &
  child=$!
  local rc=0
  wait "$child" || rc=$?
  # A trapped signal ends the first wait early; the second gets vfaug's own exit status.
  if kill -0 "$child" 2>/dev/null; then rc=0; wait "$child" || rc=$?; fi
  child=
  return "$rc"
}
run "$VFAUG" merge "${shards[@]}" --out "$VFAUG_RUN_DIR/merged" --workers "${SLURM_CPUS_PER_TASK:-1}" --quiet --json
run "$VFAUG" verify "$VFAUG_RUN_DIR/merged"
