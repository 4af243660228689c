"""A sphere that leaves the outlet and goes round the pipe's free end (the bottom rim) onto the
outside of the pipe — what a JKR-cohesive sphere does, held by the rim while it swings round —
touches the pipe's back face (model/walls.py, _wall_gap: a segment or disc is a thin shell).

Before, the back side within r of the face read as a contact of the front face: an overlap
r − s ≈ a whole diameter and a push through the wall (the Hall funnel's JKR discharge stopped
with "an overlap reached 0.999 of a particle diameter" when the first spheres left the throat).
"""

import math

import numpy as np
import pytest

from hopperflow.engines.native.simulation import LawSetup, Simulation
from hopperflow.io.particles import ParticleSet
from hopperflow.model import materials as mat
from hopperflow.model.contact.model import H_TOUCH, ModelChoice
from hopperflow.model.contact.registry import get_law
from hopperflow.model.scenario import Material
from hopperflow.model.walls import DISC, RIM, SEGMENT, W_TYPE, Disc, profile_walls, wall_gap

R_PIPE, Z_EXIT, L_PIPE = 1.25e-3, -0.0114, 3.2e-3  # the hall preset's outlet pipe (m)
RAD, RHO = 1.1e-4, 3000.0  # a coarse-grained Hall sphere (m, kg/m^3)
E, NU, REST, MU, GAMMA = 1.0e6, 0.33, 0.5, 0.5, 2.0e-5  # the hall material, JKR γ (J/m^2)


def _pipe():
    """The outlet pipe: one vertical segment facing the axis and the rim at its free lower end."""
    return profile_walls([(R_PIPE, Z_EXIT), (R_PIPE, Z_EXIT + L_PIPE)], ["outlet_pipe"], cap=False)


def _box():
    return np.array([[-0.004, 0.004], [-0.004, 0.004], [Z_EXIT - 0.002, Z_EXIT + L_PIPE + 0.001]])


def test_back_face_gap_is_the_distance_to_the_face():
    """Outside the pipe, above its free end, at ρ = R + 0.9 r: gap = 0.9 r − r = −0.1 r with the
    normal pointing away from the axis (not −1.9 r towards it); inside the same: as before."""
    model = _pipe()
    walls = model.pack().elements
    seg = int(np.nonzero(walls[:, W_TYPE] == SEGMENT)[0][0])
    z = Z_EXIT + 0.5 * L_PIPE
    for side, rho, gap_expected, n_r in (
        (+1, R_PIPE - 0.9 * RAD, -0.1 * RAD, -1.0),
        (-1, R_PIPE + 0.9 * RAD, -0.1 * RAD, 1.0),
    ):
        x, y = rho * math.cos(0.3), rho * math.sin(0.3)
        ok, gap, nx, ny, nz = wall_gap(walls, seg, x, y, z, RAD)
        assert ok, side
        assert gap == pytest.approx(gap_expected, rel=1e-9, abs=1e-18), side
        assert (nx, ny, nz) == pytest.approx((n_r * math.cos(0.3), n_r * math.sin(0.3), 0.0), abs=1e-12), side
        # the NumPy twin (offline analysis) agrees
        v, g, n = model.elements[seg].gap(np.array([x]), np.array([y]), np.array([z]), RAD)
        assert v[0] and g[0] == pytest.approx(gap, rel=1e-12) and n[0] == pytest.approx((nx, ny, nz), abs=1e-12)
    # beyond r behind the face: no contact (as before)
    assert not wall_gap(walls, seg, R_PIPE + 1.01 * RAD, 0.0, z, RAD)[0]


def test_back_face_meets_the_rim_continuously():
    """Just below and just above the free end, outside the pipe: the rim's gap (distance to the
    edge circle − r) and the segment's back-face gap agree (no jump of ~2 r at the rim level)."""
    walls = _pipe().pack().elements
    seg = int(np.nonzero(walls[:, W_TYPE] == SEGMENT)[0][0])
    rim = int(np.nonzero(walls[:, W_TYPE] == RIM)[0][0])
    rho, eps = R_PIPE + 0.95 * RAD, 1e-12
    ok_r, g_r, *_ = wall_gap(walls, rim, rho, 0.0, Z_EXIT - eps, RAD)
    ok_s, g_s, *_ = wall_gap(walls, seg, rho, 0.0, Z_EXIT + eps, RAD)
    assert ok_r and ok_s
    assert g_s == pytest.approx(g_r, abs=1e-9 * RAD)
    assert g_s == pytest.approx(-0.05 * RAD, rel=1e-9)


def test_disc_back_face():
    """A disc seen from behind within r: gap |s| − r, normal reversed (the cap from below)."""
    walls = Disc("cap", Z_EXIT, R_PIPE, 1.0).pack()[None, :]
    assert walls[0, W_TYPE] == DISC
    ok, gap, nx, ny, nz = wall_gap(walls, 0, 0.0, 0.0, Z_EXIT - 0.8 * RAD, RAD)
    assert ok and gap == pytest.approx(-0.2 * RAD, rel=1e-9) and nz == -1.0


