#!/usr/bin/env bash
# Issue 5's reference point measured on this machine: the signal3 box in fruitdem (event log on
# and off), LIGGGHTS 3.8 and LAMMPS (Debian's `liggghts` and `lammps` packages), one core each,
# 10 simulated minutes of shaking at dt = 1e-4 s, run in turn (ROUNDS times), then the mean
# number of open contacts of each over DIAG_S simulated seconds of shaking. The peers' inputs
# and what they model are in scripts/peers/ (one comment block at the top of each). All three
# start from the same apples: fruitdem's fill of the preset (radii and positions at t = 0),
# which scripts/peers/fill_from_log.py writes out for the peers, with the box's size and
# fruitdem's settling time.
#
#   scripts/peer_bench.sh [OUT_DIR]            (default /tmp/fruitdem-peers)
#   PRESET=bulk_bin RANKS=2 SHAKE_S=10 ROUNDS=1 scripts/peer_bench.sh /tmp/peers-bulk
#
# Environment: PRESET (default signal3; any preset with an open box and a vertical sine drive:
# signal1, signal2, signal3, bulk_bin; the peers get its box, dt and drive); RANKS (default 1): MPI ranks of each peer
# (`mpirun -np RANKS`); fruitdem's timed runs get as many threads (`--threads RANKS`; its step
# is serial below 1,000 apples whatever the count);
# ROUNDS (default 2); SHAKE_S (default 600) simulated seconds of shaking of the
# timed runs; DIAG_S (default 20) of the contact counts; PYTHON: a python with mcap and
# mcap-protobuf-support (default: a venv in OUT_DIR/venv from tests/python/requirements.txt);
# CARGO_TARGET_DIR as for cargo. A peer that is not installed is skipped with the command that
# installs it (`apt-get install liggghts lammps`; both are MPI programs, and as root Open MPI
# wants OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1, which this script sets).
#
# Wall and CPU times come from /usr/bin/time (Debian's `time` package) around the whole
# program; each includes the settling (fruitdem's until the apples are still: 1.28 s simulated
# for signal3 and bulk_bin; the peers settle as many steps). They go to OUT/times.txt too, and
# the script ends the timings with each peer's wall time over fruitdem's, round by round, and
# the median of those ratios: on a machine whose speed drifts between minutes, several short
# rounds (ROUNDS=5 SHAKE_S=60) give a steadier ratio than one long one.
set -euo pipefail
cd "$(dirname "$0")/.."
REPO=$PWD
OUT=${1:-/tmp/fruitdem-peers}
ROUNDS=${ROUNDS:-2}
SHAKE_S=${SHAKE_S:-600}
DIAG_S=${DIAG_S:-20}
PRESET=${PRESET:-signal3}
RANKS=${RANKS:-1}
mkdir -p "$OUT"
OUT=$(cd "$OUT" && pwd) # absolute: the peers run in scripts/peers
[ -x /usr/bin/time ] || { echo "peer_bench.sh needs /usr/bin/time: apt-get install time" >&2; exit 1; }
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
TARGET=${CARGO_TARGET_DIR:-target}
case $TARGET in /*) ;; *) TARGET=$REPO/$TARGET ;; esac
cargo build --release -q -p fruitdem-sim
SIM="$TARGET/release/fruitdem-sim"
# shellcheck source=scripts/mcap_python.sh
. scripts/mcap_python.sh
mcap_python "$OUT"

peers=()
if command -v liggghts >/dev/null; then peers+=(liggghts); else
  echo "# liggghts not found: skipped (install: apt-get install liggghts)"; fi
if command -v lmp >/dev/null; then peers+=(lammps); else
  echo "# lmp not found: skipped (install: apt-get install lammps)"; fi

echo "# machine: $(nproc) cores, $(lscpu | sed -n 's/^Model name: *//p'), load average: $(cut -d' ' -f1-3 /proc/loadavg)"
timed() { # label, command...: prints "label wall_s user_s sys_s"; stops the script on failure
  local label=$1; shift
  if ! /usr/bin/time -o "$OUT/time.txt" -f "%e %U %S" "$@" >/dev/null 2>"$OUT/err.txt"; then
    echo "$label failed: $*" >&2; cat "$OUT/err.txt" >&2; exit 1
  fi
  echo "$label $(cat "$OUT/time.txt")" | tee -a "$OUT/times.txt"
}
# The peers start from fruitdem's own fill (the radii and the positions at t = 0 of this
# commit's preset), so that all three shake the same random bed; the fill's first line gives
# the box, the settling steps, dt and the drive (`# fill_from_log: apples=N box_x=X ...`).
"$SIM" --preset "$PRESET" --duration-s 0.04 --out "$OUT/fill.mcap" --force --quiet
"$PYTHON" scripts/peers/fill_from_log.py "$OUT/fill.mcap" --stl "$OUT/box.stl" > "$OUT/fill.in"
fill_value() { sed -n "1s/.* $1=\([^ ]*\).*/\1/p" "$OUT/fill.in"; }
APPLES=$(fill_value apples)
SETTLE_STEPS=$(fill_value settle_steps)
DT=$(fill_value dt)
AMPLITUDE=$(fill_value amplitude)
PERIOD=$(fill_value period)
FILL_VARS=(-var fill "$OUT/fill.in" -var settle_steps "$SETTLE_STEPS" -var dt "$DT"
  -var box_x "$(fill_value box_x)" -var box_y "$(fill_value box_y)" -var box_z "$(fill_value box_z)"
  -var amplitude "$AMPLITUDE" -var period "$PERIOD")
