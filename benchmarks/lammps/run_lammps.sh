#!/usr/bin/env bash
# Run the Piekutowski shot in LAMMPS (MACHDYN / SMD total-Lagrangian SPH) and time it.
#
#   benchmarks/lammps/run_lammps.sh [--spacing MM] [--end-time US] [--np N] [--log FILE]
#
# Creates benchmarks/.venv-lammps (PyPI wheel lammps[mpi], MPICH from PyPI) if missing,
# writes the input with make_input.py into benchmarks/lammps/out/, runs `mpirun -n N lmp`
# there under /usr/bin/time -v, and checks LAMMPS's particle count against make_input.py's.
# Defaults: spacing 0.4 mm, end time 8 us after first contact, 2 ranks, log benchmarks/lammps/last_run.log.
# Exits non-zero if LAMMPS fails or stops before the end time (the input's blow-up guard
# halts the run once the total energy is 5 % above the impact energy or the internal energy < 0).
#
# Notes (LAMMPS 22 Jul 2025 update 4, MACHDYN; details and reasons in make_input.py):
#  - the input passes the EOS_SHOCK Gamma as -1.97 (MACHDYN's thermal term has the wrong sign);
#  - the run goes in chunks of 20 steps with erosion of failed particles between chunks
#    (without it MACHDYN TLSPH blew up 0.5-0.9 us after contact), so the log holds one short
#    `run` per chunk; the summary below adds them up;
#  - physical checks on the dumps it writes (out/dump.*us, out/final.dump): check_dump.py;
#  - known deficits of the result at 0.4 mm: ~88 % of the sphere stays one intact TLSPH body
#    (no spall/tensile failure in the model), ~200 eroded plate particles from the rear face
#    lead the debris cloud at 7-8.4 km/s (> impact speed), the total energy falls 4 % in the
#    first 1.8 us (erosion); test logs of the variants tried are in out/tests/.
set -euo pipefail

HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
VENV="$HERE/../.venv-lammps"
LAMMPS_VERSION="2025.7.22.4.0"          # PyPI `lammps` = LAMMPS 22 Jul 2025, update 4

SPACING=0.4 END_TIME=8 NP=2 LOG="$HERE/last_run.log"
while [ $# -gt 0 ]; do
  case "$1" in
    --spacing) SPACING="$2"; shift 2 ;;
    --end-time) END_TIME="$2"; shift 2 ;;
    --np) NP="$2"; shift 2 ;;
    --log) LOG="$(realpath -m "$2")"; shift 2 ;;
    *) echo "unknown argument: $1" >&2; exit 2 ;;
  esac
done

# 1. the venv: the wheel wants CPython 3.8+; prefer 3.12
if [ ! -x "$VENV/bin/lmp" ]; then
  # (a pyenv shim can be on PATH for a version that is not selected: try each candidate)
  PY=""
  for c in "$(command -v python3.12 || true)" "$HOME"/.pyenv/versions/3.12*/bin/python3 python3; do
    if [ -n "$c" ] && "$c" -c 'import sys' 2>/dev/null; then PY="$c"; break; fi
  done
  [ -n "$PY" ] || { echo "run_lammps.sh: no working python3 found" >&2; exit 1; }
  "$PY" -m venv "$VENV"
  "$VENV/bin/pip" install --quiet "lammps[mpi]==$LAMMPS_VERSION"
fi
export PATH="$VENV/bin:$PATH"           # mpirun/mpiexec (MPICH hydra) and the lmp launcher
export OMP_NUM_THREADS=1                # pure MPI; no OpenMP threads

# 2. the MACHDYN styles must be in this build
styles="$(lmp -h)"
for s in smd/tlsph smd/hertz smd/adjust_dt smd/integrate_tlsph; do
  grep -q -- "$s" <<<"$styles" || { echo "LAMMPS build lacks style $s (MACHDYN)" >&2; exit 1; }
done

# 3. the input
mkdir -p "$HERE/out"
cd "$HERE/out"
counts="$(python3 "$HERE/make_input.py" --spacing "$SPACING" --end-time "$END_TIME" -o in.piekutowski)"
echo "make_input.py: $counts"

# 4. the run, timed
/usr/bin/time -v -o time.txt mpirun -n "$NP" lmp -in in.piekutowski -log "$LOG" -screen none \
  || { tail -5 "$LOG" >&2; echo "LAMMPS failed; log: $LOG" >&2; exit 1; }
grep -E "Elapsed \(wall clock\)|Maximum resident" time.txt

# 5. summary from the log
total_py="$(sed -E 's/.*total ([0-9]+).*/\1/' <<<"$counts")"
total_lmp="$(sed -nE 's/^PARTICLES sphere ([0-9]+) plate ([0-9]+) total ([0-9]+).*/\3/p' "$LOG")"
grep -E "^PARTICLES|^FIRST_CONTACT|^DUMP|^END|MPI processor grid" "$LOG"
awk '/^Loop time of/ {t += $4; n += $9; c++} END {printf "MD loops: %d runs, %d steps, %.1f s\n", c, n, t}' "$LOG"
echo "MACHDYN deletions: $(grep -c '^deleting particle' "$LOG" || true); warnings: $(grep -c WARNING "$LOG" || true)"
[ "$total_py" = "$total_lmp" ] || { echo "particle count mismatch: make_input $total_py, LAMMPS $total_lmp" >&2; exit 1; }
echo "particle count agrees: $total_lmp"
t_reached="$(sed -nE 's/^END step [0-9]+ t_impact ([0-9.eE+-]+) us.*/\1/p' "$LOG")"
awk -v t="$t_reached" -v e="$END_TIME" 'BEGIN { exit !(t + 0 >= e + 0) }' \
  || { echo "run stopped early at t = $t_reached us after contact (end time $END_TIME us)" >&2; exit 1; }
