#!/bin/bash
# The GPU check, prepared for a session that is lent a GPU machine (the `device` tool): one call
# of at most 10 minutes, in the repository root there, that
#
#   1. measures the JAX trainer on the GPU beside SB3 on that machine's CPU cores
#      (benchmarks/bench_jax_trainer.py: 10 and 100 agents of the paper's LavaGap PPO row), and
#   2. trains and evaluates the `paper` preset's PPO block at the paper's step counts, LavaGap
#      (6M steps, where the `converged` preset trains 500k), one method at a time (ppo,
#      lr_ppo_ku, lr_ppo_kg, then SA-PPO's kappas), into results/table1-lavagap-ppo-paper-6m,
#      until the time is spent. The sweep resumes: what a call leaves unfinished (JAX checkpoints
#      every chunk) the next call, on a GPU or here, carries on.
#
# Here, first (the machine has no registry; this fetches gymnasium, MiniGrid, pygame and SB3):
#     bash benchmarks/gpu/fetch_wheels.sh
# then the device tool's run with  command: bash benchmarks/gpu/check.sh
#                                  carry: [".whl"]   timeout_s: 600
# What comes back under $OUT: check.log (versions, devices, the sweeps' output), bench.txt, and
# results.tgz; here, in the repository root: tar xzf <files_at>/results.tgz, then commit the
# folder (path-limited) and record bench.txt in docs/performance.md.
#
# Environment: GPU_CHECK_SECONDS (default 540: the time for the whole script, inside the call's
# 600 s), GPU_CHECK_BENCH (default 1; 0 skips step 1), GPU_CHECK_OUT_DIR (the sweep folder),
# GPU_CHECK_SET (extra `--set` arguments, e.g. "n_timesteps=4096" to try the script on a CPU).
set -u
start=$(date +%s)
deadline=$((start + ${GPU_CHECK_SECONDS:-540}))
OUT=${OUT:-/tmp/gpu-check-out}
dir=${GPU_CHECK_OUT_DIR:-results/table1-lavagap-ppo-paper-6m}
mkdir -p "$OUT"
log="$OUT/check.log"
PY=${PYTHON:-python3}
if compgen -G ".whl/*.whl" >/dev/null; then
  $PY -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade \
    --target /tmp/site .whl/*.whl || exit 1
  export PYTHONPATH="/tmp/site:$PWD/src"
else
  export PYTHONPATH="$PWD/src${PYTHONPATH:+:$PYTHONPATH}"
fi
# JAX takes 75% of the GPU's memory at start-up unless told otherwise; the evaluation workers
# do not use JAX, but the benchmark's and the sweeps' processes follow one another
export XLA_PYTHON_CLIENT_PREALLOCATE=false PYTHONUNBUFFERED=1
cores=$(nproc)
{
  date -u +%FT%TZ
  nvidia-smi -L 2>&1 || echo "no nvidia-smi"
  $PY -c "import jax, torch, gymnasium, minigrid, stable_baselines3 as sb3, numpy
print('jax', jax.__version__, jax.devices(), '| torch', torch.__version__,
      '| gymnasium', gymnasium.__version__, '| minigrid', minigrid.__version__,
      '| sb3', sb3.__version__, '| numpy', numpy.__version__)" || exit 1
  echo "cores: $cores"
} 2>&1 | tee "$log"
[ "${PIPESTATUS[0]}" = 0 ] || exit 1

if [ "${GPU_CHECK_BENCH:-1}" = 1 ]; then
  timeout -k 10 240 $PY benchmarks/bench_jax_trainer.py --updates 4 --rounds 1 \
    --agents 10 100 --cores "$cores" 2>&1 | tee "$OUT/bench.txt"
fi

extra=()
for setting in ${GPU_CHECK_SET:-}; do extra+=(--set "$setting"); done
methods=""
for method in ppo lr_ppo_ku lr_ppo_kg sa_ppo_k1 sa_ppo_k0.1 sa_ppo_k2; do
  methods=${methods:+$methods,}$method
  left=$((deadline - $(date +%s) - 30))  # 30 s kept for the archive
  if [ "$left" -lt 60 ]; then
    echo "=== $(date -u +%T) stopping before $method: ${left}s left" | tee -a "$log"
    break
  fi
  echo "=== $(date -u +%T) sweep $methods (${left}s left)" | tee -a "$log"
  # SIGINT first: the sweep stops after the XLA call in flight and keeps its checkpoints
  timeout -s INT -k 30 "$left" $PY -m lrpg.cli sweep --preset paper --methods "$methods" \
    --envs MiniGrid-LavaGapS6-v0 --seeds 0-9 --trainer jax --workers "$cores" \
    --allow-changes --no-progress --out "$dir" "${extra[@]}" 2>&1 | tee -a "$log"
  status=${PIPESTATUS[0]}
  echo "=== $(date -u +%T) sweep exit status $status" | tee -a "$log"
  [ "$status" = 0 ] || break
done
# a stopped sweep can leave its lock files; they are not results
tar czf "$OUT/results.tgz" --exclude='.*.lock' "$dir" && ls -l "$OUT" | tee -a "$log"
echo "=== $(date -u +%T) done in $(($(date +%s) - start)) s" | tee -a "$log"
