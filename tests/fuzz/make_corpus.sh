#!/usr/bin/env bash
# Regenerates the fixture run and the seed corpora of tests/fuzz from real files: a tiny run of
# the given `sim` (50 grains, I = 0.1, 10 frames and 10 samples, compressed segments; about a
# second), its `analyze summary` in JSON and CSV, and rows of data/test-summaries/summaries.json.
# Needs /usr/bin/python3 with h5py and h5repack (scripts/setup installs both).
#   tests/fuzz/make_corpus.sh build/sim/sim build/analyze/analyze
# The regression inputs (regressions/) are never touched. Commit what changes with the writer
# whose output it is.
set -euo pipefail
sim=$(realpath "$1")
analyze=$(realpath "$2")
here=$(cd "$(dirname "$0")" && pwd)
repo=$(cd "$here/../.." && pwd)
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

tiny=(--grains 50 --inertial-number 0.1 --pre-strain 0 --production-strain 0.02 --sample-strain 0.002
      --frame-strain 0.002 --threads 1)
"$sim" run --out "$work/run" "${tiny[@]}" --compress-trajectory 1 > /dev/null 2> "$work/run.err"
"$sim" run --out "$work/plain" "${tiny[@]}" > /dev/null 2> "$work/plain.err"

# The fixture: the files a reader finds beside the one being fuzzed.
rm -rf "$here/fixtures/run"
mkdir -p "$here/fixtures/run/segments"
cp "$work/run/run.ini" "$work/run/status.json" "$work/run/trajectory.h5" "$here/fixtures/run/"
cp "$work/run/segments/segment-000000.h5" "$here/fixtures/run/segments/"

seed() {  # seed TARGET NAME SOURCE
  mkdir -p "$here/corpus/$1"
  cp "$3" "$here/corpus/$1/$2"
}
for t in fuzz_ini fuzz_campaign_ini fuzz_checkpoint fuzz_trajectory fuzz_segment fuzz_observables fuzz_status_json \
         fuzz_summary_json fuzz_summary_csv; do
  rm -rf "$here/corpus/$t"
done

seed fuzz_ini run.ini "$work/run/run.ini"
printf '# comments, spaces, auto values and a CRLF line\nmu-p = 0\r\n  grains=100\npre-strain = auto\nframe-strain = auto\nseed = 18446744073709551615\nthreads = 2\n' > "$work/other.ini"
seed fuzz_ini other.ini "$work/other.ini"
for c in "$repo"/data/campaigns/*.ini; do seed fuzz_campaign_ini "$(basename "$c")" "$c"; done

seed fuzz_checkpoint checkpoint.h5 "$work/run/checkpoints/checkpoint.h5"

seed fuzz_trajectory trajectory.h5 "$work/run/trajectory.h5"
# The same data in one self-contained file (plain datasets instead of virtual ones).
/usr/bin/python3 - "$work/run/trajectory.h5" "$work/flat.h5" <<'EOF'
import sys, h5py
src, dst = h5py.File(sys.argv[1], "r"), h5py.File(sys.argv[2], "w", libver=("v110", "v110"))
first = {}  # object address -> the first path it was copied to (hard links stay hard links)
def copy_attrs(s, d):
    for k in s.attrs:
        d.attrs.create(k, s.attrs[k], dtype=s.attrs.get_id(k).dtype)
def walk(group, path):
    for key in group:
        name = f"{path}/{key}"
        obj = group[key]
        addr = h5py.h5o.get_info(obj.id).addr
        if addr in first:
            dst[name] = dst[first[addr]]
            continue
        first[addr] = name
        if isinstance(obj, h5py.Dataset):
            copy_attrs(obj, dst.create_dataset(name, data=obj[()], dtype=obj.dtype))
        else:
            copy_attrs(obj, dst.create_group(name))
            walk(obj, name)
copy_attrs(src, dst)
walk(src, "")
EOF
seed fuzz_trajectory flat.h5 "$work/flat.h5"

seed fuzz_segment segment-deflate.h5 "$work/run/segments/segment-000000.h5"
# Unfiltered, and contiguous rather than chunked (h5repack): the same datasets in another layout,
# a tenth of the size of the writer's own unfiltered file (whose 1-D chunks are mostly empty).
h5repack -f NONE -l CONTI --low=2 --high=2 "$work/plain/segments/segment-000000.h5" "$work/contiguous.h5"
seed fuzz_segment segment-contiguous.h5 "$work/contiguous.h5"
seed fuzz_observables segment.h5 "$work/run/segments/segment-000000.h5"
seed fuzz_observables flat.h5 "$work/flat.h5"

seed fuzz_status_json finished.json "$work/run/status.json"
cat > "$work/running.json" <<'EOF'
{
  "eta_seconds": 12.5,
  "finished": false,
  "frames": 4,
  "last_checkpoint": "2026-12-14 19:55:10 (step 20000, production)",
  "pid": 1,
  "sealed_samples": 4,
  "stage": "production",
  "step": 30000,
  "steps_per_second": 62500.4,
  "strain": 0.012,
  "updated": "2026-12-14 19:55:10"
}
EOF
seed fuzz_status_json running.json "$work/running.json"

"$analyze" summary "$work/run" --json > "$work/run-summary.json"
"$analyze" summary "$work/run" --csv > "$work/run-summary.csv"
seed fuzz_summary_json run.json "$work/run-summary.json"
seed fuzz_summary_csv run.csv "$work/run-summary.csv"
# Three synthetic rows of the table test (correlation curves, fits, two mu_p values).
/usr/bin/python3 - "$repo/data/test-summaries/summaries.json" "$work/rows.json" <<'EOF'
import json, sys
rows = json.load(open(sys.argv[1]))
rows = rows["runs"] if isinstance(rows, dict) else rows
json.dump([rows[0], rows[1], rows[-1]], open(sys.argv[2], "w"), indent=1)
EOF
seed fuzz_summary_json synthetic.json "$work/rows.json"
"$analyze" summary "$work/rows.json" --csv > "$work/rows.csv"
seed fuzz_summary_csv synthetic.csv "$work/rows.csv"

du -ab "$here/fixtures" "$here/corpus" | sort -k2
