#!/bin/sh
# Builds `lfgp` with candle's CUDA backend on a machine without a GPU and packs it for one.
#
# The CUDA compiler, headers and libraries come from PyPI wheels, all pinned to CUDA 13.0: GPU
# machines with NVIDIA driver 580 run CUDA <= 13.0, PTX from a newer nvcc does not load there,
# and pip mixes versions unless every wheel is pinned (an unpinned nvvm or crt pulls 13.5, whose
# ptxas then rejects the 13.0 PTX). The wheels ship only versioned libraries and no driver
# library, so the link gets unversioned names and a stub libcuda (the real one comes with the
# driver on the GPU machine). CUDA_COMPUTE_CAP=90 builds the kernels for H100 / H200 (sm_90).
#
# Usage: bench/build-cuda.sh            (about 25 min on 2 cores, most of it candle's kernels)
# Writes target/cuda/lfgp-cuda.tar.gz: the stripped binary, params/ and bench/gpu.sh. On the GPU
# machine: tar xzf lfgp-cuda.tar.gz && cd lfgp-cuda && sh bench/gpu.sh
set -eu
cd "$(dirname "$0")/.."
root=$PWD
venv=${LFGP_CUDA_VENV:-$root/.venv-cuda}
compute_cap=${CUDA_COMPUTE_CAP:-90}

marker=$venv/.cuda-13.0-wheels
if [ ! -e "$marker" ]; then
  python3 -m venv "$venv"
  "$venv/bin/pip" install --quiet \
    nvidia-cuda-nvcc==13.0.88 nvidia-nvvm==13.0.88 'nvidia-cuda-crt==13.0.*' nvidia-cuda-runtime==13.0.96 \
    nvidia-cublas==13.0.2.14 'nvidia-cuda-cccl==13.0.*' nvidia-cuda-nvrtc==13.0.88 nvidia-curand==10.4.0.35
  touch "$marker"
fi
cuda=$("$venv/bin/python" -c 'import os, nvidia; print(os.path.join(list(nvidia.__path__)[0], "cu13"))')
"$cuda/bin/nvcc" --version | tail -2
case $("$cuda/bin/nvcc" --version) in
  *release\ 13.0*) ;;
  *) echo "build-cuda: nvcc in $cuda is not CUDA 13.0" >&2; exit 1 ;;
esac

# Link-time names: unversioned symlinks, and a stub libcuda with one empty function per driver
# entry point that cudarc declares (it loads the real driver library at run time).
mkdir -p "$cuda/lib64"
for l in cudart cublas cublasLt nvrtc; do ln -sf "$cuda/lib/lib$l.so.13" "$cuda/lib64/lib$l.so"; done
ln -sf "$cuda/lib/libcurand.so.10" "$cuda/lib64/libcurand.so"
cargo fetch --quiet
version=$(sed -n '/^name = "cudarc"$/{n;s/^version = "\(.*\)"$/\1/p}' Cargo.lock)
cudarc=$(ls -d "${CARGO_HOME:-$HOME/.cargo}"/registry/src/*/"cudarc-$version" | head -1)
grep -ohE '"cu[A-Za-z0-9_]+"|link_name = "cu[A-Za-z0-9_]+"|^\s+(pub )?fn cu[A-Za-z0-9_]+\(' "$cudarc"/src/driver/sys/*.rs \
  | grep -oE 'cu[A-Za-z0-9_]+' | sort -u | awk '{print "void " $1 "(void) {}"}' > "$cuda/lib64/cuda_stub.c"
cc -shared -fPIC -Wl,-soname,libcuda.so.1 -o "$cuda/lib64/libcuda.so.1" "$cuda/lib64/cuda_stub.c"
ln -sf libcuda.so.1 "$cuda/lib64/libcuda.so"

PATH=$cuda/bin:$PATH CUDA_ROOT=$cuda CUDA_PATH=$cuda CUDA_TOOLKIT_ROOT_DIR=$cuda CUDA_COMPUTE_CAP=$compute_cap \
  LIBRARY_PATH=$cuda/lib64:$cuda/lib \
  cargo build --release -p lfgp --features cuda --target-dir target/cuda

pack=target/cuda/lfgp-cuda
rm -rf "$pack" && mkdir -p "$pack/bench"
cp target/cuda/release/lfgp "$pack/lfgp" && strip "$pack/lfgp"
cp -r params "$pack/params" && cp bench/gpu.sh "$pack/bench/gpu.sh"
tar -C target/cuda -czf target/cuda/lfgp-cuda.tar.gz lfgp-cuda
ls -l target/cuda/lfgp-cuda.tar.gz
