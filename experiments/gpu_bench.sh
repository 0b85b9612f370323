#!/usr/bin/env bash
# The GPU measurements of issue 27, one device-tool call per stage (each ends inside 10 minutes:
# every stage has a deadline, STAGE_S seconds after it starts, default 540, and skips the rows
# that would end past it).
#   experiments/gpu_bench.sh table OUT    whole Task 1 episodes (19 s, contact included) at B = TABLE_B
#                                         (default 16384,65536,131072): the sweep's closed loop, the
#                                         same closed loop recording its controls, and mjx.step alone
#                                         replaying them, each closed and bare row in its own process
#   experiments/gpu_bench.sh sweep OUT    the 100,000-sample study end to end (aerobull sweep, compile
#                                         included, cold compile cache), the same samples' kernel time
#                                         (the sweep's program chunk by chunk, inputs ready), then a run
#                                         stopped after its first chunk and its --resume
#   experiments/gpu_bench.sh explore OUT  one change at a time against the baseline, whole episodes at
#                                         B = EXPLORE_B (default 16384), then the baseline under
#                                         XLA_FLAGS=--xla_gpu_triton_gemm_any=true
#   experiments/gpu_bench.sh tune OUT     one forward-mode gradient over 256 samples against one forward
#                                         rollout, then a 30-step aerobull tune over 256 samples
#   experiments/gpu_bench.sh short OUT    issue 14's table: 4 s episodes, B = 1024 ... 65536
# Rows go to OUT/*.json as they finish, and the logs to OUT/*.log (OUT takes at most 8 files).
# Run it from the repository root with mujoco and mujoco-mjx importable (the device tool carries
# them as wheels).
set -o pipefail
stage=$1
out=${2:?usage: gpu_bench.sh table|sweep|explore|tune|short OUT}
export PYTHONUNBUFFERED=1
t_start=$(date +%s)
deadline=$((t_start + ${STAGE_S:-540}))
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader | tee -a "$out/gpu.txt"
python3 -c "import jax, mujoco, aerobull_jax._mjx; print('jax', jax.__version__, jax.devices(), 'mujoco', mujoco.__version__)" \
    | tee -a "$out/gpu.txt"
b="python3 experiments/bench_gpu.py"
# the recorded controls (12 GiB at B = 131072) pass from process to process through memory if it has room
scratch=/tmp
[ "$(df --output=avail -B1G /dev/shm 2>/dev/null | tail -1)" -gt 24 ] 2>/dev/null && scratch=/dev/shm
n=${SWEEP_N:-100000}
chunk=${SWEEP_CHUNK:-50000}
study="--mu 0.1:1.0 --com-offset-x -0.01:0.01 --motor-tau 0.01:0.08 --sensor-noise 0:3"
# SWEEP_DURATION (s) shortens the episodes, for a dry run on a CPU only
sweep="python3 -m aerobull_jax.cli sweep $study --samples $n --chunk $chunk${SWEEP_DURATION:+ --duration $SWEEP_DURATION}"
case $stage in
table)
    $b --episode full --table "${TABLE_B:-16384,65536,131072}" --repeats "${REPEATS:-2}" --long-s "${LONG_S:-20}" \
        --scratch "$scratch" --deadline "$deadline" --json "$out/gpu_table.json" 2>&1 | tee -a "$out/gpu_table.log"
    ;;
