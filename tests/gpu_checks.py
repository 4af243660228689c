"""GPU-engine checks against the native engine, run by tests/test_gpu*.py in a subprocess.

Each check runs in its own interpreter because numba's CUDA simulator (NUMBA_ENABLE_CUDASIM=1)
must be switched on before numba.cuda is first imported, and must not leak into the other
tests' numba. On a machine with a GPU the same checks run on the device (benchmarks/gpu_check.sh
calls them without the simulator). Usage: python tests/gpu_checks.py CHECK [ARG ...]; prints
one JSON line of results; an AssertionError (exit 1) is a failure.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from hopperflow.engines.native.simulation import Simulation  # noqa: E402
from hopperflow.io.particles import ParticleSet  # noqa: E402
from hopperflow.model.geometry import wall_radius_at  # noqa: E402
from hopperflow.model.scenario import load_scenario  # noqa: E402

SMALL = [
    "hopper.cylinder_radius=0.3",
    "hopper.cylinder_height=0.5",
    "hopper.cone_height=0.2",
    "hopper.outlet_diameter=0.2",
    "hopper.outlet_length=0.05",
    "particles.diameter=0.05",
]


# composed contact models (docs/physics.md, contact sub-models), by a short name: JKR cohesion with
# Mindlin friction and rolling and twisting resistance, as trajectory_digest.py's (epsd + marshall),
# and one with the other rolling / twisting sub-models and mindlin_rescale (whose 4th history
# float, a_prev, does not change sign)
MODELS = {
    "jkr-epsd-marshall": [
        "contact.normal='jkr'",
        "contact.damping='viscoelastic'",
        "contact.tangential='mindlin'",
        "contact.rolling='epsd'",
        "contact.twisting='marshall'",
        "contact.surface_energy=0.5",
        "contact.rolling_friction=0.1",
    ],
    "jkr-sds-sds": [
        "contact.normal='jkr'",
        "contact.damping='coeff_restitution'",
        "contact.tangential='mindlin_rescale'",
        "contact.rolling='sds'",
        "contact.twisting='sds'",
        "contact.surface_energy=0.5",
        "contact.rolling_stiffness=2e4",
        "contact.rolling_damping=0.5",
        "contact.rolling_friction=0.2",
        "contact.twisting_stiffness=0.5",
        "contact.twisting_damping=1e-3",
        "contact.twisting_friction=2e-3",
    ],
}


def _law(law: str) -> list[str]:
    """The scenario overrides of a preset law's name or of a composed model's (MODELS)."""
    return list(MODELS[law]) if law in MODELS else [f"contact.law='{law}'"]


# the column groups of a composed model's history row (contact.model: tangential slip, a_prev,
# rolling, twist, touch flag), compared each against its own largest value
H_GROUPS = {"slip": (0, 3), "hist3": (3, 4), "rolling": (4, 7), "twist": (7, 8), "touch": (8, 9)}


def _static_bed(s, n, seed):
    """n spheres at random in the hopper (cylinder, cone, pipe), pressed into each other and
    into the walls: many pair and wall contacts, polydisperse, random velocities and spins."""
    rng = np.random.default_rng(seed)
    h = s.hopper
    z_lo = h.z_exit + 0.01
    pts = []
    d = rng.uniform(0.035, 0.05, n)
    while len(pts) < n:
        z = rng.uniform(z_lo, 0.3)
        rw = wall_radius_at(h, z)
        r = np.sqrt(rng.uniform(0, 1)) * (rw + 0.01)
        phi = rng.uniform(0, 2 * np.pi)
        pts.append((r * np.cos(phi), r * np.sin(phi), z))
    x = np.array(pts)
    v = rng.normal(scale=0.3, size=(n, 3))
    w = rng.normal(scale=5.0, size=(n, 3))
    return ParticleSet(x, d, s.particles.density, v, w)


def _random_rows(rng, shape, width):
    """Random history rows: the slip (m) for a preset law; for a composed model (width N_HIST)
    also a_prev (m, ≥ 0), the rolling history, the twist and a touch flag of 0 or 1."""
    h = rng.normal(scale=2e-4, size=tuple(shape) + (width,))
    if width > 3:
        h[..., 3] = rng.uniform(0.0, 2e-3, size=shape)
        h[..., 4:7] *= 10.0  # epsd: a torque (N m), sds: a displacement (m)
        h[..., 7] = rng.normal(scale=1e-2, size=shape)  # rad
        h[..., 8] = rng.integers(0, 2, size=shape)
    return h


def _random_history(st, rng):
    st = dict(st)
    k = int(st["off"][-1])
    hist = np.array(st["hist"], copy=True)
    w = hist.shape[1]
    hist[:k] = _random_rows(rng, (k,), w)
    st["hist"] = hist
    whist = np.asarray(st["whist"])
    st["whist"] = _random_rows(rng, whist.shape[:2], whist.shape[2])
    return st


def _jkr_band(st, sim, rng, pairs: int = 36, walls: int = 24) -> dict:
    """Move spheres of a state (x only, not x0: the lists stay those built at x0) so that some
    pairs and some wall contacts are just apart, by 0.5 |δ_sep| (inside jkr's beyond-contact
    range) or 2 |δ_sep| (beyond it), with the touch flag set or not: (in range, flag 1) is kept
    past δ = 0, (in range, flag 0) and (beyond, flag 1) end. Returns the counts placed."""
    from hopperflow.model.walls import wall_gap

    choice = sim.law.model
    x = np.array(st["x"], copy=True)
    rad = np.asarray(st["rad"])
    off, nbr = np.asarray(st["off"]), np.asarray(st["nbr"])
    hist = np.array(st["hist"], copy=True)
    whist = np.array(st["whist"], copy=True)
    used = np.zeros(len(x), bool)
    kinds = ((0.5, 1.0), (0.5, 0.0), (2.0, 1.0))
    placed = {"pairs": 0, "walls": 0}
    for i in rng.permutation(len(x)):
        for q in range(off[i], off[i + 1]):
            j = int(nbr[q])
            if placed["pairs"] >= pairs or used[i] or used[j]:
                continue
            rs = rad[i] + rad[j]
            d = x[i] - x[j]
            dist = float(np.sqrt(d @ d))
            if not 0.0 < dist - rs < 2e-3:
                continue
            frac, flag = kinds[placed["pairs"] % 3]
            sep = choice.separation(sim.pp, rad[i] * rad[j] / rs)
            x[j] = x[i] - d / dist * (rs + frac * abs(sep))
            hist[q, 8] = flag
            used[i] = used[j] = True
            placed["pairs"] += 1
    wm = np.asarray(st["wmask"])
    w = np.asarray(st["walls"])
    for i in rng.permutation(len(x)):
        if placed["walls"] >= walls or used[i]:
            continue
        for e in range(w.shape[0]):
            if not (int(wm[i]) >> e) & 1:
                continue
            ok, gap, nx, ny, nz = wall_gap(w, e, x[i, 0], x[i, 1], x[i, 2], rad[i])
            if not (ok and 0.0 < gap < 2e-3):
                continue
            frac, flag = kinds[placed["walls"] % 3]
            sep = abs(choice.separation(sim.pw, rad[i]))
            xi = x[i] - np.array([nx, ny, nz]) * (gap - frac * sep)
            ok2, gap2, *_ = wall_gap(w, e, xi[0], xi[1], xi[2], rad[i])
            if not (ok2 and 0.0 < gap2 < 3.0 * sep):
                continue
            x[i] = xi
            whist[i, e, 8] = flag
            used[i] = True
            placed["walls"] += 1
            break
    st = dict(st)
    st.update(x=x, hist=hist, whist=whist)
    return st, placed


def _pair_dict(off, nbr, hist):
    i = np.repeat(np.arange(len(off) - 1), np.diff(off))
    return {(int(a), int(b)): hist[q] for q, (a, b) in enumerate(zip(i, nbr[: len(i)]))}


def static(law: str, n: str = "300", lists: str = "full", precision: str = "float64") -> dict:
    """One force evaluation (pairs, walls, gravity, half kick) on a static configuration:
    forces, torques, velocities, pair and wall histories of the GPU engine equal the native
    engine's to 1e-12 relative (of the largest value; a composed model's history per column
    group, H_GROUPS); with precision "mixed" (histories stored in float32) to 1e-6. ``law``: a
    preset law, or a composed model of MODELS (then some pairs and wall contacts are placed just
    apart, inside and beyond jkr's beyond-contact range, with and without their touch flag)."""
    tol = 1e-12 if precision == "float64" else 1e-6
    from hopperflow.engines.gpu import kernels as GK
    from hopperflow.engines.gpu.simulation import GpuSimulation

    s = load_scenario("quick", SMALL + _law(law))
    bed = _static_bed(s, int(n), 5)
    nat = Simulation(s, threads=1)
    nat.add_particles(bed)
    rng = np.random.default_rng(6)
    st = _random_history(nat.state(), rng)
    composed = law in MODELS
    placed: dict = {}
    if composed:
        st, placed = _jkr_band(st, nat, rng)
    nat.load_state(st)
    gpu = GpuSimulation(s, half_list=lists == "half", precision=precision)
    gpu.load_state(st)  # a native state on the GPU engine
    assert gpu.lists is not None and gpu.lists.hist.dtype == gpu.hist_dtype
    assert gpu.n == nat.n
    assert (gpu.model_kernels is not None) == composed and gpu.lists.hist.shape[0] == nat.hist_width
    # native: one force evaluation (as run_steps does it; a composed model's kernels_model)
    K = nat.kernels
    nchunk = nat.nchunk
    K.compute_pair_forces(
        nat.x,
        nat.v,
        nat.w,
        nat.f,
        nat.tq,
        nat.rad,
        nat.mass,
        nat.off,
        nat.nbr,
        nat.hist,
        nat.chunks,
        nat.fbuf,
        nat.tbuf,
        nat.spill_hi,
        nat.pp,
        nat.dt,
        np.zeros(nchunk),
    )
    K.finish_forces(
        nat.x,
        nat.v,
        nat.w,
        nat.f,
        nat.tq,
        nat.rad,
        nat.mass,
        nat.inv_inertia,
        nat.alive,
        nat.walls,
        nat.wmask,
        nat.whist,
        nat.fbuf,
        nat.tbuf,
        nat.spill_hi,
        nat.chunks,
        nat.pw,
        nat.gvec,
        nat.dt,
        nat.wovl,
        False,
        nat.x0,
        0.5 * nat.skin,
    )
    GK.pair_forces(gpu)
    GK.finish_once(gpu, False)
    gpu._touch()
    res = {}

    def rel(a, b, name):
        a, b = np.asarray(a, float), np.asarray(b, float)
        scale = float(np.abs(b).max())
        err = float(np.abs(a - b).max()) / scale if scale > 0 else float(np.abs(a).max())
        res[name] = err
        assert (scale > 0 or name.endswith("hist3")) and err <= tol, (name, err)

    for name in ("f", "tq", "v", "w"):
        rel(getattr(gpu, name), getattr(nat, name), name)
    hn = _pair_dict(nat.off, nat.nbr, nat.hist)
    hg = _pair_dict(gpu.off, gpu.nbr, gpu.hist)
    assert set(hn) == set(hg), "the neighbour lists differ"
    a = np.array([hg[k] for k in hn])
    b = np.array([hn[k] for k in hn])
    groups = H_GROUPS if composed else {"": (0, 3)}
    for g, (lo, hi) in groups.items():
        rel(a[:, lo:hi], b[:, lo:hi], "hist" + (g and "_" + g))
        rel(np.asarray(gpu.whist)[..., lo:hi], np.asarray(nat.whist)[..., lo:hi], "whist" + (g and "_" + g))
    if composed:  # the worst group under the preset names too
        res["hist"] = max(v for k, v in res.items() if k.startswith("hist_"))
        res["whist"] = max(v for k, v in res.items() if k.startswith("whist_"))
    touching = int(np.sum(np.any(b != 0, axis=1)))
    walls = int(np.sum(np.asarray(nat.wovl) > 0))
    res.update(pairs=len(hn), touching=touching, wall_contacts=walls)
    assert touching > 100 and walls > 20, res
    if composed:
        # contacts kept past δ = 0 (jkr, touch flag set, δ_sep < δ < 0), in the native result
        x, r = np.asarray(nat.x), np.asarray(nat.rad)
        i = np.repeat(np.arange(nat.n), np.diff(nat.off))
        j = np.asarray(nat.nbr)[: len(i)]
        apart = np.linalg.norm(x[i] - x[j], axis=1) >= r[i] + r[j]
        kept = int(np.sum(apart & (np.asarray(nat.hist)[: len(i), 8] == 1.0)))
        from hopperflow.model.walls import wall_gap

        wkept = 0
        wm = np.asarray(nat.wmask)
        for q, e in zip(*np.nonzero(np.asarray(nat.whist)[:, :, 8] == 1.0)):
            if not (int(wm[q]) >> int(e)) & 1:
                continue  # (a history outside the candidate mask is not read)
            ok, gap, *_ = wall_gap(nat.walls, int(e), x[q, 0], x[q, 1], x[q, 2], r[q])
            wkept += int(ok and gap >= 0.0)
        res.update(placed=placed, kept_apart=kept, wall_kept_apart=wkept)
        assert kept >= 5 and wkept >= 2, res
        assert np.abs(b[:, 4:8]).max() > 0 and np.abs(b[:, 3]).max() > 0, "no rolling / twisting history"
        assert np.abs(np.asarray(nat.tq)).max() > 0
    return res


def candidates(law: str = "hertz_history", n: str = "300") -> dict:
    """Wall candidates after a rebuild: the GPU engine's masks equal the native engine's
    (closed-extent rule, wall_reach < r + skin, docs/physics.md), sphere by sphere (matched by the
    state table's pid); and the old face-region rule (wall_gap < skin) gives other masks on
    this bed, so the check tells the two rules apart. Built with the generic constructor
    ``GpuSimulation(state, walls, law, dt)`` (no scenario)."""
    from hopperflow.engines.gpu.simulation import GpuSimulation
    from hopperflow.engines.native.simulation import LawSetup
    from hopperflow.model.walls import hopper_walls, wall_gap

    s = load_scenario("quick", SMALL + _law(law))
    bed = _static_bed(s, int(n), 11)
    model = hopper_walls(s.hopper)
    law_setup = LawSetup.from_scenario(s)
    dt = 1e-5
    nat = Simulation(bed, model, law_setup, dt, threads=1)
    gpu = GpuSimulation(bed, model, law_setup, dt)
    assert gpu.n == nat.n == int(n)
    on = np.argsort(nat.pid)
    og = np.argsort(gpu.pid)
    assert np.array_equal(nat.pid[on], gpu.pid[og])
    mn, mg = np.asarray(nat.wmask)[on], np.asarray(gpu.wmask)[og]
    assert np.array_equal(mn, mg), int(np.sum(mn != mg))
    # the old rule on the same positions
    x, r, w = nat.x[on], nat.rad[on], nat.walls
    old = np.zeros(len(x), np.int64)
    for i in range(len(x)):
        for e in range(w.shape[0]):
            ok, gap, *_ = wall_gap(w, e, x[i, 0], x[i, 1], x[i, 2], r[i])
            if ok and gap < nat.skin:
                old[i] |= 1 << e
    differ = int(np.sum(old != mg))
    assert differ > 0, "the bed does not tell the closed-extent rule from the face-region rule"
    return dict(candidates=int(sum(bin(int(m)).count("1") for m in mg)), differ_from_face_rule=differ)


def own_scalar_law() -> dict:
    """A law with its own scalar force function is refused by the GPU engine with one clear
    line (its device kernels are compiled for the built-in laws), before any device work."""
    import dataclasses

    from hopperflow.engines.base import SimulationError
    from hopperflow.engines.gpu.simulation import GpuSimulation
    from hopperflow.engines.native.simulation import LawSetup
    from hopperflow.model.contact import laws
    from hopperflow.model.contact.registry import get_law
    from hopperflow.model.walls import hopper_walls

    s = load_scenario("quick", SMALL)
    base = LawSetup.from_scenario(s)
    toy = dataclasses.replace(get_law("hertz_history"), name="toy_law", scalar=laws.contact_force)
    try:
        GpuSimulation(None, hopper_walls(s.hopper), LawSetup(toy, base.pp, base.pw), 1e-5, max_diameter=0.05)
    except SimulationError as err:
        msg = str(err)
        assert "toy_law" in msg and "--engine native" in msg and "\n" not in msg, msg
        return dict(message=msg)
    raise AssertionError("a law with its own scalar was accepted")


def _tiny(law, extra=()):
    return load_scenario(
        "quick",
        SMALL
        + _law(law)
        + [
            "particles.count=100",
            "protocol.fill_time=0.2",
            "protocol.run_time=0.2",
            "output.sample_interval=0.05",
            "protocol.stop_when_empty=false",
            "particles.diameter=0.06",
            "hopper.outlet_diameter=0.25",
            "material.youngs_modulus=1e6",
            "name='tiny'",
        ]
        + list(extra),
    )


def discharge(law: str, engine: str, seed: str = "12345") -> dict:
    """A short fill and discharge through the whole protocol; the inserted count and the mass
    discharged."""
    import tempfile

    from hopperflow.workflows.api import run_scenario
    from hopperflow.workflows.runner import read_timeseries

    if engine == "gpu-mixed":  # the mixed-precision option (histories in float32)
        import os

        os.environ["HOPPERFLOW_GPU_PRECISION"] = "mixed"
        engine = "gpu"
    s = _tiny(law, [f"engine.name='{engine}'", f"protocol.seed={seed}"])
    with tempfile.TemporaryDirectory() as tmp:
        res = run_scenario(s, Path(tmp) / "run")
        ts = read_timeseries(Path(tmp) / "run" / "timeseries.csv")
        versions = json.loads((Path(tmp) / "run" / "versions.json").read_text())
    sm = res.summary
    return dict(
        inserted=sm["particles_inserted"],
        discharged=float(ts["discharged_mass_kg"][-1]),
        engine=sm["engine"],
        device=sm["engine_info"].get("device"),
        steps=sm["particle_steps"],
        versions_device=versions.get("gpu_device"),
        versions_engine=versions.get("engine"),
        precision=sm["engine_info"].get("precision", "float64"),
    )


def resume(law: str, n: str = "80") -> dict:
    """Advance, take the checkpoint state, advance more (skin rebuilds and a re-sort); a new GPU
    simulation loaded from that state follows the same trajectory bit for bit, and the native
    engine loaded from it follows the same physics."""
    from hopperflow.engines.gpu.simulation import GpuSimulation

    def copy(st):
        return {k: np.array(v) if isinstance(v, np.ndarray) else v for k, v in st.items()}

    s = load_scenario("quick", SMALL + _law(law))
    bed = _static_bed(s, int(n), 8)
    a = GpuSimulation(s)
    a.add_particles(bed)
    a.wallset.set_cap(False)
    a.full_rebuild()
    a.advance(6)
    st = copy(a.state())
    reb0 = a.rebuilds
    a.advance(6)
    xa = np.array(a.x)
    a.full_rebuild()
    a.advance(4)
    b = GpuSimulation(s)
    b.load_state(copy(st))
    b.advance(6)
    b.full_rebuild()
    b.advance(4)
    for name in ("x", "v", "w", "f", "tq", "whist", "pid", "off", "nbr", "hist"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert a.rebuilds == b.rebuilds and a.steps == b.steps and a.rebuilds - reb0 > 2
    # the GPU state on the native engine: the same physics (round-off apart: sums in another order)
    c = Simulation(s, threads=1)
    c.load_state(copy(st))
    assert np.array_equal(c.pid, st["pid"]) and sorted(st["pid"]) == list(range(1, int(n) + 1))
    c.advance(6)
    err = float(np.abs(c.x - xa).max())
    assert err < 1e-12, err
    return dict(rebuilds=a.rebuilds - reb0, native_vs_gpu_dx=err)


def bed(law: str, n: str = "80") -> dict:
    """A bed with its contact history saved by the GPU engine (bed_with_history, what bed.npz
    holds) starts the native engine and the GPU engine alike (histories restored, not zero)."""
    from hopperflow.engines.gpu.simulation import GpuSimulation

    s = load_scenario("quick", SMALL + _law(law))
    a = GpuSimulation(s)
    a.add_particles(_static_bed(s, int(n), 9))
    a.advance(8)
    a.full_rebuild()
    saved = a.bed_with_history()
    assert np.abs(saved.extra["pair_hist"]).max() > 0 and np.abs(saved.extra["wall_hist"]).max() > 0
    c = Simulation(s, threads=1)
    c.add_particles(saved)
    b = GpuSimulation(s)
    b.add_particles(saved)
    hn = _pair_dict(c.off, c.nbr, c.hist)
    hg = _pair_dict(b.off, b.nbr, b.hist)
    assert set(hn) == set(hg)
    assert all(np.array_equal(hn[k], hg[k]) for k in hn), "restored pair histories differ"
    assert np.array_equal(c.whist, b.whist) and np.abs(b.hist).max() > 0
    c.advance(6)
    b.advance(6)
    err = float(np.abs(c.x - b.x).max())
    assert err < 1e-12, err
    return dict(pairs=len(hn), native_vs_gpu_dx=err)


def chunks(law: str, n: str = "80") -> dict:
    """advance(12) and advance(5) + advance(7) leave the same GPU state bit for bit (the driver
    steps a sample interval in wall-time sized chunks, docs/analysis.md), skin rebuilds included."""
    from hopperflow.engines.gpu.simulation import GpuSimulation

    s = load_scenario("quick", SMALL + _law(law))
    bed = _static_bed(s, int(n), 8)
    sims = []
    for parts in ((12,), (5, 7), (1, 1, 10)):
        g = GpuSimulation(s)
        g.add_particles(bed)
        g.wallset.set_cap(False)
        g.full_rebuild()
        for k in parts:
            g.advance(k)
        sims.append(g)
    a = sims[0]
    for b in sims[1:]:
        for name in ("x", "v", "w", "f", "tq", "whist", "off", "nbr", "hist"):
            assert np.array_equal(getattr(a, name), getattr(b, name)), name
        assert a.rebuilds == b.rebuilds and a.steps == b.steps
    return dict(rebuilds=a.rebuilds, steps=a.steps)


def _falling_bed(n, d, rng):
    """n spheres of diameter d (m) on a loose grid in the cylinder (spacing 0.98 d: light
    contacts), falling at about 1 m/s with a random part and random spins."""
    k = int(np.ceil(np.sqrt(n))) + 1
    g = (np.arange(k) - 0.5 * (k - 1)) * 0.98 * d
    X, Y = np.meshgrid(g, g, indexing="ij")
    xy = np.column_stack([X.ravel(), Y.ravel()])
    xy = xy[np.hypot(xy[:, 0], xy[:, 1]) < 0.3 - d]
    pts = []
    layer = 0
    while len(pts) < n:
        for p in xy:
            pts.append((p[0], p[1], 0.05 + layer * 0.98 * d))
        layer += 1
    x = np.array(pts[:n])
    v = rng.normal(scale=0.2, size=(n, 3))
    v[:, 2] -= 1.0
    w = rng.normal(scale=5.0, size=(n, 3))
    return ParticleSet(x, np.full(n, d), np.full(n, 2500.0), v, w)


def steploop(
    law: str = "hertz_history", n: str = "40", steps: str = "40", precision: str = "float64", lists: str = "full"
) -> dict:
    """The step loop without a host read per step (kernels.run_steps): the same trajectory and
    the same skin rebuilds as the native engine over ``steps`` steps with several rebuilds
    (spheres falling at ~1 m/s, Δt = 1e-4 s, skin 2 mm: a rebuild every ~10 steps), and the host
    read the device's gate only once per batch (a rebuild or the end of the advance): far fewer
    reads than steps, where the loop before docs/gpu.md read it every step. With precision "mixed"
    (histories stored in float32): the same rebuilds, positions within 1e-9 m and velocities
    within 1e-5 (relative) of the native float64 run. ``lists`` "half": the half list with
    atomics (its force zeroing gated as well)."""
    from hopperflow.engines.gpu.simulation import GpuSimulation
    from hopperflow.engines.native.simulation import LawSetup
    from hopperflow.model.walls import hopper_walls

    s = load_scenario("quick", SMALL + _law(law))
    bed = _falling_bed(int(n), 0.05, np.random.default_rng(21))
    model = hopper_walls(s.hopper)
    law_setup = LawSetup.from_scenario(s)
    kw = dict(skin=0.002)
    nat = Simulation(bed, model, law_setup, 1e-4, threads=1, **kw)
    gpu = GpuSimulation(bed, model, law_setup, 1e-4, precision=precision, half_list=lists == "half", **kw)
    r0n, r0g = nat.rebuilds, gpu.rebuilds
    k = int(steps)
    for part in (k // 2, k - k // 2):  # two advances (two samples)
        nat.advance(part)
        gpu.advance(part)
    err = float(np.abs(np.asarray(gpu.x) - np.asarray(nat.x)).max())
    errv = float(np.abs(np.asarray(gpu.v) - np.asarray(nat.v)).max() / np.abs(np.asarray(nat.v)).max())
    reb_n, reb_g = nat.rebuilds - r0n, gpu.rebuilds - r0g
    st = dict(gpu.step_stats)
    assert reb_n == reb_g and reb_g >= 2, (reb_n, reb_g)
    tol_x, tol_v = (1e-12, 1e-12) if precision == "float64" else (1e-9, 1e-5)
    assert err < tol_x and errv < tol_v, (err, errv)
    touching = int(np.sum(np.any(np.asarray(nat.hist) != 0, axis=1)))
    assert touching > 0, "no contact in the bed"
    # one read per rebuild and per advance's end, and at most one more per batch that ran out
    assert st["steps"] == k and st["gate_reads"] <= 2 * (reb_g + 2), st
    assert st["gate_reads"] < k // 2, st
    return dict(rebuilds=reb_g, dx=err, dv=errv, touching=touching, **st)


def memory_refusal(count: str = "400000", free: str = "67108864") -> dict:
    """GpuSimulation(scenario) with ``free`` bytes of device memory free (injected through
    HOPPERFLOW_GPU_FREE_BYTES): refused at set-up (before any sphere is inserted) when the
    estimate exceeds it, with one line naming particles.count, the estimate and the free memory."""
    import os

    from hopperflow.engines.base import SimulationError
    from hopperflow.engines.gpu import memory as GM
    from hopperflow.engines.gpu.simulation import GpuSimulation

    os.environ[GM.FREE_ENV] = free
    s = load_scenario("quick", SMALL + [f"particles.count={count}"])
    try:
        sim = GpuSimulation(s)
    except SimulationError as err:
        msg = str(err)
        assert "\n" not in msg, msg
        return dict(refused=True, message=msg)
    assert sim.n == 0
    return dict(refused=False, message="")


def bad_precision(value: str = "half") -> dict:
    """An unknown precision is refused by name (the argument and HOPPERFLOW_GPU_PRECISION)."""
    import os

    from hopperflow.engines.base import SimulationError
    from hopperflow.engines.gpu.simulation import PRECISION_ENV, GpuSimulation

    s = load_scenario("quick", SMALL)
    msgs = []
    for how in ("argument", "environment"):
        try:
            if how == "argument":
                GpuSimulation(s, precision=value)
            else:
                os.environ[PRECISION_ENV] = value
                GpuSimulation(s)
        except SimulationError as err:
            msgs.append(str(err))
            continue
        raise AssertionError(f"precision {value!r} by {how} was accepted")
    os.environ[PRECISION_ENV] = "mixed"
    assert GpuSimulation(s).hist_dtype == np.float32
    return dict(messages=msgs)


if __name__ == "__main__":
    name, *args = sys.argv[1:]
    print(json.dumps({name: globals()[name](*args)}))
