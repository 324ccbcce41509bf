#!/usr/bin/env bash
# Makes a small run with several segments and reads it with h5py (test_trajectory_h5py.py).
# Usage: run_h5py_test.sh SIM_BINARY OUTDIR   (OUTDIR is replaced; the test removes OUTDIR/run)
set -euo pipefail
if [[ $# -ne 2 ]]; then
  echo "usage: $0 SIM_BINARY OUTDIR" >&2
  exit 2
fi
SIM=$1
OUT=$2
HERE=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)

make_run() { # make_run CHECKPOINT_MINUTES
  rm -rf "$OUT"
  mkdir -p "$OUT"
  local rc=0
  # --threads 1: with all cores, a busy machine (a parallel build) slows the run 10-20 times.
  "$SIM" run --out "$OUT/run" --grains 200 --delta 1e-2 --inertial-number 0.05 --checkpoint-every-minutes "$1" \
    --threads 1 >"$OUT/run.out" 2>"$OUT/run.err" || rc=$?
  if ((rc != 0)); then
    tail -n 20 "$OUT/run.err" >&2
    echo "run_h5py_test: sim run exited with status $rc" >&2
    exit 1
  fi
}

make_run 0.002
segments=$(ls "$OUT/run/segments" | wc -l)
if ((segments < 3)); then
  # The interval is wall-clock time: a fast machine finishes production within one or two of
  # them. Checkpoints are then taken at every check (each 256 steps).
  echo "run_h5py_test: only $segments segment(s) with a 0.002 min interval; again with 1e-5 min"
  make_run 1e-5
  segments=$(ls "$OUT/run/segments" | wc -l)
fi
echo "run_h5py_test: $segments segments in $OUT/run"
exec /usr/bin/python3 "$HERE/test_trajectory_h5py.py" "$OUT/run"