sweep)
    # a cold compile cache: the sweep's wall includes its compile; the kernel timing after it loads
    # the same program from the cache
    export JAX_COMPILATION_CACHE_DIR=/tmp/gpu_jax_cache
    rm -rf "$JAX_COMPILATION_CACHE_DIR" /tmp/gpu_sweep /tmp/gpu_resume
    { /usr/bin/time -f "sweep wall %e s" timeout "${SWEEP_T:-240}" $sweep --out /tmp/gpu_sweep
      cp /tmp/gpu_sweep/summary.json "$out/gpu_sweep_summary.json"
      $b --sweep-kernel --samples "$n" --chunk "$chunk" ${SWEEP_DURATION:+--seconds $SWEEP_DURATION} --compare-npz /tmp/gpu_sweep/sweep.npz \
          --json "$out/gpu_sweep_kernel.json"
      # a run stopped (SIGTERM, as a time limit stops it) once its first chunk is on disk, then --resume
      $sweep --out /tmp/gpu_resume &
      pid=$!
      while [ ! -e /tmp/gpu_resume/chunks/chunk_00000.npz ] && kill -0 $pid 2>/dev/null; do sleep 0.5; done
      kill -TERM $pid 2>/dev/null; wait $pid; echo "stopped run: status $?"
      echo "kept after the stop: $(ls /tmp/gpu_resume/chunks | tr '\n' ' ')"
      left=$((deadline - $(date +%s)))
      /usr/bin/time -f "resume wall %e s" timeout $((left > 30 ? left - 10 : 20)) $sweep --resume --out /tmp/gpu_resume
      cp /tmp/gpu_resume/summary.json "$out/gpu_resume_summary.json"
      python3 -c "
import numpy as np
a, b = np.load('/tmp/gpu_sweep/sweep.npz'), np.load('/tmp/gpu_resume/sweep.npz')
same = [k for k in a.files if np.array_equal(a[k], b[k], equal_nan=True)]
print(f'resumed table against the uninterrupted one: {len(same)} of {len(a.files)} columns identical',
      '' if len(same) == len(a.files) else 'differ: ' + ', '.join(k for k in a.files if k not in same))"
    } 2>&1 | tee -a "$out/gpu_sweep.log"
    cp /tmp/gpu_sweep/sweep_flip_map.png "$out/gpu_sweep_flip_map.png" 2>/dev/null
    ;;
explore)
    B=${EXPLORE_B:-16384}
    runs=${EXPLORE_RUNS:-default,ls4,it4,unroll5,quiet,ideal,it1,tol6,floor}
    runs=$(echo "$runs" | tr ',' '\n' | sed "s/\$/@$B/" | paste -sd,)
    # the flag's process needs about two rows' time: keep it out of the first process's deadline
    es=${EXPLORE_SECONDS:+--seconds $EXPLORE_SECONDS}  # shorter episodes: a dry run on a CPU only
    $b --episode full $es --runs "$runs" --no-warmup --repeats 1 --save-metrics /tmp/gpu_explore_base.npz \
        --deadline $((deadline - ${FLAG_S:-75})) --json "$out/gpu_explore.json" 2>&1 | tee -a "$out/gpu_explore.log"
    XLA_FLAGS=--xla_gpu_triton_gemm_any=true $b --episode full $es --runs "default@$B" --no-warmup --repeats 1 \
        --tag triton_gemm_any --baseline-metrics /tmp/gpu_explore_base.npz --deadline "$deadline" \
        --json "$out/gpu_explore.json" 2>&1 | tee -a "$out/gpu_explore.log"
    ;;
tune)
    timeout 240 python3 experiments/bench_grad.py --samples 256 --repeats 1 --modes fwd:implicit \
        --json "$out/gpu_grad.json" 2>&1 | tee "$out/gpu_grad.log"
    left=$((deadline - $(date +%s)))
    /usr/bin/time -f "tune wall %e s" timeout $((left > 30 ? left - 10 : 20)) python3 -m aerobull_jax.cli tune \
        --samples 256 --eval-samples 256 --steps 30 --out /tmp/gpu_tune 2>&1 | tee "$out/gpu_tune.log"
    cp /tmp/gpu_tune/summary.json "$out/gpu_tune_summary.json"
    ;;
short)
    $b --seconds 4 --repeats 1 --runs default@1024,default@16384,default@65536,ideal@65536,bare@65536 \
        --deadline "$deadline" --json "$out/gpu_table_short.json" 2>&1 | tee "$out/gpu_table_short.log"
    ;;
*)
    echo "unknown stage $stage" >&2; exit 2;;
esac
echo "stage $stage: $(( $(date +%s) - t_start )) s"
