#!/bin/sh
# The CUDA build's learner figures on a GPU machine, each printed (and written under $OUT, or
# gpu-results/) as soon as it is measured; about 5 minutes in all. Needs no Rust: run it in the
# directory unpacked from bench/build-cuda.sh's lfgp-cuda.tar.gz (the binary, params/, bench/).
#
#   1. lfgp bench learner --device cuda at paper size (batch 256) and at 4× the batch (1024);
#   2. a short Stack LfGP run in process on the GPU (params/stack_lfgp.yaml, one seed, 5 k
#      warm-up and exploration steps, then 30 k env steps with one update each, 5 evaluation
#      episodes at the end), whose last line gives env_steps_per_s_with_updates.
#
# The binary loads libcuda.so.1 from the driver and the CUDA 13 runtime, cuBLAS and cuRAND at run
# time; a PyTorch install built for CUDA 13 has them under its nvidia/ site-packages, which this
# script puts on LD_LIBRARY_PATH.
set -u
cd "$(dirname "$0")/.."
out=${OUT:-gpu-results}
mkdir -p "$out"
bin=./lfgp

libs=$(python3 - <<'PY' 2>/dev/null
import glob, os, site
dirs = set()
for base in site.getsitepackages() + [site.getusersitepackages()]:
    for name in ("libcudart.so.13", "libcublas.so.13", "libcublasLt.so.13", "libcurand.so.10", "libnvrtc.so.13"):
        for path in glob.glob(os.path.join(base, "nvidia", "**", name), recursive=True):
            dirs.add(os.path.dirname(path))
print(":".join(sorted(dirs)))
PY
)
export LD_LIBRARY_PATH="${libs}${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"

{ date -u +%FT%TZ; nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader; } | tee "$out/machine.txt"
if ldd "$bin" | grep "not found"; then
  echo "gpu.sh: libraries missing (LD_LIBRARY_PATH=$LD_LIBRARY_PATH)" >&2
  exit 1
fi

# step NAME LIMIT_S PATTERN COMMAND...: runs COMMAND under a time limit into $out/NAME.log and
# prints its exit status with the last line matching PATTERN.
step() {
  name=$1 limit=$2 pattern=$3
  shift 3
  echo "== $name: $*"
  timeout "$limit" "$@" > "$out/$name.log" 2>&1
  rc=$?
  echo "rc=$rc $(grep -h -- "$pattern" "$out/$name.log" | tail -1)" | tee "$out/$name.txt"
}

step bench-paper 90 '^learner ' "$bin" bench learner --device cuda --method lfgp --rounds 2 --updates 50
step bench-batch-1024 90 '^learner ' "$bin" bench learner --device cuda --method lfgp --batch 1024 --rounds 2 --updates 30
step launch-stack 240 env_steps_per_s_with_updates "$bin" launch params/stack_lfgp.yaml --out "$out/stack-launch" --ros-args -p launch:seeds:=[] \
  -p device:=cuda -p total_env_steps:=35000 -p buffer_warmup:=5000 -p exploration_steps:=5000 \
  -p eval_every_steps:=35000 -p eval_episodes:=5 -p checkpoint_every_updates:=100000
