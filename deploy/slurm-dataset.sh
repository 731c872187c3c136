#!/bin/bash
# Oracle training data on a Slurm cluster: one array task per shard.
#   sbatch --array=0-7 deploy/slurm-dataset.sh terrains/cs1/manifest.json /scratch/$USER/cs1 8
# Each task reads its index from SLURM_ARRAY_TASK_ID (`--shard env:N`) and writes OUT-shard-<i>/;
# a task that is requeued resumes (finished terrains are skipped). Then merge:
#   lgrhp dataset merge --out /scratch/$USER/cs1 /scratch/$USER/cs1-shard-*
# Runs the Docker image through Apptainer/Singularity if LGRHP_IMAGE is set (e.g.
# LGRHP_IMAGE=docker://registry/lgrhp:latest), else a `lgrhp` on the PATH.
#SBATCH --job-name=lgrhp-dataset
#SBATCH --cpus-per-task=2
#SBATCH --mem=4G
#SBATCH --time=04:00:00
#SBATCH --requeue
set -euo pipefail
MANIFEST=${1:?manifest}
OUT=${2:?output prefix}
SHARDS=${3:?number of shards}
if [ -n "${LGRHP_IMAGE:-}" ]; then
    RUN=(apptainer exec "$LGRHP_IMAGE" lgrhp)
else
    RUN=(lgrhp)
fi
"${RUN[@]}" dataset generate --terrains "$MANIFEST" --shard "env:$SHARDS" \
    --jobs "${SLURM_CPUS_PER_TASK:-2}" --quiet --out "$OUT-shard-$SLURM_ARRAY_TASK_ID"
