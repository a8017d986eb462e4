"""Device backends: which one a run gets, and the checks of ``--device`` / ``--precision``.

:class:`mpsflow.backend_cpu.CpuBackend` runs the Numba-parallel loops beside it;
:class:`mpsflow.backend_cuda.CudaBackend` the CUDA kernels built from the same per-particle
functions. Both expose the stage methods the time step calls.
"""

from __future__ import annotations

from .errors import CaseError


def cuda_available() -> bool:
    """True when numba-cuda finds a usable GPU (or the simulator is enabled)."""
    try:
        from numba import cuda

        return bool(cuda.is_available())
    except Exception:  # no driver, no toolkit, import failure
        return False


def make_backend(device: str = "cpu", precision: str = "float64"):
    """``cpu``, ``cuda`` or ``auto`` (CUDA when usable, else CPU)."""
    if device == "auto":
        device = "cuda" if cuda_available() else "cpu"
    if device == "cpu":
        from .backend_cpu import CpuBackend

        return CpuBackend(precision=precision)
    if device == "cuda":
        if not cuda_available():
            raise RuntimeError("--device cuda: no usable CUDA GPU found (numba.cuda.is_available() is False)")
        from .backend_cuda import CudaBackend

        return CudaBackend(precision=precision)
    raise ValueError(f"unknown device {device!r}: use cpu, cuda or auto")


def check_device(device, precision) -> None:
    """``--device`` / ``--precision``: float32 is a CUDA option; cuda needs a usable GPU
    (:class:`CaseError` otherwise). ``auto`` falls back to the CPU, but not in float32."""
    if device is None and precision is None:
        return
    gpu = device in ("cuda", "auto") and cuda_available()
    if device == "cuda" and not gpu:
        raise CaseError("--device: [device] cuda: no usable CUDA GPU found (numba.cuda.is_available() is False); "
                        "use --device cpu or auto")
    if precision == "float32" and not gpu:
        raise CaseError("--precision: [precision] float32 runs on CUDA only and no GPU is in use; the CPU computes "
                        "in float64: drop --precision (or use --device cuda on a machine with a GPU)")
