#!/usr/bin/env bash
# The demo of the live rig (the README's main command, `make demo`).
#
# On the Table 1 rig with the paper's 7 um index error on gear 1 (config/scenarios/
# index_error_gear1.yaml), for 20 s of simulated time at wall-clock speed:
#   1. `gear-rig run` starts the simulator, the analysis node and the bag recorder as three
#      processes, prints every live diagnosis, and through the simulator's parameter service
#      tries an out-of-range torque at t = 5 s (rejected, with the reason; the stream goes on)
#      and raises the torque from 20 to 80 N m at t = 10 s;
#   2. `gear-analysis diagnose` gives the offline verdict of the recorded bag (same core);
#   3. `gear-analysis report` writes the report figures.
# Outputs go to demo_output/ (DEMO_DIR): rig_bag/ (MCAP), diagnosis.json, report/, logs/.
# Wall time: about 20 s of streaming plus start-up, diagnosis and figures (one to two minutes).
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${GEAR_VENV:-$ROOT/.venv}"
PY="$VENV/bin/python"
OUT="${DEMO_DIR:-$ROOT/demo_output}"
DURATION_S="${DEMO_DURATION_S:-20}"
RTF="${DEMO_REAL_TIME_FACTOR:-1}"
CONFIG="$ROOT/config/scenarios/index_error_gear1.yaml"

cd "$ROOT"
# Works from the installed console scripts and from a plain checkout alike.
export PYTHONPATH="$ROOT/src/gear_rig:$ROOT/src/gear_sim:$ROOT/src/gear_analysis${PYTHONPATH:+:$PYTHONPATH}"
# Keep the demo's DDS traffic on this host and off the default domain.
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$(( 1 + $$ % 232 ))}"

mkdir -p "$OUT"
BAG="$OUT/rig_bag"
if [ -e "$BAG" ]; then
    echo "demo: removing the previous bag $BAG"
    rm -rf "$BAG"
fi

echo "== 1. live rig: $DURATION_S s simulated at real_time_factor $RTF, recording $BAG"
half=$(awk -v d="$DURATION_S" 'BEGIN { print d / 2 }')
quarter=$(awk -v d="$DURATION_S" 'BEGIN { print d / 4 }')
"$PY" -m gear_rig.launcher run "$CONFIG" --duration "$DURATION_S" --real-time-factor "$RTF" \
    --record "$BAG" --log-dir "$OUT/logs" \
    --at "$quarter:operating.output_torque_n_m=5000" --at "$half:operating.output_torque_n_m=80"

echo
echo "== 2. offline diagnosis of the recorded bag (gear-analysis diagnose)"
"$PY" -m gear_analysis diagnose "$BAG"
"$PY" -m gear_analysis diagnose "$BAG" --json > "$OUT/diagnosis.json"
echo "(JSON: $OUT/diagnosis.json)"

echo
echo "== 3. report figures (gear-analysis report)"
"$PY" -m gear_analysis report "$BAG" --output "$OUT/report"
echo
echo "demo: done. Bag: $BAG  Report: $OUT/report  Node logs: $OUT/logs"
