#!/usr/bin/env bash
# The long fuzz profile (issue 8): N examples per target (default 10,000), the test process capped
# at 2 GB of address space, every example at 60 s; prints a table of outcomes per target.
#
#   N=10000 benchmarks/fuzz_long.sh            # from the repository root
#   N=500 TIMEOUT=300 benchmarks/fuzz_long.sh  # a shorter run
#
# tests/fuzz and tests/experiments/test_results_hostile.py run as two processes side by side
# (the latter writes its own report format, one JSON document). Exit status: pytest's (non-zero
# when a target has a defect), or 124 when TIMEOUT is reached.
set -u
cd "$(dirname "$0")/.."
N=${N:-10000}
TIMEOUT=${TIMEOUT:-1800}
OUT=${OUT:-$(mktemp -d)}
mkdir -p "$OUT"
rm -f "$OUT/fuzz.jsonl" "$OUT/results.json"
export ASF_FUZZ_EXAMPLES=$N ASF_FUZZ_LIMIT_MEMORY=1
start=$(date +%s)
ASF_FUZZ_REPORT="$OUT/fuzz.jsonl" timeout "$TIMEOUT" \
    python -m pytest tests/fuzz -q -p no:cacheprovider >"$OUT/fuzz.log" 2>&1 &
p1=$!
# test_results_hostile has no memory fixture of its own: cap it with ulimit (2 GB, in KiB)
( ulimit -v $((2 * 1024 * 1024)); ASF_FUZZ_REPORT="$OUT/results.json" timeout "$TIMEOUT" \
    python -m pytest tests/experiments/test_results_hostile.py -q -p no:cacheprovider ) \
    >"$OUT/results.log" 2>&1 &
p2=$!
wait $p1; s1=$?
wait $p2; s2=$?
end=$(date +%s)
tail -n 3 "$OUT/fuzz.log" "$OUT/results.log"
python - "$OUT" "$N" $((end - start)) <<'PY'
import json, sys
from pathlib import Path
out, n, secs = Path(sys.argv[1]), sys.argv[2], sys.argv[3]
rows = []
if (out / "fuzz.jsonl").exists():
    rows = [json.loads(line) for line in (out / "fuzz.jsonl").read_text().splitlines() if line]
if (out / "results.json").exists():
    counts = json.loads((out / "results.json").read_text())
    for kind in sorted({k.split(":")[0] for k in counts}):
        c = {k.split(": ", 1)[1]: v for k, v in counts.items() if k.startswith(kind + ":")}
        acc = c.get("accepted", 0)
        err = sum(v for k, v in c.items() if k != "accepted")
        rows.append({"target": f"read_results: {kind}", "examples": acc + err,
                     "accepted": acc, "error": err, "defect": 0, "seconds": None,
                     "kinds": c, "defects": []})
print(f"\nN={n} examples per target requested; wall time {secs} s; reports in {out}\n")
print("| target | examples | accepted | documented error | defect | seconds |")
print("|---|---:|---:|---:|---:|---:|")
for r in rows:
    print(f"| {r['target']} | {r['examples']} | {r['accepted']} | {r['error']} | "
          f"{r['defect']} | {r['seconds'] if r['seconds'] is not None else '-'} |")
for r in rows:
    for d in r["defects"]:
        print(f"\nDEFECT in {r['target']}: {d['error']}\n  input: {d['input']}\n{d['where']}")
PY
[ $s1 -ne 0 ] && exit $s1
exit $s2
