#!/bin/bash
# The merge of a robossis sweep's shards (sweep.sbatch), to run once the array has finished:
# sbatch --dependency=afterok:<array job id> scripts/slurm/merge.sbatch. robossis refuses shards
# of different sweeps or binaries, and a set that misses or repeats a case.
#
# The environment (sbatch passes it on, --export=ALL):
#   ROBOSSIS    the robossis binary (default: robossis on PATH)
#   SHARDS_DIR  the folder of the shards' outputs (one folder per shard)
#   OUT         the merged sweep's folder
#SBATCH --job-name=robossis-merge
#SBATCH --output=robossis-merge-%j.out
set -euo pipefail

: "${SHARDS_DIR:?set SHARDS_DIR to the folder of the shards}"
: "${OUT:?set OUT to the folder of the merged sweep}"
ROBOSSIS="${ROBOSSIS:-robossis}"
shopt -s nullglob
shards=("$SHARDS_DIR"/*/)
if [ "${#shards[@]}" -eq 0 ]; then
  echo "error: no shard folders in $SHARDS_DIR" >&2
  exit 2
fi
exec "$ROBOSSIS" sweep merge "${shards[@]}" --out "$OUT"
