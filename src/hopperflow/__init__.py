"""hopperflow: DEM simulation of granular discharge from hoppers and the Beverloo-law analysis.

Python API (:mod:`hopperflow.workflows.api`)::

    import hopperflow as hf
    s = hf.load_scenario("quick")
    r = hf.run(s)            # r.timeseries, r.bed, r.summary["regime"]; writes nothing
"""

from ._version import __version__

__all__ = ["load_scenario", "run", "RunOutput", "__version__"]


def __getattr__(name):  # lazy: `import hopperflow` stays light
    if name in ("run", "RunOutput"):
        from .workflows import api

        return getattr(api, name)
    if name == "load_scenario":
        from .model.scenario import load_scenario

        return load_scenario
    raise AttributeError(f"module 'hopperflow' has no attribute {name!r}")
