#!/usr/bin/env bash
# Every shipped output of one build, for comparing two builds (a refactor must change none):
#   bash scripts/shipped_outputs.sh BIN REPO OUT
# runs BIN on every scenario of REPO/scenarios (report, twin CSV, stdout, stderr, exit code),
# every sweep (cases.csv, summary.json, sweep.json) and the fault sweep, into OUT. Then
#   python3 scripts/compare_outputs.py OUT_BEFORE OUT_AFTER
# compares them byte for byte, less wall timings, output paths and the binary's own hash.
set -u
BIN=$1; REPO=$2; OUT=$3
mkdir -p $OUT
cd $REPO
for s in scenarios/*.toml scenarios/faults/*.toml; do
  n=$(echo $s | sed 's|scenarios/||; s|/|_|g; s|.toml||')
  $BIN run $s --report $OUT/$n.json --rrd $OUT/$n.rrd --csv $OUT/$n.csv --quiet > $OUT/$n.stdout 2> $OUT/$n.stderr; echo "$n $?" >> $OUT/exit_codes
done
for s in scenarios/sweeps/*.toml; do
  n=$(basename $s .toml)
  $BIN sweep $s --out $OUT/sweep_$n --threads 2 > $OUT/sweep_$n.stdout 2>&1; echo "sweep_$n $?" >> $OUT/exit_codes
done
$BIN fault-sweep scenarios/fault_sweeps/default_reduction.toml --out $OUT/faultsweep --threads 2 > $OUT/faultsweep.stdout 2>&1; echo "faultsweep $?" >> $OUT/exit_codes
echo done > $OUT/DONE
