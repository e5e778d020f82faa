#!/usr/bin/env bash
# The ray caster's CUDA path (device="cuda") on an NVIDIA GPU, in one command, with nothing fetched.
#
# Prepare here (a machine that reaches PyPI), in the repository root: the wheels the GPU machine's image lacks,
# for its Python 3.12 (docs/raycast.md, "On a GPU"):
#   pip download --no-deps --only-binary=:all: --python-version 3.12 --platform manylinux_2_28_x86_64 \
#       --platform manylinux2014_x86_64 -d .whl mujoco mujoco-core gymnasium farama-notifications glfw pyopengl
# then, on the GPU machine, carrying .whl:  bash scripts/gpu_raycast.sh [OUT_DIR]
# It uses the image's own numba, numba-cuda, numpy and opencv (a venv over the system site-packages), checks
# the device against the CPU (scripts/cuda_check.py: the pixel sums' and E's largest differences, hypotheses/s of
# both) at 320x240 and 640x480, and measures `hand-fit speed` (raycast on the CPU beside raycast-cuda, psopf
# tracking) at both sizes. Writes each output and the versions to OUT_DIR (default: gpu-raycast/).
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-gpu-raycast}"
mkdir -p "$out"
export MUJOCO_GL=egl PYTHONPATH="$PWD"
venv="$(mktemp -d)/venv"
python3 -m venv --system-site-packages "$venv"
. "$venv/bin/activate"
python -m pip install -q --no-index --no-deps .whl/*.whl
{ nvidia-smi || true; python -c "import mujoco, numba, numba.cuda as c; print('mujoco', mujoco.__version__, \
'numba', numba.__version__, 'cuda', c.is_available(), c.get_current_device().name)"; } > "$out/versions.txt" 2>&1
cat "$out/versions.txt"
for scale in 0.5 1.0; do
  python scripts/cuda_check.py --scale "$scale" --batch 8192 --repeats 5 | tee "$out/check-scale$scale.txt"
done
for scale in 0.5 1.0; do
  python -m hand_fit_env speed --backends raycast,raycast-cuda --batch 8192 --naive-poses 64 --repeats 3 \
    --track-frames 30 --evaluations-per-frame 1800 --scale "$scale" | tee "$out/speed-scale$scale.txt"
done
