#!/usr/bin/env bash
# The GPU measurements of issue 14, one device-tool call per stage (each fits in 10 minutes).
#   experiments/gpu_bench.sh main OUT    the closed-loop table (B = 1024 ... 65536, and mjx.step alone),
#                                        then a 65,536-sample sweep end to end and its --resume
#   experiments/gpu_bench.sh tune OUT    one forward-mode gradient over 256 samples against one
#                                        forward rollout, then a short tuning run over 256 samples
#   experiments/gpu_bench.sh explore OUT one change at a time against the baseline (B = 16384)
# Rows go to OUT/*.json as they finish, and the logs to OUT/*.log. Run it from the repository
# root with mujoco and mujoco-mjx importable (the device tool carries them as wheels).
# TABLE_T and SWEEP_T (seconds) shorten the main stage's limits to fit what device time is left.
set -o pipefail
stage=$1
out=${2:?usage: gpu_bench.sh main|tune|explore OUT}
export PYTHONUNBUFFERED=1
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader | tee "$out/gpu.txt"
python3 -c "import jax, mujoco, aerobull_jax._mjx; print('jax', jax.__version__, jax.devices(), 'mujoco', mujoco.__version__)" | tee -a "$out/gpu.txt"
b="python3 experiments/bench_gpu.py --seconds 4 --repeats 1"
sweep="python3 -m aerobull_jax.cli sweep --mu 0.1:1.0 --com-offset-x -0.01:0.01 --samples 65536 --chunk 16384"
case $stage in
main)
    timeout ${TABLE_T:-220} $b --runs default@1024,default@16384,default@65536,ideal@65536,bare@65536 \
        --json "$out/gpu_table.json" 2>&1 | tee "$out/gpu_table.log"
    # the sweep writes to /tmp (OUT takes few files); its summary and log come back
    { /usr/bin/time -f "sweep wall %e s" timeout ${SWEEP_T:-230} $sweep --out /tmp/gpu_sweep
      /usr/bin/time -f "resume wall %e s" timeout 30 $sweep --resume --out /tmp/gpu_sweep
      ls -la /tmp/gpu_sweep; } 2>&1 | tee "$out/gpu_sweep.log"
    cp /tmp/gpu_sweep/summary.json "$out/gpu_sweep_summary.json"
    cp /tmp/gpu_sweep/sweep_flip_map.png "$out/gpu_sweep_flip_map.png"
    ;;
tune)
    timeout 330 python3 experiments/bench_grad.py --samples 256 --repeats 1 --modes fwd:implicit \
        --json "$out/gpu_grad.json" 2>&1 | tee "$out/gpu_grad.log"
    /usr/bin/time -f "tune wall %e s" timeout 240 python3 -m aerobull_jax.cli tune --samples 256 \
        --eval-samples 256 --steps 3 --out /tmp/gpu_tune 2>&1 | tee "$out/gpu_tune.log"
    cp /tmp/gpu_tune/summary.json "$out/gpu_tune_summary.json"
    ;;
explore)
    timeout 420 $b --runs default@16384,ls4@16384,it4@16384,tol6@16384,unroll5@16384,bare@16384 \
        --json "$out/gpu_explore.json" 2>&1 | tee "$out/gpu_explore.log"
    XLA_FLAGS=--xla_gpu_enable_command_buffer=FUSION,CUBLAS,CUBLASLT,CUSTOM_CALL,CUDNN,WHILE,CONDITIONAL \
        timeout 120 $b --runs default@16384 --tag cmdbuf+while --json "$out/gpu_explore_cmdbuf.json" 2>&1 \
        | tee -a "$out/gpu_explore.log"
    ;;
*)
    echo "unknown stage $stage" >&2; exit 2;;
esac
