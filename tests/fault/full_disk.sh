#!/usr/bin/env bash
# Full-disk test: a write that fails for lack of space, in any of the files a run writes, must
# stop `sim` with exit status 1 and a message that names the file, the reason and `sim resume`;
# the last checkpoint and every sealed segment must stay intact and readable; and once there is
# room again, `sim resume` must finish the run identical, value by value, to an uninterrupted one.
#
# Usage: full_disk.sh SIM_BINARY ENOSPC_SHIM WORKDIR
#
# Two ways to fill the disk:
#  1. ENOSPC_SHIM (tests/fault/enospc_shim.c, LD_PRELOAD): writes fail with ENOSPC once a byte
#     budget is spent, counted over all files or over one kind of file (checkpoints, segments,
#     the trajectory index, status.json), so that each writer's failure is hit deterministically.
#  2. A small tmpfs (only where `mount` is permitted, as root): the run directory on a file
#     system that really fills up (40 %, then 70 % of what the run needs), enlarged with
#     `mount -o remount` between resumes.
set -euo pipefail

if [[ $# -ne 3 ]]; then
  echo "usage: $0 SIM_BINARY ENOSPC_SHIM WORKDIR" >&2
  exit 2
fi
SIM=$(realpath "$1")
SHIM=$(realpath "$2")
WORK=$3
HERE=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
PYTHON=/usr/bin/python3
# About 2 s on one core: 400 grains, 300 frames (~6 MB). Checkpoints only at the start and at the
# stage ends (the wall-clock interval never falls due), so that every run writes the same bytes
# in the same files and a byte budget lands in the same place on any machine.
PARAMS=(--grains 400 --delta 1e-2 --inertial-number 0.002 --pre-strain 0.1 --production-strain 0.3
  --frame-strain 1e-3 --threads 1)
# An ASan build refuses to start when another library is preloaded before its runtime.
export ASAN_OPTIONS="${ASAN_OPTIONS:+$ASAN_OPTIONS:}verify_asan_link_order=0"

mkdir -p "$WORK"
WORK=$(realpath "$WORK")
rm -rf "${WORK:?}"/{ref,case-*,logs}
mkdir -p "$WORK/logs"
LOGS=$WORK/logs
MNT=$WORK/tmpfs
cleanup() { mountpoint -q "$MNT" 2>/dev/null && umount "$MNT" 2>/dev/null || true; }
trap cleanup EXIT

fail() {
  echo "full_disk: FAIL: $*" >&2
  exit 1
}

# with_shim BUDGET MATCH REPORT CMD...: runs CMD with writes to files matching MATCH failing
# after BUDGET bytes (BUDGET empty: no fault, only counting); appends "bytes refused" to REPORT.
with_shim() {
  local budget=$1 match=$2 report=$3
  shift 3
  if [[ -n $budget ]]; then
    GRANFLOW_FAULT_ENOSPC_AFTER=$budget GRANFLOW_FAULT_ENOSPC_MATCH=$match GRANFLOW_FAULT_REPORT=$report \
      LD_PRELOAD=$SHIM "$@"
  else
    GRANFLOW_FAULT_ENOSPC_MATCH=$match GRANFLOW_FAULT_REPORT=$report LD_PRELOAD=$SHIM "$@"
  fi
}

status_step() { [[ -f $1/status.json ]] && sed -n 's/^ *"step": *\([0-9]*\),\{0,1\}$/\1/p' "$1/status.json" | head -n 1 || true; }

# --- the uninterrupted reference, and the bytes each kind of file receives -------------------
CLASSES=checkpoints/,segments/,trajectory.h5,status.json
GRANFLOW_FAULT_REPORT_CLASSES=$CLASSES with_shim "" "" "$LOGS/ref.report" \
  "$SIM" run --out "$WORK/ref" "${PARAMS[@]}" >"$LOGS/ref.out" 2>"$LOGS/ref.err" ||
  fail "the reference run failed: $(tail -n 3 "$LOGS/ref.err")"
declare -A TOTAL
TOTAL[all]=$(head -n 1 "$LOGS/ref.report" | cut -d' ' -f1)
while read -r class bytes; do TOTAL[$class]=$bytes; done < <(tail -n +2 "$LOGS/ref.report")
echo "full_disk: bytes written by one run: all ${TOTAL[all]}, checkpoints ${TOTAL[checkpoints/]}," \
  "segments ${TOTAL[segments/]}, trajectory index ${TOTAL[trajectory.h5]}, status.json ${TOTAL[status.json]}"

# check_stopped DIR ERRFILE RC WHAT: the checks after a write failed for lack of space.
check_stopped() {
  local dir=$1 err=$2 rc=$3 what=$4
  ((rc == 1)) || fail "$what: exit status $rc, expected 1; stderr: $(tail -n 3 "$err")"
  grep -q 'No space left on device' "$err" || fail "$what: the message does not give the reason: $(cat "$err")"
  grep -q "sim resume $dir" "$err" || fail "$what: the message does not say how to continue: $(cat "$err")"
  grep -qi 'segmentation\|abort\|terminate' "$err" && fail "$what: crashed: $(cat "$err")"
  grep -q 'HDF5-DIAG' "$err" && fail "$what: HDF5 printed its error stack instead of one message: $(head -n 5 "$err")"
  if grep -q 'no checkpoint yet' "$err"; then
    [[ ! -e $dir/checkpoints/checkpoint.h5 ]] || fail "$what: says 'no checkpoint yet' but checkpoint.h5 exists"
    return 0
  fi
  # The last checkpoint and the segments it counts are readable: status reads the checkpointed
  # status and the trajectory through the index; the sealed data equal the reference's first rows.
  "$SIM" status "$dir" --json >"$err.status" 2>&1 || fail "$what: sim status fails after the failure: $(cat "$err.status")"
  "$PYTHON" "$HERE/compare_trajectories.py" --prefix "$WORK/ref" "$dir" >"$err.compare" ||
    fail "$what: the sealed data differ from the reference's: $(head -n 5 "$err.compare")"
}

# finish DIR WHAT: resumes with room to spare; the run must equal the reference.
finish() {
  local dir=$1 what=$2 rc=0
  "$SIM" resume "$dir" --threads 2 >"$LOGS/$what.final.out" 2>"$LOGS/$what.final.err" || rc=$?
  ((rc == 0)) || fail "$what: the resume after freeing space exited with $rc: $(tail -n 3 "$LOGS/$what.final.err")"
  grep -q 'warning' "$LOGS/$what.final.err" &&
    fail "$what: the resume fell back (a damaged checkpoint): $(grep warning "$LOGS/$what.final.err")"
  "$PYTHON" "$HERE/compare_trajectories.py" "$WORK/ref" "$dir" >"$LOGS/$what.compare" ||
    fail "$what: the finished run differs from the reference: $(head -n 5 "$LOGS/$what.compare")"
  cmp -s "$LOGS/ref.out" "$LOGS/$what.final.out" || fail "$what: the summaries differ"
}

# --- 1. the shim: each kind of file fills the disk, at several moments ------------------------
# name, files, budget as a fraction (per mille) of what a whole run writes to them (or half a
# checkpoint: "first"), and whether a resume while the disk is still nearly full fails again first.
CASES=(
  "first-checkpoint checkpoints/ first no"
  "checkpoint checkpoints/ 550 no"
  "segment-early segments/ 150 no"
  "segment-late segments/ 600 again"
  "index trajectory.h5 500 no"
  "status status.json 500 no"
  "any-file - 400 again"
)
n_cases=0
for c in "${CASES[@]}"; do
  read -r name match permille again <<<"$c"
  [[ $match == - ]] && match=""
  key=${match:-all}
  if [[ $permille == first ]]; then
    budget=$(($(stat -c %s "$WORK/ref/checkpoints/checkpoint.h5") / 2)) # within the very first checkpoint
  else
    budget=$((TOTAL[$key] * permille / 1000))
  fi
  dir=$WORK/case-$name
  rc=0
  with_shim "$budget" "$match" "$LOGS/$name.report" "$SIM" run --out "$dir" "${PARAMS[@]}" \
    >"$LOGS/$name.out" 2>"$LOGS/$name.err" || rc=$?
  check_stopped "$dir" "$LOGS/$name.err" "$rc" "$name"
  where=$(grep -o "cannot [a-z ]*'[^']*'" "$LOGS/$name.err" | head -n 1 || true)
  at=$(status_step "$dir")
  at=${at:+at step $at}
  echo "full_disk: $name: stopped ${at:-before the first checkpoint} after $budget bytes to ${match:-any file}: ${where:-?}"
  if [[ $again == again ]]; then
    # Space still short: the resume fails too (a fresh budget of a tenth of that), cleanly.
    rc=0
    with_shim $((budget / 10)) "$match" "$LOGS/$name.report" "$SIM" resume "$dir" \
      >"$LOGS/$name.again.out" 2>"$LOGS/$name.again.err" || rc=$?
    check_stopped "$dir" "$LOGS/$name.again.err" "$rc" "$name (resume on a still-full disk)"
    echo "full_disk: $name: the resume on a still-full disk stopped cleanly at step $(status_step "$dir")"
  fi
  finish "$dir" "$name"
  echo "full_disk: $name: resumed with room: identical to the uninterrupted run"
  rm -rf "$dir"
  n_cases=$((n_cases + 1))
done

# --- 2. a real file system that fills up ------------------------------------------------------
tmpfs_note="not run (mount not permitted here)"
mkdir -p "$MNT"
REF_KIB=$(du -sk "$WORK/ref" | cut -f1)
if mount -t tmpfs -o size=$((REF_KIB * 4 / 10))k tmpfs "$MNT" 2>/dev/null; then
  dir=$MNT/run
  rc=0
  "$SIM" run --out "$dir" "${PARAMS[@]}" >"$LOGS/tmpfs.out" 2>"$LOGS/tmpfs.err" || rc=$?
  check_stopped "$dir" "$LOGS/tmpfs.err" "$rc" "tmpfs of 40 % of the run"
  steps="$(status_step "$dir")"
  mount -o remount,size=$((REF_KIB * 7 / 10))k "$MNT"
  rc=0
  "$SIM" resume "$dir" >"$LOGS/tmpfs.2.out" 2>"$LOGS/tmpfs.2.err" || rc=$?
  check_stopped "$dir" "$LOGS/tmpfs.2.err" "$rc" "tmpfs of 70 % of the run"
  steps+=" then $(status_step "$dir")"
  mount -o remount,size=$((REF_KIB * 4))k "$MNT"
  finish "$dir" tmpfs
  tmpfs_note="filled at 40 % and 70 % of the run's $REF_KIB KiB (stopped at steps $steps), finished with room: identical"
  umount "$MNT"
fi
echo "full_disk: tmpfs: $tmpfs_note"
rm -rf "$WORK/ref"
echo "full_disk: $n_cases shim cases and the tmpfs case passed"
