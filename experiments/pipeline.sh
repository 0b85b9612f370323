#!/usr/bin/env bash
# Re-make every committed output that depends on the physics, in the order their inputs need:
# the figures/ folders and the experiments/results/ files the README renders. On this project's
# 2-core CPU it takes about 100 minutes. Each stage's output and time go to LOG_DIR (default
# /tmp/aerobull_pipeline); reproduce runs on an empty compile cache, so that its REPORT times a
# first run. A failed stage is reported and the others still run. Stages that are
# not here (identify_validation, identify_compare, identify_peer, safe_limit,
# the benchmarks and the GPU table) say in the README at which commit they were measured. The
# energy_study stage's Monte Carlo takes hours here: its committed run came from one GPU
# (experiments/gpu_energy_study.sh), and its summary says so.
#
#     bash experiments/pipeline.sh [STAGE ...]     # no stage: all of them
set -u
cd "$(dirname "$0")/.."
LOG_DIR=${LOG_DIR:-/tmp/aerobull_pipeline}
mkdir -p "$LOG_DIR"

declare -A CMD=(
  [reproduce]="rm -rf $LOG_DIR/coldcache && XDG_CACHE_HOME=$LOG_DIR/coldcache aerobull reproduce"
  [robust]="aerobull robust --fresh"
  [robust_guarded]="aerobull robust --sd-law guarded --out figures/robust_guarded --fresh"
  [sd_law_compare]="python experiments/sd_law_compare.py"
  [stability_margins]="python experiments/stability_margins.py"
  [two_rate_check]="python experiments/two_rate_check.py"
  [two_rate_robust]="python experiments/two_rate_robust.py"
  [gate]="aerobull gate"
  [energy]="aerobull energy"
  [energy_cost]="python experiments/energy_cost.py"
  [cone_compare]="python experiments/cone_compare.py"
  [cone_derivatives]="python experiments/cone_derivatives.py"
  [probe]="aerobull probe --engine c --com-offset-x 0.008 --com-offset-y -0.004 --plate-mass-error 0.05 --extra-mass 0.1 --motor-tau 0.04 --seed 1 --out figures/probe"
  [identify]="aerobull identify figures/probe/probe_trace.npz --out figures/identify"
  [sweep]="aerobull sweep --mu 0.1:1.0 --com-offset-x -0.01:0.01 --samples 256 --fresh"
  [sweep_sensitivities]="aerobull sweep --sensitivities --samples 24 --mu 0.2:0.9 --com-offset-x -0.008:0.01 --com-offset-y -0.01:0.01 --sensor-noise 0 --out figures/sweep_sensitivities --fresh"
  [sweep_task2]="aerobull sweep --task task2 --m-tool 0.02:0.2 --arm-l1 0.19:0.3 --arm-l2 0.19:0.3 --samples 64 --out figures/sweep_task2 --fresh"
  [sensitivity_check]="python experiments/sensitivity_check.py"
  [realism_attribution]="python experiments/realism_attribution.py"
  [tune]="aerobull tune --samples 8 --steps 30"
  [tune_fast_plate]="aerobull tune --samples 8 --steps 30 --l-rate 0.1 --out figures/tune_fast_plate"
  [energy_posture]="aerobull task1 --posture energy --push 10 --mu-assumed 0.5 --out figures/energy_posture"
  [energy_posture_overestimated]="aerobull task1 --posture energy --push 10 --mu-assumed 1.0 --out figures/energy_posture_overestimated"
  [energy_posture_probe]="aerobull task1 --posture energy --push 10 --out figures/energy_posture_probe"
  [friction_probe_check]="python experiments/friction_probe_check.py"
  [friction_probe_check_impratio]="python experiments/friction_probe_check.py --impratio 100"
  [friction_probe_check_odometer]="python experiments/friction_probe_check.py --odometer --impratio 100"
  [friction_probe_check_odometer_mjcf]="python experiments/friction_probe_check.py --odometer --impratio 10"
  [probe_slip_onset]="python experiments/probe_slip_onset.py"
  [probe_slip_onset_impratio]="python experiments/probe_slip_onset.py --impratio 100"
  [contact_creep]="python experiments/contact_creep.py"
  [lean_tune]="python experiments/lean_tune.py"
  # the walls and pushes, and the Monte Carlo (4096 held-out samples, the 512-sample margin sweep): about 2
  # hours on this CPU (estimated) (--fresh here, as every stage starts over; by hand, --resume goes on after a stop); the
  # committed run is the GPU's, experiments/gpu_energy_study.sh (about 5 minutes)
  [energy_study]="aerobull energy --posture energy --fresh"
  [friction_probe_check_push5]="python experiments/friction_probe_check.py --push 5"
  [friction_probe_check_push15]="python experiments/friction_probe_check.py --push 15"
  [view]="aerobull view figures/task1/task1_trace.npz --frame 12"
  [tune_robust]="aerobull tune --samples 8 --steps 20 --mu-dist uniform:0.15:0.9 --com-offset-x -0.01:0.01 --motor-tau 0.02:0.05 --sensor-noise 0:3 --delay 0:30 --wind-sigma 0:6.865 --eval-samples 128 --out figures/tune_robust"
)
ORDER=(reproduce robust robust_guarded sd_law_compare stability_margins two_rate_check two_rate_robust gate
       energy energy_cost cone_compare cone_derivatives probe identify sweep sweep_sensitivities sweep_task2
       sensitivity_check realism_attribution tune tune_fast_plate tune_robust energy_posture
       energy_posture_overestimated energy_posture_probe friction_probe_check friction_probe_check_impratio
       friction_probe_check_push5 friction_probe_check_push15 friction_probe_check_odometer
       friction_probe_check_odometer_mjcf probe_slip_onset probe_slip_onset_impratio
       contact_creep lean_tune energy_study view)

stages=("$@")
[ ${#stages[@]} -eq 0 ] && stages=("${ORDER[@]}")
for s in "${stages[@]}"; do
  [ -n "${CMD[$s]+x}" ] || { echo "unknown stage $s (stages: ${ORDER[*]})" >&2; exit 2; }
done
failed=()
for s in "${stages[@]}"; do
  t0=$(date +%s)
  echo "== $s: ${CMD[$s]}"
  if bash -c "${CMD[$s]}" >"$LOG_DIR/$s.log" 2>&1; then rc=0; else rc=$?; failed+=("$s"); fi
  echo "== $s: rc $rc, $(( $(date +%s) - t0 )) s" | tee -a "$LOG_DIR/times.txt"
done
[ ${#failed[@]} -eq 0 ] || { echo "failed: ${failed[*]} (logs in $LOG_DIR)"; exit 1; }
