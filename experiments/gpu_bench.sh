#!/usr/bin/env bash
# The GPU benchmarks of issues 5 and 7, as run on one H100 through the device tool.
#   experiments/gpu_bench.sh main OUT     closed-loop throughput, B = 65536 ... 1024
#   experiments/gpu_bench.sh quick OUT    the same, one timed call per B
#   experiments/gpu_bench.sh where OUT    where the time goes (B = 16384) and one real sweep
# Rows go to OUT/*.json as they finish, and the log to OUT/*.log.
set -o pipefail
stage=$1
out=${2:?usage: gpu_bench.sh main|where OUT}
export PYTHONUNBUFFERED=1
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader | tee "$out/gpu.txt"
python3 -c "import jax, mujoco; from mujoco import mjx; print('jax', jax.__version__, jax.devices(), 'mujoco', mujoco.__version__)" 2>&1 | grep -v warp
bench="python3 experiments/bench_throughput.py --seconds 6"
case $stage in
main|quick)  # quick: one timed call per B after the warm-up, for a short lease
    repeats=$([ "$stage" = quick ] && echo 1 || echo 2)
    $bench --batches 65536,16384,4096,1024 --repeats "$repeats" --json "$out/gpu_main.json" 2>&1 | grep -v warp | tee "$out/gpu_main.log"
    ;;
where)
    {
    $bench --batches 16384 --repeats 2 --json "$out/gpu_where_default.json"
    $bench --batches 16384 --repeats 2 --floor-contacts --json "$out/gpu_where_floor.json"
    $bench --batches 16384 --repeats 2 --iterations 4 --ls-iterations 6 --json "$out/gpu_where_iters.json"
    $bench --batches 16384 --repeats 2 --bare --json "$out/gpu_where_bare.json"
    XLA_FLAGS=--xla_gpu_triton_gemm_any=true $bench --batches 65536 --repeats 2 --json "$out/gpu_where_triton.json"
    } 2>&1 | grep -v warp | tee "$out/gpu_where.log"
    ;;
sweep)
    # OUT takes few files: the sweep writes to /tmp and its summary is copied back
    python3 -m aerobull_jax.cli sweep --mu 0.1:1.0 --samples 65536 \
        --out /tmp/gpu_sweep 2>&1 | grep -v warp | tee "$out/gpu_sweep.log"
    cp /tmp/gpu_sweep/summary.json "$out/gpu_sweep_summary.json"
    ;;
*)
    echo "unknown stage $stage" >&2; exit 2;;
esac
