#!/usr/bin/env bash
# Every study of studies/, one after the other: the sweep, its report, then the table scripts and
# the figure; prints each command's wall time. From the repository root:
#     bash studies/run_all.sh [WORKERS]        (default 2)
# Sweep folders go to sweeps/ (git-ignored); running again resumes (finished runs are kept).
set -euo pipefail
cd "$(dirname "$0")/.."
W=${1:-2}
STUDIES=(
  detector/named detector/heldout detector/sensitivity detector/signals detector/plateau
  region/acceptance region/options region/window region/wscale region/contraction
  agentwise/measurements peers/compare
)
timed() { local t0=$SECONDS; "$@"; echo "[$(( SECONDS - t0 )) s] $*" >&2; }
for s in "${STUDIES[@]}"; do
  out=sweeps/${s//\//-}
  timed asf sweep "studies/$s.toml" --out "$out" --workers "$W" -q
  timed asf report "$out" > /dev/null
done
timed python studies/detector/tables.py > sweeps/detector-tables.md
timed python studies/detector/plot_signals.py
timed python studies/detector/plot_plateau.py
timed python studies/detector/window.py --moonshot --workers "$W" > sweeps/detector-window.md
timed python studies/region/tables.py > sweeps/region-tables.md
timed python studies/agentwise/tables.py > sweeps/agentwise-tables.md
timed python studies/peers/tables.py > sweeps/peers-tables.md
