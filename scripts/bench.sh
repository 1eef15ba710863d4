#!/usr/bin/env bash
# Benchmarks recorded in BENCHMARKS.md (issues 3, 4, 5): log size per simulated minute for
# signal1/2/3 and the ratio to a full per-step dump, the 10-minute signal3 log, simulation speed
# with the log on vs off, and the analyser on the 10-minute log. Prints every figure.
#
#   scripts/bench.sh [OUT_DIR]        (default /tmp/fruitdem-bench)
#
# Environment: REPEATS (default 3) runs per speed figure; SPEED_DURATION_S (default 60) shaking
# time of the speed runs; SKIP_10MIN=1 skips the 10-minute run; SKIP_SIZE=1 skips (a) and the
# 10-minute run; PYTHON: a python with the mcap and mcap-protobuf-support packages (default:
# creates a venv in OUT_DIR/venv from tests/python/requirements.txt); CARGO_TARGET_DIR as for
# cargo.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-/tmp/fruitdem-bench}
REPEATS=${REPEATS:-3}
SPEED_DURATION_S=${SPEED_DURATION_S:-60}
mkdir -p "$OUT"
TARGET=${CARGO_TARGET_DIR:-target}
cargo build --release -q -p fruitdem-sim -p fruitdem-analyse
SIM="$TARGET/release/fruitdem-sim"
ANA="$TARGET/release/fruitdem-analyse"
# shellcheck source=scripts/mcap_python.sh
. scripts/mcap_python.sh
mcap_python "$OUT"

echo "# machine: $(nproc) cores, $(lscpu | sed -n 's/^Model name: *//p'), load average: $(cut -d' ' -f1-3 /proc/loadavg)"
echo "# commit: $(git rev-parse --short HEAD)"

now() { date +%s.%N; }
elapsed() { echo "$2 - $1" | bc -l; }

if [ "${SKIP_SIZE:-0}" != 1 ]; then
echo "## (a) log size, 60 s of shaking per preset"
for p in signal1 signal2 signal3; do
  "$SIM" --preset "$p" --duration-s 60 --out "$OUT/${p}_60s.mcap" --force --quiet
  "$PYTHON" scripts/contact_stats.py "$OUT/${p}_60s.mcap"
  "$SIM" --preset "$p" --duration-s 60 --out "$OUT/${p}_60s_v2.mcap" --force --quiet --log-format v2
  "$PYTHON" scripts/contact_stats.py "$OUT/${p}_60s_v2.mcap"
done
if [ "${SKIP_10MIN:-0}" != 1 ]; then
  echo "## (a) 10-minute signal3"
  t0=$(now)
  "$SIM" --preset signal3 --out "$OUT/signal3_10min.mcap" --force --quiet
  t1=$(now)
  echo "wall_s $(elapsed "$t0" "$t1") (load $(cut -d' ' -f1 /proc/loadavg))"
  "$PYTHON" scripts/contact_stats.py "$OUT/signal3_10min.mcap"
fi
fi

echo "## (b) speed, signal3, ${SPEED_DURATION_S} s shaking, log on vs --no-log, $REPEATS repeats each (alternating)"
# Wall time and CPU time (user + sys of all threads, simulation and writer) of each run.
cpu() { /usr/bin/time -f "%e %U %S" "$@" 2>&1 >/dev/null | tail -1; }
for i in $(seq 1 "$REPEATS"); do
  read -r on_w on_u on_s < <(cpu "$SIM" --preset signal3 --duration-s "$SPEED_DURATION_S" --out "$OUT/speed.mcap" --force --quiet)
  read -r off_w off_u off_s < <(cpu "$SIM" --preset signal3 --duration-s "$SPEED_DURATION_S" --no-log --quiet)
  echo "repeat $i: log_on wall_s $on_w cpu_s $(echo "$on_u + $on_s" | bc -l) | log_off wall_s $off_w cpu_s $(echo "$off_u + $off_s" | bc -l) | load $(cut -d' ' -f1 /proc/loadavg)"
done

if [ -f "$OUT/signal3_10min.mcap" ]; then
  echo "## (c) analyser, 10-minute signal3 log ($(stat -c %s "$OUT/signal3_10min.mcap") bytes)"
  for i in $(seq 1 "$REPEATS"); do
    t0=$(now)
    "$ANA" "$OUT/signal3_10min.mcap" --json --quiet > /dev/null
    t1=$(now)
    echo "repeat $i: analyse_s $(elapsed "$t0" "$t1")"
  done
fi
