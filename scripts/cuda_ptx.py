"""Compile the ray caster's CUDA kernels to PTX for a GPU, on a machine without one.

    CUDA_HOME=/usr/local/cuda python scripts/cuda_ptx.py [--cc 9.0]

numba's CUDA simulator runs the kernels as Python, so it does not show whether they compile for a real device
(a NumPy function CUDA lacks, a type it cannot infer). ``numba.cuda.compile_ptx`` does, with no GPU and no
driver: it needs numba-cuda (``pip install "hand-fit-env[cuda]"``) and CUDA's libnvvm and NVRTC (a CUDA
toolkit under ``CUDA_HOME``; NVRTC also from the ``nvidia-cuda-nvrtc`` wheel, on ``LD_LIBRARY_PATH``). Prints
each kernel's PTX size; fails with numba's error where a kernel does not compile.
"""

from __future__ import annotations

import argparse

import numba.cuda.dispatcher as dispatcher
from numba import cuda
from numba import types as nt

from hand_fit_env.render import cuda_kernels


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--cc", default="9.0", help="the compute capability to compile for (9.0: H100, H200)")
    cc = tuple(int(part) for part in parser.parse_args().cc.split("."))

    class Device:  # what numba asks of the current device when it compiles a device function
        compute_capability = cc

    dispatcher.get_current_device = lambda: Device()  # no GPU here: compile for `cc`
    f64_3, i64_3, i64_2 = nt.float64[:, :, ::1], nt.int64[:, :, ::1], nt.int64[:, ::1]
    common = (f64_3, i64_3, i64_2, nt.int64[::1], nt.float32[:, ::1], nt.float32[::1], nt.float64[::1])
    signatures = {"score_kernel": (*common, nt.float32[:, ::1], nt.float32[:, ::1], nt.float32, nt.float64[:, ::1]),
                  "render_kernel": (*common, nt.int64[::1], nt.float32[:, :, ::1])}
    for name, signature in signatures.items():
        ptx, _ = cuda.compile_ptx(getattr(cuda_kernels, name).py_func, signature, cc=cc)
        print(f"{name}: {len(ptx)} bytes of PTX for compute capability {cc[0]}.{cc[1]}")


if __name__ == "__main__":
    main()
