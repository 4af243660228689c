"""hopperflow from Python: run a small discharge in memory and look at the result.

    python examples/api_quick.py

Uses only the Python API (``hopperflow.load_scenario``, ``hopperflow.run``); nothing is
written to disk. In Jupyter the figure displays itself (no backend is forced).
"""

import numpy as np

import hopperflow as hf

s = hf.load_scenario(
    "quick",
    [
        "particles.count=400",
        "hopper.cylinder_radius=0.6",
        "hopper.cone_height=0.4",
        "hopper.outlet_diameter=0.5",
        "hopper.outlet_length=0.1",
        "hopper.cylinder_height=1.0",
        "protocol.fill_time=0.8",
        "protocol.run_time=1.5",
    ],
)
r = hf.run(s)
ts = r.timeseries
print(f"regime: {r.summary['regime']}; {len(r.bed)} particles in the bed, bed height {r.summary['bed_height_m']:.3g} m")
q = r.summary["steady_flow_rate_kg_s"]
print(
    "steady flow rate:",
    f"{q:.4g} kg/s" if q else "none",
    f"; peak {np.max(ts['flow_rate_kg_s']):.4g} kg/s over {ts['time_s'][-1]:.3g} s",
)

if __name__ == "__main__" and "get_ipython" in globals():  # a notebook: draw it
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6, 3.5))
    ax = fig.subplots()
    ax.plot(ts["time_s"], ts["flow_rate_kg_s"])
    ax.set_xlabel("time since opening (s)")
    ax.set_ylabel("flow rate (kg/s)")
    fig  # noqa: B018  (displayed by Jupyter)
