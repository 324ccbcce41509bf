#!/usr/bin/env bash
# The committed results of a campaign (data/results/quick) stay reproducible: everything
# `analyze report` writes is rebuilt from the committed summary.json alone and must equal the
# committed files byte for byte - Tables I and II (md, csv, tex), exponents (txt, json), phase
# boundary, filter, per-run and collapse fits, summaries, index.md, provenance.md, the plot data
# (.dat) and plots.gp. `analyze table` (md, csv, tex; --which 1 and 2), `analyze exponents`
# (txt, json) and `analyze phase` are also run on their own and compared.
#
# Exceptions, and only these: the line "Made by granflow analyze VERSION" in index.md and
# provenance.md (the version of the analyze that ran, on purpose), and the PNGs (gnuplot/cairo
# builds differ between machines; a differing PNG is reported, not failed). Extra committed files
# that the report does not write (checks.py, checks.txt) are ignored.
#
# Then it checks that it can fail: a copy with one value of summary.json changed, and a copy with
# one committed table changed, must both be reported as different.
#
# Usage: check_report.sh ANALYZE_BINARY RESULTS_DIR WORKDIR   (WORKDIR is replaced)
# When the analysis changes on purpose, regenerate the folder (docs/RESULTS.md, "Reproducing").
set -euo pipefail
if [[ $# -ne 3 ]]; then
  echo "usage: $0 ANALYZE_BINARY RESULTS_DIR WORKDIR" >&2
  exit 2
fi
ANALYZE=$1
RESULTS=$(cd "$2" && pwd)
WORK=$3
rm -rf "$WORK"
mkdir -p "$WORK"

strip_version() { sed -E 's/^Made by granflow analyze .*$/Made by granflow analyze (version removed)/' "$1"; }

# compare DIR OUT: rebuild from DIR/summary.json into OUT, print each difference; 0 when equal.
compare() {
  local dir=$1 out=$2 bad=0 f rel fmt which
  rm -rf "$out"
  mkdir -p "$out/single"
  if ! "$ANALYZE" report "$dir/summary.json" --out "$out/report" >"$out/report.log" 2>&1; then
    cat "$out/report.log" >&2
    echo "analyze report on $dir/summary.json failed" >&2
    return 1
  fi
  while IFS= read -r f; do
    rel=${f#"$out/report/"}
    if [[ ! -e "$dir/$rel" ]]; then
      echo "DIFFERENT: $rel is written by analyze report but not committed" >&2
      bad=1
    elif [[ $rel == *.png ]]; then
      cmp -s "$f" "$dir/$rel" || echo "note: $rel differs (PNG, not compared: gnuplot/cairo build)" >&2
    elif [[ $rel == index.md || $rel == provenance.md ]]; then
      if ! diff -u <(strip_version "$dir/$rel") <(strip_version "$f") >&2; then
        echo "DIFFERENT: $rel (committed vs rebuilt, version line ignored)" >&2
        bad=1
      fi
    elif ! cmp -s "$dir/$rel" "$f"; then
      diff -u "$dir/$rel" "$f" | head -n 40 >&2 || true
      echo "DIFFERENT: $rel (committed vs rebuilt)" >&2
      bad=1
    fi
  done < <(find "$out/report" -type f | sort)
  # The subcommands on their own (the README's `analyze table summaries.json --format md`).
  for fmt in md csv tex; do
    for which in 1 2; do
      "$ANALYZE" table "$dir/summary.json" --format "$fmt" --which "$which" --out "$out/single/table$which.$fmt"
      if ! cmp -s "$dir/table$which.$fmt" "$out/single/table$which.$fmt"; then
        diff -u "$dir/table$which.$fmt" "$out/single/table$which.$fmt" | head -n 40 >&2 || true
        echo "DIFFERENT: analyze table --format $fmt --which $which vs table$which.$fmt" >&2
        bad=1
      fi
    done
  done
  "$ANALYZE" exponents "$dir/summary.json" --out "$out/single/exponents.txt"
  "$ANALYZE" exponents "$dir/summary.json" --json --out "$out/single/exponents.json"
  "$ANALYZE" phase "$dir/summary.json" --out "$out/single/phase.txt"
  for rel in exponents.txt exponents.json phase.txt; do
    if ! cmp -s "$dir/$rel" "$out/single/$rel"; then
      diff -u "$dir/$rel" "$out/single/$rel" | head -n 40 >&2 || true
      echo "DIFFERENT: analyze ${rel%%.*} vs $rel" >&2
      bad=1
    fi
  done
  return $bad
}

echo "== rebuilding $RESULTS from its summary.json"
if ! compare "$RESULTS" "$WORK/committed"; then
  echo "FAIL: the committed results are not what the current analyze makes of the committed summary.json" >&2
  exit 1
fi
echo "ok: every file equals its rebuilt version"

# The comparison must be able to fail.
echo "== self-check: perturbed copies must be reported as different"
cp -r "$RESULTS" "$WORK/perturbed-summary"
# The lever of the first mu_p = 0.3 row is changed by 10 % (keys are sorted, so "lever" comes
# before "mu_p" in a row): b of Table I's sliding row must change.
first=$(awk '/^ *"lever": [0-9]/ { l = NR } /^ *"mu_p": 0\.3,/ { print l; exit }' "$WORK/perturbed-summary/summary.json")
[[ -n $first ]] || { echo "FAIL: no mu_p = 0.3 row with a lever in summary.json" >&2; exit 1; }
old=$(sed -n "${first}p" "$WORK/perturbed-summary/summary.json" | sed -E 's/.*"lever": ([0-9.eE+-]+).*/\1/')
new=$(awk -v x="$old" 'BEGIN { printf "%.17g", 1.1 * x }')
sed -i -E "${first}s/\"lever\": [0-9.eE+-]+/\"lever\": $new/" "$WORK/perturbed-summary/summary.json"
grep -q "\"lever\": $new" "$WORK/perturbed-summary/summary.json" || { echo "FAIL: could not perturb summary.json" >&2; exit 1; }
if compare "$WORK/perturbed-summary" "$WORK/out-summary" 2>"$WORK/perturbed-summary.log"; then
  echo "FAIL: a summary.json with lever $old -> $new was not reported as different" >&2
  exit 1
fi
grep -q "DIFFERENT: table1.md" "$WORK/perturbed-summary.log" &&
  grep -q "DIFFERENT: analyze table --format tex --which 1" "$WORK/perturbed-summary.log" ||
  { echo "FAIL: lever $old -> $new did not change Table I" >&2; cat "$WORK/perturbed-summary.log" >&2; exit 1; }
echo "ok: lever $old -> $new in summary.json is reported ($(grep -c '^DIFFERENT' "$WORK/perturbed-summary.log") differences)"

cp -r "$RESULTS" "$WORK/perturbed-table"
sed -i '2s/$/ /' "$WORK/perturbed-table/table1.csv"   # a trailing blank on the first row
if compare "$WORK/perturbed-table" "$WORK/out-table" 2>"$WORK/perturbed-table.log"; then
  echo "FAIL: an edited table1.csv was not reported as different" >&2
  exit 1
fi
grep -q "DIFFERENT: table1.csv" "$WORK/perturbed-table.log" ||
  { echo "FAIL: the edit of table1.csv was not named" >&2; cat "$WORK/perturbed-table.log" >&2; exit 1; }
echo "ok: an edited table1.csv is reported"
rm -rf "$WORK"
echo "PASS"