steps() { python3 -c "print(round($1 / $DT))"; }
SHAKE_STEPS=$(steps "$SHAKE_S")
DIAG_STEPS=$(steps "$DIAG_S")
echo "# commit: $(git rev-parse --short HEAD); $SHAKE_S s of shaking ($SHAKE_STEPS steps), $ROUNDS rounds"
echo "# $PRESET: $APPLES apples, settling $SETTLE_STEPS steps of $DT s, drive amplitude $AMPLITUDE m, period $PERIOD s; peers on $RANKS MPI rank(s)"
peer_cmd() { # name: sets CMD to the command that runs the peer's input, from scripts/peers
  CMD=(env -C scripts/peers)
  if [ "$RANKS" -gt 1 ]; then CMD+=(mpirun -np "$RANKS"); fi
  case $1 in
    liggghts) CMD+=(liggghts -in liggghts_signal3.in -var box_stl "$OUT/box.stl") ;;
    lammps) CMD+=(lmp -in lammps_signal3.in) ;;
  esac
  CMD+=(-log none "${FILL_VARS[@]}")
}
echo "## times: what wall_s user_s sys_s"
: > "$OUT/times.txt"
for r in $(seq 1 "$ROUNDS"); do
  timed "fruitdem_log" "$SIM" --preset "$PRESET" --duration-s "$SHAKE_S" --threads "$RANKS" --out "$OUT/$PRESET.mcap" --force --quiet
  timed "fruitdem_no_log" "$SIM" --preset "$PRESET" --duration-s "$SHAKE_S" --threads "$RANKS" --no-log --quiet
  for p in "${peers[@]}"; do
    peer_cmd "$p"
    timed "$p" "${CMD[@]}" -var shake_steps "$SHAKE_STEPS"
  done
done

# Each round's runs follow one another within minutes, so a ratio of two runs of one round is
# less exposed to the machine's drift between rounds than a ratio of means; the median over
# the rounds is the figure to quote.
echo "## wall-time ratios, peer / fruitdem, per round and their median"
awk -v peers="${peers[*]}" '
  $1 == "fruitdem_log" { r++ } { t[r, $1] = $2 }
  END {
    n = split(peers, p, " ")
    for (k = 1; k <= n; k++) for (base = 1; base <= 2; base++) {
      b = base == 1 ? "fruitdem_log" : "fruitdem_no_log"
      line = ""; m = 0
      for (i = 1; i <= r; i++) if (t[i, b] > 0 && t[i, p[k]] > 0) {
        v[++m] = t[i, p[k]] / t[i, b]; line = line sprintf(" %.2f", v[m])
      }
      if (m == 0) continue
      for (i = 2; i <= m; i++) for (j = i; j > 1 && v[j - 1] > v[j]; j--) { x = v[j]; v[j] = v[j - 1]; v[j - 1] = x }
      med = m % 2 ? v[(m + 1) / 2] : (v[m / 2] + v[m / 2 + 1]) / 2
      printf "%s / %s:%s; median %.2f\n", p[k], b, line, med
    }
  }' "$OUT/times.txt"

echo "## mean open contacts over $DIAG_S s of shaking (apple-apple, apple-wall)"
"$SIM" --preset "$PRESET" --duration-s "$DIAG_S" --out "$OUT/diag.mcap" --force --quiet
"$PYTHON" scripts/contact_stats.py "$OUT/diag.mcap" | python3 -c '
import json, sys
d = json.load(sys.stdin)
print("fruitdem %.1f %.1f (contacts with a wall)" % (d["shaking_mean_open_apple_apple"], d["shaking_mean_open_apple_wall"]))'
for p in "${peers[@]}"; do
  # thermo columns: step atoms ke 2*apple-apple apples-on-a-wall, every 101 steps (prime to
  # the 2,500 steps of a drive period, so that the samples cover every phase; every 5,000
  # steps, two periods, samples one phase only); the samples of the shaking run (after the
  # settling) are averaged.
  peer_cmd "$p"
  "${CMD[@]}" -var shake_steps "$DIAG_STEPS" -var diag 1 | awk -v p="$p" -v n_apples="$APPLES" -v settle="$SETTLE_STEPS" '
    $2 == n_apples && $1 ~ /^[0-9]+$/ { if (seen[$1]++ == 0 && $1 > settle) { s += $4; w += $5; n++ } }
    END { if (n == 0) { print p ": no thermo lines"; exit 1 }
          printf "%s %.1f %.1f (apples touching a wall)\n", p, s / n / 2, w / n }'
done
