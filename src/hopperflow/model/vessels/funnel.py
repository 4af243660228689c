"""``hall`` and ``carney``: the flowmeter funnels of ASTM B213 (Hall) and ASTM B964 (Carney).

Both standards time 50 g of powder through a calibrated funnel (ASTM B213, "Standard Test Methods
for Flow Rate of Metal Powders Using the Hall Flowmeter Funnel"; ISO 4490 is the same funnel;
ASTM B964, "... Using the Carney Funnel", the same funnel body with a wider orifice, for powders
that do not flow through the Hall orifice). The funnel is a 60° cone (included angle) ending in a
short cylindrical throat, the orifice:

===================  ==========  ============  ==============================================
field                Hall        Carney        source
===================  ==========  ============  ==============================================
``outlet_diameter``  2.5 mm      5.0 mm        metric orifices (see below)
``outlet_length``    3.2 mm      3.2 mm        the throat, 0.125 in (the standards' figure)
``cone_angle``       60°         60°           the included angle of the cone
``cylinder_radius``  25 mm       25 mm         **assumed**: the cone's upper radius
``cylinder_height``  20 mm       20 mm         **not in the standard**: the fill column
``box_margin``       5 mm        5 mm          the domain box around the funnel
===================  ==========  ============  ==============================================

The orifices are the metric ones (ISO 4490: 2.5 mm); ASTM B213 and B964 state 0.100 in
(2.54 mm) and 0.200 in (5.08 mm): set ``outlet_diameter`` for the inch funnels.
Every value is a default: a field given in ``[hopper]`` wins. The orifice, its throat and the cone
angle are the controlling dimensions (the standards calibrate the funnel with a reference powder,
not by its outer dimensions); the cone's upper radius was not taken from the standards' figure
(50 mm upper diameter is an assumption; set ``cylinder_radius`` to your funnel's) and matters
only through the fill height. The cone height follows from the angle,
cone_height = (R − D/2) / tan 30° (a given ``cone_height`` must agree).

The simulated vessel is the conical–cylindrical hopper of these dimensions
(:func:`hopperflow.model.walls.hopper_walls`): throat (the outlet pipe) → cone → a fill
column above the cone's rim, where spheres are inserted (the lab pours the powder in from
above; the column is the simulation's pouring space). Volume of the cone between the orifice
and the rim: π h (r² + r R + R²) / 3.
"""

from __future__ import annotations

from ..walls import WallModel, hopper_walls
from .conical import derive_cone_height

HALL_ORIFICE_M = 2.5e-3  # ASTM B213 / ISO 4490
CARNEY_ORIFICE_M = 5.0e-3  # ASTM B964
THROAT_LENGTH_M = 3.2e-3  # 0.125 in
CONE_ANGLE_DEG = 60.0  # included angle
UPPER_RADIUS_M = 25.0e-3  # assumed (not a controlling dimension)
FILL_COLUMN_M = 20.0e-3  # the simulation's pouring space above the rim
BOX_MARGIN_M = 5.0e-3
FUNNEL_SAMPLE_KG = 0.050  # the standards' test portion: flow time in s / 50 g


def _resolve(d: dict, orifice: float) -> dict:
    d.setdefault("outlet_diameter", orifice)
    d.setdefault("outlet_length", THROAT_LENGTH_M)
    d.setdefault("cylinder_radius", UPPER_RADIUS_M)
    d.setdefault("cylinder_height", FILL_COLUMN_M)
    d.setdefault("box_margin", BOX_MARGIN_M)
    d.setdefault("cone_angle", CONE_ANGLE_DEG)
    return derive_cone_height(d)


def resolve_hall(d: dict) -> dict:
    """The Hall funnel's defaults (module table) under the fields given."""
    return _resolve(d, HALL_ORIFICE_M)


def resolve_carney(d: dict) -> dict:
    """The Carney funnel's defaults (module table) under the fields given."""
    return _resolve(d, CARNEY_ORIFICE_M)


def build(h) -> WallModel:
    """Throat, cone, fill column, the orifice's and the cone's rims, the removable cap under the
    throat and the top cover: every element a segment, rim or disc of the kernels and the LAMMPS
    translation."""
    return hopper_walls(h)
