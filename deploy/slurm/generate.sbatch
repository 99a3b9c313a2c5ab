#!/bin/bash
# One shard of a vfaug dataset: a task of a Slurm job array. Submit it with submit.sh (which
# chains the merge), or by hand:
#   VFAUG_RUN_DIR=/shared/run1 sbatch --array=0-7 deploy/slurm/generate.sbatch
# vfaug reads its shard from SLURM_ARRAY_TASK_ID - SLURM_ARRAY_TASK_MIN of SLURM_ARRAY_TASK_COUNT
# (the array must be a contiguous range) and logs that it did.
#SBATCH --job-name=vfaug-shard
#SBATCH --cpus-per-task=2
# A shard of the default dataset takes seconds; memory is the coordinator plus ~17 MiB a worker
# (deploy/README.md, "Sizing memory, /dev/shm and disk").
#SBATCH --time=02:00:00
#SBATCH --mem=2G
# SIGTERM to vfaug (exec'd below, so it is the batch shell) 120 s before the time limit: it stops
# with exit 130 and no partial file. A preempted or failed node's task is requeued; the re-run
# removes what a killed run left (temporaries of dead processes, their iceoryx2 files) and
# recomputes the shard, the same bytes.
#SBATCH --signal=B:TERM@120
#SBATCH --requeue
#SBATCH --output=vfaug-shard-%A_%a.out
set -euo pipefail
: "${VFAUG_RUN_DIR:?set VFAUG_RUN_DIR to a directory every node can write}"
VFAUG=${VFAUG:-vfaug}
args=(generate --variant "${VFAUG_VARIANT:-w-aug}"
  --out "$VFAUG_RUN_DIR/shard-$SLURM_ARRAY_TASK_ID"
  --workers "${SLURM_CPUS_PER_TASK:-1}" --quiet --json
  # A requeued or retried task recomputes its shard: the result is the same bytes.
  --force)
if [[ -n ${VFAUG_CONFIG:-} ]]; then args+=(--config "$VFAUG_CONFIG"); fi
if [[ -n ${VFAUG_SEED:-} ]]; then args+=(--seed "$VFAUG_SEED"); fi
exec "$VFAUG" "${args[@]}"
