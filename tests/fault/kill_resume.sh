#!/usr/bin/env bash
# Fault test: a run interrupted many times (SIGKILL and SIGTERM at random moments, resumed each
# time with `sim resume`, alternating --threads 1 and --threads 2) must end with a trajectory
# identical, value by value, to an uninterrupted run of the same parameters.
#
# Usage: kill_resume.sh SIM_BINARY WORKDIR [SEED]
#
# SEED (default: $RANDOM) seeds every random choice (order of the signals, delays); it is printed
# first so that a failure can be replayed with the same schedule (the moments a signal lands
# still depend on the machine's speed). WORKDIR/ref and WORKDIR/int are replaced.
#
# Environment (optional):
#   KILL_RESUME_KILLS, KILL_RESUME_TERMS  numbers of SIGKILLs and SIGTERMs (default 10 and 3)
#   KILL_RESUME_PARAMS                    run parameters replacing the default case below
#   KILL_RESUME_KEEP=1                    keep the run directories after a success (they are
#                                         always kept after a failure)
set -euo pipefail

if [[ $# -lt 2 || $# -gt 3 ]]; then
  echo "usage: $0 SIM_BINARY WORKDIR [SEED]" >&2
  exit 2
fi
SIM=$(realpath "$1")
WORK=$2
SEED=${3:-$RANDOM}
HERE=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
PYTHON=/usr/bin/python3
KILLS=${KILL_RESUME_KILLS:-10}
TERMS=${KILL_RESUME_TERMS:-3}
# About 5 s on one idle core; 85 % of the steps are production, with a checkpoint (and so a
# sealed segment) about every 0.3 s of wall clock.
DEFAULT_PARAMS="--grains 400 --delta 1e-2 --inertial-number 0.002 --pre-strain 0.1 --production-strain 1.0
  --frame-strain 1e-3 --checkpoint-every-minutes 0.005"
read -r -a PARAMS <<<"$(tr '\n' ' ' <<<"${KILL_RESUME_PARAMS:-$DEFAULT_PARAMS}")"

echo "kill_resume: seed $SEED (replay with: $0 $1 $WORK $SEED)"
RANDOM=$SEED

[[ -x $SIM ]] || { echo "kill_resume: FAIL: '$SIM' is not executable" >&2; exit 1; }
[[ -x $PYTHON ]] || { echo "kill_resume: FAIL: $PYTHON not found" >&2; exit 1; }

mkdir -p "$WORK"
WORK=$(realpath "$WORK")
REF=$WORK/ref
INT=$WORK/int
LOGS=$WORK/logs
rm -rf "$REF" "$INT" "$LOGS"
mkdir -p "$LOGS"
# Both runs use one snapshot of the binary, so that a rebuild during the test cannot mix versions.
cp "$SIM" "$WORK/sim"
SIM=$WORK/sim

CHILD=""
cleanup() {
  if [[ -n $CHILD ]] && kill -0 "$CHILD" 2>/dev/null; then
    kill -KILL "$CHILD" 2>/dev/null || true
    wait "$CHILD" 2>/dev/null || true
  fi
}
trap cleanup EXIT

fail() {
  echo "kill_resume: FAIL (seed $SEED): $*" >&2
  if [[ -f $INT/run.log ]]; then
    echo "---- last lines of $INT/run.log ----" >&2
    tail -n 25 "$INT/run.log" >&2
  fi
  exit 1
}

now_ms() { local t=${EPOCHREALTIME/./}; echo $((10#$t / 1000)); }

# rand_between LO HI: a uniform integer in [LO, HI] into REPLY (no subshell, so that $RANDOM's
# sequence stays the one seeded above).
rand_between() {
  local lo=$1 hi=$2
  if ((hi <= lo)); then REPLY=$lo; return; fi
  REPLY=$((lo + ((RANDOM << 15 | RANDOM) % (hi - lo + 1))))
}

sleep_ms() { sleep "$(printf '%d.%03d' $(($1 / 1000)) $(($1 % 1000)))"; }

# The step of the newest checkpoint as status.json records it (0 before the first one).
status_field() {
  local dir=$1 field=$2
  [[ -f $dir/status.json ]] || { echo ""; return; }
  sed -n "s/^ *\"$field\": *\([^,]*\),\{0,1\}$/\1/p" "$dir/status.json" | head -n 1 | tr -d '"'
}

# --- 1. uninterrupted reference -------------------------------------------------------------
echo "kill_resume: parameters: ${PARAMS[*]}"
t0=$(now_ms)
rc=0
"$SIM" run --out "$REF" "${PARAMS[@]}" --threads 1 >"$LOGS/ref.out" 2>"$LOGS/ref.err" || rc=$?
t1=$(now_ms)
((rc == 0)) || { tail -n 20 "$LOGS/ref.err" >&2; fail "reference run exited with status $rc"; }
T_REF=$((t1 - t0))
TOTAL_STEPS=$(status_field "$REF" step)
[[ -n $TOTAL_STEPS && $TOTAL_STEPS -gt 0 ]] || fail "cannot read the reference run's final step"
echo "kill_resume: reference run: ${T_REF} ms, $TOTAL_STEPS steps, $(ls "$REF/segments" | wc -l) segments"

# --- 2. the interruption schedule -------------------------------------------------------------
SCHEDULE=()
for ((k = 0; k < KILLS; k++)); do SCHEDULE+=(KILL); done
for ((k = 0; k < TERMS; k++)); do SCHEDULE+=(TERM); done
for ((k = ${#SCHEDULE[@]} - 1; k > 0; k--)); do # Fisher-Yates
  rand_between 0 "$k"
  tmp=${SCHEDULE[k]}
  SCHEDULE[k]=${SCHEDULE[REPLY]}
  SCHEDULE[REPLY]=$tmp
done
echo "kill_resume: schedule: ${SCHEDULE[*]}"

kills=0 terms=0 resumes=0 after_finish=0 threads_used=""
n_launch=0

# launch MODE THREADS: starts `sim run` (MODE=run) or `sim resume` in the background; CHILD=pid.
launch() {
  local mode=$1 threads=$2
  n_launch=$((n_launch + 1))
  local out
  out=$(printf '%s/int-%02d-%s-t%s' "$LOGS" "$n_launch" "$mode" "$threads")
  if [[ $mode == run ]]; then
    "$SIM" run --out "$INT" "${PARAMS[@]}" --threads "$threads" >"$out.out" 2>"$out.err" &
  else
    resumes=$((resumes + 1))
    "$SIM" resume "$INT" --threads "$threads" >"$out.out" 2>"$out.err" &
  fi
  CHILD=$!
  LAST_OUT=$out
}

resume_lines() {
  local n=0
  [[ -f $INT/run.log ]] && n=$(grep -c 'sim resume from' "$INT/run.log" || true)
  echo "${n:-0}"
}

# wait_ready MODE BEFORE: waits until the child can be interrupted meaningfully: for `run`, once
# checkpoints/checkpoint.h5 exists (earlier the directory may not be resumable); for `resume`,
# once it has logged where it resumed from (its signal handlers are installed next). Returns 1
# when the child exited first.
wait_ready() {
  local mode=$1 before=$2 start
  start=$(now_ms)
  while kill -0 "$CHILD" 2>/dev/null; do
    if [[ $mode == run ]]; then
      [[ -f $INT/checkpoints/checkpoint.h5 ]] && return 0
    else
      (($(resume_lines) > before)) && return 0
    fi
    (($(now_ms) - start < 120000)) || fail "child $CHILD ($mode) not ready after 120 s"
    sleep 0.01
  done
  return 1
}

threads_for_resume() { if (((resumes + 1) % 2 == 1)); then echo 1; else echo 2; fi; }

mode=run
threads=2
for ((i = 0; i < ${#SCHEDULE[@]}; i++)); do
  sig=${SCHEDULE[i]}
  before=$(resume_lines)
  launch "$mode" "$threads"
  ready=1
  wait_ready "$mode" "$before" || ready=0
  # A resume that found the run already finished (an earlier kill landed after its last
  # checkpoint) has nothing to interrupt: it only prints the summary, without signal handlers.
  resumed_finished=0
  if [[ $mode == resume ]] && ((ready)) &&
    grep 'sim resume from' "$INT/run.log" | tail -n 1 | grep -q '(finished)'; then
    resumed_finished=1
  fi
  # Spread the interruptions over what is left of the run: the mean delay is the remaining
  # expected time divided by the number of interruptions still to come (plus two, to leave a
  # margin for resumes running faster than the reference did).
  step=$(status_field "$INT" step)
  step=${step:-0}
  remaining_ms=$((T_REF * (TOTAL_STEPS - step) / TOTAL_STEPS))
  left=$((${#SCHEDULE[@]} - i))
  hi=$((2 * remaining_ms / (left + 2)))
  lo=$([[ $sig == TERM ]] && echo 100 || echo 30)
  ((hi > lo + 200)) || hi=$((lo + 200))
  rand_between "$lo" "$hi"
  delay=$REPLY
  ((ready)) && sleep_ms "$delay"
  sent=0
  if kill -0 "$CHILD" 2>/dev/null; then
    kill -s "$sig" "$CHILD" 2>/dev/null && sent=1
  fi
  rc=0
  wait "$CHILD" 2>/dev/null || rc=$?
  CHILD=""
  st_stage=$(status_field "$INT" stage)
  st_step=$(status_field "$INT" step)
  [[ -n $st_step ]] || { st_step="none yet"; st_stage="the first one, at step 0, has no status.json"; }
  st_fin=$(status_field "$INT" finished)
  what="$(printf '#%02d %-4s %s --threads %s, after %5d ms' $((i + 1)) "$sig" "$mode" "$threads" "$delay")"
  if ((resumed_finished)); then
    # Exit 0, or death by the signal while it printed the summary: both leave the run intact.
    ((rc == 0 || rc == 137 || rc == 143)) || fail "$what: resume of the finished run: exit status $rc"
    [[ $st_fin == true ]] || fail "$what: resumed a finished checkpoint but status.json says finished=$st_fin"
    after_finish=$((after_finish + 1))
    echo "kill_resume: $what: the run had already finished; exit $rc"
  elif ((rc == 0)); then
    # The child finished before the signal took effect (the run is at its end).
    [[ $st_fin == true ]] || fail "$what: exit 0 but status.json says finished=$st_fin"
    after_finish=$((after_finish + 1))
    echo "kill_resume: $what: exit 0, the run had already finished (signal sent: $sent)"
  elif [[ $sig == KILL ]]; then
    ((rc == 137)) || { tail -n 20 "$LAST_OUT.err" >&2; fail "$what: exit status $rc, expected 137 (killed)"; }
    kills=$((kills + 1))
    echo "kill_resume: $what: killed; newest checkpoint at step $st_step ($st_stage)"
  else
    ((rc == 3)) || { tail -n 20 "$LAST_OUT.err" >&2; fail "$what: exit status $rc after SIGTERM, expected 3"; }
    grep -q 'interrupted by signal 15' "$INT/run.log" || fail "$what: run.log does not record the interruption"
    terms=$((terms + 1))
    echo "kill_resume: $what: exit 3; checkpoint at step $st_step ($st_stage)"
  fi
  threads_used+="$threads "
  mode=resume
  threads=$(threads_for_resume)
done

# --- 3. resume to the end ---------------------------------------------------------------------
launch resume "$threads"
rc=0
wait "$CHILD" 2>/dev/null || rc=$?
CHILD=""
((rc == 0)) || { tail -n 20 "$LAST_OUT.err" >&2; fail "final resume (--threads $threads) exited with status $rc"; }
threads_used+="$threads "
[[ $(status_field "$INT" finished) == true ]] || fail "the interrupted run is not finished after the final resume"
echo "kill_resume: final resume --threads $threads: finished at step $(status_field "$INT" step)"

# A kill while the run is already finished (resume rewrites run.ini, and the trajectory index if it
# lacks a sealed segment, before it sees that there is nothing left to do) must leave it intact.
for k in 1 2; do
  launch resume 1
  rand_between 0 150
  sleep_ms "$REPLY"
  kill -KILL "$CHILD" 2>/dev/null || true
  rc=0
  wait "$CHILD" 2>/dev/null || rc=$?
  CHILD=""
  ((rc == 0 || rc == 137)) || fail "kill of a resume of the finished run after $REPLY ms: exit status $rc"
  echo "kill_resume: kill of a resume of the finished run after $REPLY ms: exit $rc"
done
launch resume 2
rc=0
wait "$CHILD" 2>/dev/null || rc=$?
CHILD=""
((rc == 0)) || { tail -n 20 "$LAST_OUT.err" >&2; fail "resume of the finished run exited with status $rc"; }
grep -q 'already finished' "$LAST_OUT.err" || fail "resume of the finished run did not say it was already finished"

# --- 4. checks --------------------------------------------------------------------------------
((kills >= KILLS && terms >= TERMS)) ||
  echo "kill_resume: WARNING: the run finished early: only $kills SIGKILLs and $terms SIGTERMs took effect" \
    "($after_finish signals landed after the end); the delays are too long for this machine"

"$PYTHON" "$HERE/compare_trajectories.py" "$REF" "$INT" || fail "the interrupted run's trajectory differs from the reference"

# The summary (stdout of the reference run; stdout of the last resume, which found the run
# finished) comes from the trajectory and must agree.
cmp -s "$LOGS/ref.out" "$LAST_OUT.out" || fail "the summaries differ:
$(diff "$LOGS/ref.out" "$LAST_OUT.out" || true)"
# The energy totals are restart state too: the final log lines must agree. A kill after the last
# checkpoint but before these lines leaves none; the resumes that find the run finished (above)
# write them again, from the checkpoint. (A grep that finds no line: `|| true`, or pipefail and
# set -e would end the script silently.)
for key in 'energy since start' 'summary'; do
  a=$({ grep "] $key" "$REF/run.log" || true; } | tail -n 1 | cut -d']' -f2-)
  b=$({ grep "] $key" "$INT/run.log" || true; } | tail -n 1 | cut -d']' -f2-)
  [[ -n $a ]] || fail "the reference run.log has no '$key' line"
  if [[ -z $b ]]; then
    fail "the interrupted run.log has no '$key' line, though runs that found it finished followed"
  elif [[ $a != "$b" ]]; then
    fail "run.log '$key' differs:
  reference:   $a
  interrupted: $b"
  fi
done

discarded=$(grep -c 'written after the checkpoint)' "$INT/run.log" || true)
if ((discarded == 0)); then
  echo "kill_resume: WARNING: no kill left an unsealed segment to discard (run.log never says" \
    "'discarded segment ... (written after the checkpoint)'); the kills missed the production stage"
else
  echo "kill_resume: $discarded segment(s) written after a checkpoint discarded over the kills"
fi

ref_segments=$(ls "$REF/segments" | wc -l)
int_segments=$(ls "$INT/segments" | wc -l)
[[ ${KILL_RESUME_KEEP:-0} == 1 ]] || rm -rf "$REF" "$INT" # a few hundred MB; logs stay

echo "kill_resume: kills=$kills terms=$terms resumes=$resumes seed=$SEED threads=[${threads_used% }]" \
  "segments: ref $ref_segments, interrupted $int_segments; trajectories identical"