def _jkr_law():
    choice = ModelChoice(
        normal="jkr", damping="coeff_restitution", tangential="mindlin", values={"surface_energy": GAMMA}
    ).validate()
    e_star = mat.effective_modulus(E, NU, E, NU)
    g_star = mat.effective_shear_modulus(E, NU, E, NU)
    cm = choice.coefficients(e_star, g_star, REST, MU, wall=False)
    cw = choice.coefficients(e_star, g_star, REST, MU, wall=True)
    return LawSetup(get_law("composed"), cm, cw, choice)


@pytest.mark.slow  # compiles the composed (JKR) force kernels (~40 s)
def test_jkr_sphere_round_the_free_end_onto_the_outer_face():
    """A JKR sphere touching the rim outside the pipe, 0.2 r below the free end, under a body
    force (−2, 0, 2) m/s² that presses it against the pipe and drives it up (what the neighbours'
    push and its momentum did in the funnel): it rolls round the rim onto the pipe's outer face.
    The overlap stays that of a resting contact (< 1 % of d; before: ~0.99 d at the rim's level,
    and a push through the pipe)."""
    law = _jkr_law()
    dz = -0.2 * RAD
    dist = 0.9999 * RAD  # 1e-4 r into the rim (JKR's zero-load overlap is ~1.5e-4 r here)
    x0 = np.array([[R_PIPE + math.sqrt(dist * dist - dz * dz), 0.0, Z_EXIT + dz]])
    p = ParticleSet(x0, np.array([2 * RAD]), RHO, np.zeros((1, 3)), np.zeros((1, 3)))
    sim = Simulation(p, _pipe(), law, 2e-6, box=_box(), gravity=(-2.0, 0.0, 2.0), threads=1)
    worst = 0.0
    for _ in range(45):  # 45 × 100 steps × 2 µs = 9 ms: the centre rises to ~0.25 r above the rim
        sim.step(100)
        worst = max(worst, sim.take_max_overlap())
    rho = math.hypot(sim.x[0, 0], sim.x[0, 1])
    seg = int(np.nonzero(sim.walls[:, W_TYPE] == SEGMENT)[0][0])
    assert sim.x[0, 2] > Z_EXIT + 0.1 * RAD  # it went round the rim and up
    assert rho > R_PIPE  # still outside the pipe
    assert sim.whist[0, seg, H_TOUCH] == 1.0  # touching the pipe's outer face
    assert worst < 0.01


def test_preset_law_sphere_on_the_outer_face():
    """The preset kernels share the wall gap: a dry sphere resting against the pipe's outer face
    (0.02 r deep) sees that overlap, 0.01 d, not 0.99 d."""
    law = LawSetup.from_material("hertz_mindlin", Material(youngs_modulus=E, poisson_ratio=NU))
    x0 = np.array([[R_PIPE + 0.98 * RAD, 0.0, Z_EXIT + 0.5 * L_PIPE]])
    p = ParticleSet(x0, np.array([2 * RAD]), RHO, np.zeros((1, 3)), np.zeros((1, 3)))
    sim = Simulation(p, _pipe(), law, 2e-6, box=_box(), gravity=(0.0, 0.0, 0.0), threads=1)
    sim.step(1)
    assert sim.take_max_overlap() == pytest.approx(0.01, rel=1e-6)
    assert sim.v[0, 0] > 0.0  # pushed away from the axis, off the outer face


def _pipe_and_cone():
    """The outlet pipe and a 60° cone (half-angle 30°) of 2 mm height above it."""
    top = Z_EXIT + L_PIPE
    cone = (R_PIPE + 2e-3 * math.tan(math.radians(30.0)), top + 2e-3)
    return profile_walls([(R_PIPE, Z_EXIT), (R_PIPE, top), cone], ["outlet_pipe", "cone"], cap=False)


@pytest.mark.parametrize(
    ("where", "fails"),
    [("beside the exit", False), ("halfway up the pipe", False), ("outside the cone", True)],
)
def test_health_check_tells_round_the_free_end_from_through_the_wall(where, fails):
    """A sphere wholly outside the vessel (ρ > r_wall(z) + r) beside the outlet pipe came round its
    free end (legitimate with adhesion: cohesive spheres stack up along the pipe's outer face);
    outside the cone, above the pipe, it can only have passed through the wall."""
    from hopperflow.engines.native.simulation import SimulationError

    z = {"beside the exit": Z_EXIT + 0.5 * RAD, "halfway up the pipe": Z_EXIT + 0.5 * L_PIPE}.get(
        where, Z_EXIT + L_PIPE + 1.5e-3
    )
    walls = _pipe_and_cone()
    rho = float(walls.radius_at(np.array([z]))[0]) + 1.5 * RAD
    p = ParticleSet(np.array([[rho, 0.0, z]]), np.array([2 * RAD]), RHO, np.zeros((1, 3)), np.zeros((1, 3)))
    law = LawSetup.from_material("hertz_mindlin", Material(youngs_modulus=E, poisson_ratio=NU))
    box = np.array([[-0.006, 0.006], [-0.006, 0.006], [Z_EXIT - 0.002, Z_EXIT + L_PIPE + 0.003]])
    sim = Simulation(p, walls, law, 2e-6, box=box, gravity=(0.0, 0.0, 0.0), threads=1)
    sim.z_exit = Z_EXIT
    if fails:
        with pytest.raises(SimulationError, match="passed through the hopper wall"):
            sim.check_health(0.0)
    else:
        sim.check_health(0.0)
