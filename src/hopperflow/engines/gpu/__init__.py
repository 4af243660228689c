"""The GPU engine (numba-cuda; optional extra ``hopperflow[gpu]``): the native engine's protocol,
measurements and checkpoints with the state and the hot loops on one CUDA device.

Importing this package needs neither numba-cuda nor a device; :func:`unavailable_reason` says
what is missing, :func:`run` runs a scenario (see docs/gpu.md).
"""

from __future__ import annotations

INSTALL_HINT = "pip install 'hopperflow[gpu]' (numba-cuda) on a machine with an NVIDIA GPU and its driver"


def unavailable_reason() -> str | None:
    """None when the GPU engine can run here, else one line: what is missing and how to get it.
    Under NUMBA_ENABLE_CUDASIM=1 numba's CUDA simulator counts as a device (tests only)."""
    try:
        import numba_cuda  # noqa: F401  (the numba-cuda package)
        from numba import cuda
    except Exception:  # noqa: BLE001
        return f"--engine gpu needs the numba-cuda package, which is not installed: {INSTALL_HINT}"
    try:
        ok = cuda.is_available()
    except Exception:  # noqa: BLE001
        ok = False
    if not ok:
        return (
            "--engine gpu needs a CUDA device, and none is usable here (no NVIDIA GPU or driver "
            f"found by numba-cuda): {INSTALL_HINT}; or use --engine native"
        )
    return None


def run(scenario, out_dir, *, bed=None, progress=None):
    """Fill (or start from ``bed``), release and discharge ``scenario`` on the GPU."""
    from ..base import SimulationError

    why = unavailable_reason()
    if why:
        raise SimulationError(why)
    from .driver import run as _run

    return _run(scenario, out_dir, bed=bed, progress=progress)


def versions() -> dict:
    """For versions.json: the device (name, compute capability, memory in bytes) and the
    numba-cuda and CUDA driver versions."""
    from importlib.metadata import version

    from .simulation import device_name

    v: dict = {"gpu_device": device_name(), "numba_cuda": version("numba-cuda")}
    from numba import cuda

    try:
        dev = cuda.get_current_device()
        v["gpu_compute_capability"] = ".".join(str(c) for c in dev.compute_capability)
        v["gpu_memory_bytes"] = int(cuda.current_context().get_memory_info()[1])
        v["cuda_driver"] = ".".join(str(c) for c in cuda.cudadrv.driver.driver.get_version())
    except Exception:  # noqa: BLE001  (the CUDA simulator has no driver)
        pass
    return v


__all__ = ["run", "unavailable_reason", "versions"]
