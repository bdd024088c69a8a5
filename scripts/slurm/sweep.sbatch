#!/bin/bash
# One shard of a robossis sweep, as one task of a Slurm job array. Task K of an array of N runs
# the cases whose number is K-1 modulo N and writes them to $SHARDS_DIR/K; merge.sbatch then
# joins the shards. submit.sh submits both, the merge after the array (afterok).
#
# The environment (sbatch passes it on, --export=ALL):
#   ROBOSSIS    the robossis binary (default: robossis on PATH)
#   SWEEP       the sweep file (TOML)
#   SHARDS_DIR  the folder of the shards' outputs
#
# By hand:   SWEEP=scenarios/sweeps/muscle_tone.toml SHARDS_DIR=shards \
#              sbatch --array=1-16 --cpus-per-task=4 scripts/slurm/sweep.sbatch
#SBATCH --job-name=robossis-sweep
#SBATCH --output=robossis-sweep-%A_%a.out
set -euo pipefail

: "${SWEEP:?set SWEEP to the sweep file}"
: "${SHARDS_DIR:?set SHARDS_DIR to the folder of the shards}"
ROBOSSIS="${ROBOSSIS:-robossis}"
if [ -z "${SLURM_ARRAY_TASK_ID:-}" ]; then
  echo "error: sweep.sbatch runs as a job array: sbatch --array=1-N scripts/slurm/sweep.sbatch" >&2
  exit 2
fi
if [ "${SLURM_ARRAY_TASK_STEP:-1}" != 1 ]; then
  echo "error: the array's step is $SLURM_ARRAY_TASK_STEP; give a contiguous array, --array=1-N" >&2
  exit 2
fi
# The shard's number from 1, whatever the array's first index (--array=0-7 works as 1-8).
shard=$((SLURM_ARRAY_TASK_ID - SLURM_ARRAY_TASK_MIN + 1))
count="$SLURM_ARRAY_TASK_COUNT"
exec "$ROBOSSIS" sweep "$SWEEP" --quiet \
  --threads "${SLURM_CPUS_PER_TASK:-1}" \
  --shard "$shard/$count" --out "$SHARDS_DIR/$shard"
