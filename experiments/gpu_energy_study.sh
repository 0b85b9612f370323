#!/usr/bin/env bash
# The energy study of issue 25, part 4, on one GPU (the device tool), in one call that ends inside
# 10 minutes: `aerobull energy --posture energy` with its Monte Carlo (SAMPLES held-out samples, default
# 4096, and the MARGIN_SAMPLES-sample margin sweep, default 512), in chunks of at most CHUNK flights
# (default 4096; the margin draw's 3072 flights are one chunk of their own size, so two programs), into
# /tmp/energy_study. The finished folder comes back as
# OUT/energy_study.tgz (its chunks left out: the tables hold every row), with the log and the card.
# On the 2-core CPU the same command would take about 2 hours (estimated from figures/robust's rate),
# in resumable chunks (--resume).
#   experiments/gpu_energy_study.sh OUT
# Run it from the repository root with mujoco and mujoco-mjx importable (the device tool carries them
# as wheels).
set -o pipefail
out=${1:?usage: gpu_energy_study.sh OUT}
export PYTHONUNBUFFERED=1
t_start=$(date +%s)
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader | tee "$out/gpu.txt"
python3 -c "import jax, mujoco; print('jax', jax.__version__, jax.devices(), 'mujoco', mujoco.__version__)" \
    | tee -a "$out/gpu.txt"
dir=/tmp/energy_study
rm -rf "$dir"
timeout "${STUDY_T:-540}" python3 -m aerobull_jax.cli energy --posture energy --samples "${SAMPLES:-4096}" \
    --margin-samples "${MARGIN_SAMPLES:-512}" --chunk "${CHUNK:-4096}" --out "$dir" 2>&1 | tee "$out/energy_study.log"
status=$?
tar czf "$out/energy_study.tgz" --exclude=chunks -C "$dir" .
echo "energy study: status $status, $(( $(date +%s) - t_start )) s" | tee -a "$out/gpu.txt"
exit $status
