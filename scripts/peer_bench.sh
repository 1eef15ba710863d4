#!/usr/bin/env bash
# Issue 5's reference point measured on this machine: the signal3 box in fruitdem (event log on
# and off), LIGGGHTS 3.8 and LAMMPS (Debian's `liggghts` and `lammps` packages), one core each,
# 10 simulated minutes of shaking at dt = 1e-4 s, run in turn (ROUNDS times), then the mean
# number of open contacts of each over DIAG_S simulated seconds of shaking. The peers' inputs
# and what they model are in scripts/peers/ (one comment block at the top of each).
#
#   scripts/peer_bench.sh [OUT_DIR]            (default /tmp/fruitdem-peers)
#
# Environment: ROUNDS (default 2); SHAKE_S (default 600) simulated seconds of shaking of the
# timed runs; DIAG_S (default 20) of the contact counts; PYTHON: a python with mcap and
# mcap-protobuf-support (default: a venv in OUT_DIR/venv from tests/python/requirements.txt);
# CARGO_TARGET_DIR as for cargo. A peer that is not installed is skipped with the command that
# installs it (`apt-get install liggghts lammps`; both are MPI programs, and as root Open MPI
# wants OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1, which this script sets).
#
# Wall and CPU times come from /usr/bin/time (Debian's `time` package) around the whole
# program; fruitdem's include its settling (until the apples are still, ~1.3 s simulated), the
# peers' their 1 s of settling.
set -euo pipefail
cd "$(dirname "$0")/.."
REPO=$PWD
OUT=${1:-/tmp/fruitdem-peers}
ROUNDS=${ROUNDS:-2}
SHAKE_S=${SHAKE_S:-600}
DIAG_S=${DIAG_S:-20}
mkdir -p "$OUT"
[ -x /usr/bin/time ] || { echo "peer_bench.sh needs /usr/bin/time: apt-get install time" >&2; exit 1; }
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
TARGET=${CARGO_TARGET_DIR:-target}
case $TARGET in /*) ;; *) TARGET=$REPO/$TARGET ;; esac
cargo build --release -q -p fruitdem-sim
SIM="$TARGET/release/fruitdem-sim"
# shellcheck source=scripts/mcap_python.sh
. scripts/mcap_python.sh
mcap_python "$OUT"
steps() { python3 -c "print(round($1 / 1e-4))"; }
SHAKE_STEPS=$(steps "$SHAKE_S")
DIAG_STEPS=$(steps "$DIAG_S")

peers=()
if command -v liggghts >/dev/null; then peers+=(liggghts); else
  echo "# liggghts not found: skipped (install: apt-get install liggghts)"; fi
if command -v lmp >/dev/null; then peers+=(lammps); else
  echo "# lmp not found: skipped (install: apt-get install lammps)"; fi

echo "# machine: $(nproc) cores, $(lscpu | sed -n 's/^Model name: *//p'), load average: $(cut -d' ' -f1-3 /proc/loadavg)"
echo "# commit: $(git rev-parse --short HEAD); $SHAKE_S s of shaking ($SHAKE_STEPS steps), $ROUNDS rounds"
timed() { # label, command...: prints "label wall_s user_s sys_s"; stops the script on failure
  local label=$1; shift
  if ! /usr/bin/time -o "$OUT/time.txt" -f "%e %U %S" "$@" >/dev/null 2>"$OUT/err.txt"; then
    echo "$label failed: $*" >&2; cat "$OUT/err.txt" >&2; exit 1
  fi
  echo "$label $(cat "$OUT/time.txt")"
}
peer_cmd() { # name: the command that runs the peer's input, from scripts/peers
  case $1 in
    liggghts) echo "env -C scripts/peers liggghts -in liggghts_signal3.in -log none" ;;
    lammps) echo "env -C scripts/peers lmp -in lammps_signal3.in -log none" ;;
  esac
}
echo "## times: what wall_s user_s sys_s"
for r in $(seq 1 "$ROUNDS"); do
  timed "fruitdem_log" "$SIM" --preset signal3 --duration-s "$SHAKE_S" --out "$OUT/signal3.mcap" --force --quiet
  timed "fruitdem_no_log" "$SIM" --preset signal3 --duration-s "$SHAKE_S" --no-log --quiet
  for p in "${peers[@]}"; do
    # $(peer_cmd) unquoted: the command is split into its words on purpose
    timed "$p" $(peer_cmd "$p") -var shake_steps "$SHAKE_STEPS"
  done
done

echo "## mean open contacts over $DIAG_S s of shaking (apple-apple, apple-wall)"
"$SIM" --preset signal3 --duration-s "$DIAG_S" --out "$OUT/diag.mcap" --force --quiet
"$PYTHON" scripts/contact_stats.py "$OUT/diag.mcap" | python3 -c '
import json, sys
d = json.load(sys.stdin)
print("fruitdem %.1f %.1f (contacts with a wall)" % (d["shaking_mean_open_apple_apple"], d["shaking_mean_open_apple_wall"]))'
for p in "${peers[@]}"; do
  # thermo columns: step atoms ke 2*apple-apple apples-on-a-wall, every 5000 steps; the
  # samples of the shaking run (after the settling step 10000) are averaged.
  $(peer_cmd "$p") -var shake_steps "$DIAG_STEPS" -var diag 1 | awk -v p="$p" '
    $2 == 83 && $1 ~ /^[0-9]+$/ { if (seen[$1]++ == 0 && $1 > 10000) { s += $4; w += $5; n++ } }
    END { if (n == 0) { print p ": no thermo lines"; exit 1 }
          printf "%s %.1f %.1f (apples touching a wall)\n", p, s / n / 2, w / n }'
done
