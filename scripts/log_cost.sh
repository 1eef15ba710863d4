#!/usr/bin/env bash
# What the event log costs a run (issue 5's goal: at most 5 % against --no-log), by log format:
# rounds of the same run with --no-log, the default v1 log and --log-format v2 --zstd-level 1,
# in an order that rotates from round to round (the host's speed drifts between minutes, so
# only runs of the same round compare). Prints, per run, the wall and CPU time (user + sys of
# every thread), the log writer thread's own CPU time and the steps that ran on one thread
# during the writer's turns, what those turns cost the run measured within the run (the
# summary's `turn cost`: the turn steps' extra time over parallel steps of the same run, as a
# percentage of the shaking's steps), the time per parallel step of the shaking (the
# summary's `turn cost` or `step time` line: how fast the host ran each run, since the log
# does not slow the parallel steps down), and the wall-time ratio to the round's --no-log run,
# as measured and as it would be at an equal time per parallel step (each wall time over its
# run's time per parallel step); then the median measured ratio of each format. The turn
# cost is the steadier figure: the measured wall-time ratio also carries the host's drift
# between the two runs (BENCHMARKS.md Sessions 29-30), and the ratio at an equal time per
# parallel step leaves out the settling's steps, which only long runs make negligible.
#
#   scripts/log_cost.sh [OUT_DIR]        (default /tmp/fruitdem-log-cost)
#
# Environment: PRESET (default bulk_bin), DURATION_S (default 20, shaking after the settling),
# ROUNDS (default 3), EXTRA (more flags for every run, e.g. "--threads 1"), SIM (the binary;
# default: built here with cargo, CARGO_TARGET_DIR as for cargo).
# Short runs understate the cost of the shaking: the event rate of bulk_bin grows over its
# first minutes of shaking (BENCHMARKS.md Sessions 28-29: the v1 log's turns cost 12.8-15.1 %
# over 120 s of shaking and 16.4 % over a whole run, the writer's CPU per step grows from
# 25-43 us in the first 10 s to 52 us), so use DURATION_S=120 or more for that.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-/tmp/fruitdem-log-cost}
PRESET=${PRESET:-bulk_bin}
DURATION_S=${DURATION_S:-20}
ROUNDS=${ROUNDS:-3}
EXTRA=${EXTRA:-}
mkdir -p "$OUT"
if [ -z "${SIM:-}" ]; then
  cargo build --release -q -p fruitdem-sim
  SIM="${CARGO_TARGET_DIR:-target}/release/fruitdem-sim"
fi

echo "# machine: $(nproc) cores, $(lscpu | sed -n 's/^Model name: *//p'), load average: $(cut -d' ' -f1-3 /proc/loadavg)"
echo "# commit: $(git rev-parse --short HEAD 2>/dev/null || echo unknown); $PRESET, $DURATION_S s of shaking, $ROUNDS rounds, extra flags: ${EXTRA:-none}"

names=(no-log v1 v2-zstd1)
flags=("--no-log" "--out $OUT/log.mcap --force" "--out $OUT/log.mcap --force --log-format v2 --zstd-level 1")
declare -A ratios
for r in $(seq 1 "$ROUNDS"); do
  declare -A wall=() par_us=()
  for k in 0 1 2; do
    i=$(( (k + r - 1) % 3 ))
    # shellcheck disable=SC2086 # the flags are words on purpose
    /usr/bin/time -f "time %e %U %S %M" -o "$OUT/time.txt" \
      "$SIM" --preset "$PRESET" --duration-s "$DURATION_S" --progress-every-s 1e9 \
      ${flags[$i]} $EXTRA 2> "$OUT/summary.txt" > /dev/null
    read -r _ w u s m < "$OUT/time.txt"
    writer=$(sed -n 's/^writer *\([0-9.]*\) s of CPU.*/\1/p' "$OUT/summary.txt")
    turns=$(sed -n 's/^writer turns *\([0-9]*\) of.*/\1/p' "$OUT/summary.txt")
    cost=$(sed -n 's/^turn cost *-\?[0-9.]* s (\(-\?[0-9.]*\) %.*/\1/p' "$OUT/summary.txt")
    par=$(sed -n 's/^\(turn cost\|step time\) .* in parallel at \([0-9.]*\) µs.*/\2/p' "$OUT/summary.txt")
    wall[$i]=$w
    par_us[$i]=${par:-}
    printf 'round %s %-9s wall_s %7.2f cpu_s %7.2f writer_cpu_s %6s turn_steps %8s turn_cost_pct %5s parallel_step_us %6s peak_rss_mb %6.1f\n' \
      "$r" "${names[$i]}" "$w" "$(echo "$u + $s" | bc -l)" "${writer:--}" "${turns:-0}" \
      "${cost:--}" "${par:--}" "$(echo "$m / 1024" | bc -l)"
  done
  for i in 1 2; do
    q=$(echo "${wall[$i]} / ${wall[0]}" | bc -l)
    ratios[$i]="${ratios[$i]:-} $q"
    printf 'round %s %-9s ratio to --no-log %.3f' "$r" "${names[$i]}" "$q"
    if [ -n "${par_us[$i]}" ] && [ -n "${par_us[0]}" ]; then
      # Each wall time over its own time per parallel step: the ratio the two runs would
      # have had at the same speed of the host (the log does not slow the parallel steps
      # down, Session 29; it adds the turns' cost).
      printf ', at equal time per parallel step %.3f' \
        "$(echo "(${wall[$i]} / ${par_us[$i]}) / (${wall[0]} / ${par_us[0]})" | bc -l)"
    fi
    printf '\n'
  done
  unset wall par_us
done
rm -f "$OUT/log.mcap"
for i in 1 2; do
  # shellcheck disable=SC2086
  med=$(printf '%s\n' ${ratios[$i]} | sort -g | awk '{a[NR]=$1} END {print (NR % 2) ? a[(NR+1)/2] : (a[NR/2] + a[NR/2+1]) / 2}')
  printf 'median %-9s ratio to --no-log %.3f (%s rounds)\n' "${names[$i]}" "$med" "$ROUNDS"
done
