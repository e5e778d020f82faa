#!/usr/bin/env bash
# Throughput of both renderer backends on an NVIDIA GPU (issue: MuJoCo Warp backend).
# Run from the repository root on the GPU machine:  bash scripts/gpu_speed.sh [OUT_DIR]
# Installs the project with the [warp] extra into a fresh venv, then runs `hand-fit speed` with batches of
# 1800 and 8192 (EGL draws on the GPU through NVIDIA's EGL; Warp traces on CUDA) and tracking at 1800
# evaluations per frame. Writes the outputs, nvidia-smi and versions to OUT_DIR (default: gpu-speed/).
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-gpu-speed}"
mkdir -p "$out"
export MUJOCO_GL=egl
venv="$(mktemp -d)/venv"
python3 -m venv "$venv"
. "$venv/bin/activate"
python -m pip install -q --upgrade pip
python -m pip install -q -e ".[warp]"
{ nvidia-smi || true; python -c "import mujoco, warp; print('mujoco', mujoco.__version__, 'warp', warp.__version__)"; } \
  > "$out/versions.txt" 2>&1
for batch in 1800 8192; do
  hand-fit speed --backends egl,warp --batch "$batch" --naive-poses 64 --repeats 5 --track-frames 30 \
    --evaluations-per-frame 1800 --scale 0.5 | tee "$out/speed-batch$batch.txt"
done
hand-fit speed --backends egl,warp --batch 1800 --naive-poses 64 --repeats 5 --track-frames 30 \
  --evaluations-per-frame 1800 --scale 1.0 | tee "$out/speed-640x480-batch1800.txt"
