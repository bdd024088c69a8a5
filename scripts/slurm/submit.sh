#!/usr/bin/env bash
# Submits a robossis sweep to Slurm: an array of N shards (sweep.sbatch) and the merge that
# depends on it (merge.sbatch). Prints the two job ids; the merged sweep is in OUT, the shards in
# OUT/shards, each job's log in OUT/logs.
#
#   scripts/slurm/submit.sh SWEEP.toml OUT N [sbatch options for the array...]
#   e.g. scripts/slurm/submit.sh scenarios/sweeps/muscle_tone.toml tone 16 --cpus-per-task=4
#
# ROBOSSIS names the binary (default: target/release/robossis if built, else robossis on PATH).
# Every other setting is sbatch's own: SBATCH_PARTITION, SBATCH_ACCOUNT, ... in the environment.
set -euo pipefail

usage="usage: $0 SWEEP.toml OUT N [sbatch options for the array...]"
if [ "$#" -lt 3 ]; then
  echo "$usage" >&2
  exit 2
fi
here="$(cd "$(dirname "$0")" && pwd)"
sweep="$1"
out="$2"
count="$3"
shift 3
if [ ! -f "$sweep" ]; then
  echo "error: $sweep: no such sweep file" >&2
  exit 2
fi
if ! [[ "$count" =~ ^[1-9][0-9]*$ ]]; then
  echo "error: N is $count; give the number of shards, a whole number from 1" >&2
  exit 2
fi
if ! command -v sbatch >/dev/null; then
  echo "error: sbatch is not on PATH: run this on a Slurm login node" >&2
  exit 3
fi
if [ -z "${ROBOSSIS:-}" ]; then
  if [ -x "$here/../../target/release/robossis" ]; then
    ROBOSSIS="$(cd "$here/../../target/release" && pwd)/robossis"
  else
    ROBOSSIS="$(command -v robossis || true)"
  fi
fi
if [ -z "$ROBOSSIS" ] || [ ! -x "$ROBOSSIS" ]; then
  echo "error: no robossis binary: build it (cargo build --release) or set ROBOSSIS" >&2
  exit 3
fi
mkdir -p "$out/logs"
export ROBOSSIS
SWEEP="$(cd "$(dirname "$sweep")" && pwd)/$(basename "$sweep")"
OUT="$(cd "$out" && pwd)"
SHARDS_DIR="$OUT/shards"
export SWEEP OUT SHARDS_DIR
# A rerun into the same OUT must not merge an earlier run's shards with this one's.
rm -rf "$SHARDS_DIR"
mkdir -p "$SHARDS_DIR"

array=$(sbatch --parsable --export=ALL --array="1-$count" \
  --output="$OUT/logs/sweep-%A_%a.out" "$@" "$here/sweep.sbatch")
array="${array%%;*}"
merge=$(sbatch --parsable --export=ALL --dependency="afterok:$array" --kill-on-invalid-dep=yes \
  --output="$OUT/logs/merge-%j.out" "$here/merge.sbatch")
merge="${merge%%;*}"
echo "array $array ($count shards of $sweep), merge $merge into $OUT"
