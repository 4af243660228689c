"""Which history floats change sign when a contact is seen from the other body, and the history
transfer that negates them when a re-sort swaps the order of a pair (docs/physics.md).

Every sample re-sorts the particles by cell, so a contact's two bodies often swap their order
in the list. The tangential slip and epsd's spring torque M (the torque on the lower-index
body: the other body feels −M) are stored as seen from the lower index and must change sign
then; sds's rolling displacement R*(ω_i − ω_j) × n and the twist angle (ω_i − ω_j)·n do not
(the swap also turns n), nor do mindlin_rescale's a_prev and the touch flag.
"""

from __future__ import annotations

import numpy as np
import pytest

from hopperflow.engines.native import kernels as K
from hopperflow.engines.native import kernels_model as KM
from hopperflow.model.contact.model import H_ROLLING, H_TANGENTIAL, H_TWISTING, N_HIST, ModelChoice

SLIP = sum(1 << (H_TANGENTIAL + c) for c in range(3))
ROLL = sum(1 << (H_ROLLING + c) for c in range(3))


@pytest.mark.parametrize(
    "tangential,rolling,twisting,mask",
    [
        ("mindlin", "none", "none", SLIP),
        ("mindlin_rescale", "sds", "marshall", SLIP),  # a_prev, the sds displacement, the twist: no
        ("linear_history", "epsd", "sds", SLIP | ROLL),  # epsd's M: yes
        ("linear_nohistory", "epsd", "none", ROLL),
    ],
)
def test_flip_mask_of_a_choice(tangential, rolling, twisting, mask):
    choice = ModelChoice(
        normal="hertz", damping="viscoelastic", tangential=tangential, rolling=rolling, twisting=twisting
    )
    assert choice.flip_mask() == mask
    assert not (mask >> H_TWISTING) & 1 and not (mask >> (N_HIST - 1)) & 1


def _swap_transfer(transfer, width):
    """A pair (0, 1) stored under 0 with the row 1..width; a re-sort that swaps the two
    (perm: new → old = [1, 0]) makes old 1 the lower index: the new row, seen from it."""
    off = np.array([0, 1, 1], np.int64)
    nbr = np.array([1], np.int64)
    row = np.arange(1.0, width + 1.0)[None, :]
    perm = np.array([1, 0], np.int64)
    same = transfer(off, nbr, off, nbr, row, np.array([0, 1], np.int64))[0]
    swapped = transfer(off, nbr, off, nbr, row, perm)[0]
    return row[0], same, swapped


def test_preset_transfer_negates_the_slip_on_a_swap():
    row, same, swapped = _swap_transfer(K.transfer_history, 3)
    assert np.array_equal(same, row)
    assert np.array_equal(swapped, -row)


@pytest.mark.parametrize("rolling", ["sds", "epsd"])
def test_composed_transfer_negates_exactly_the_flipping_floats(rolling):
    choice = ModelChoice(normal="hertz", damping="viscoelastic", tangential="mindlin", rolling=rolling, twisting="sds")
    ns = KM.specialise(choice)
    row, same, swapped = _swap_transfer(ns.transfer_history, N_HIST)
    assert np.array_equal(same, row)
    mask = choice.flip_mask()
    want = np.array([-v if (mask >> c) & 1 else v for c, v in enumerate(row)])
    assert np.array_equal(swapped, want)
    rolling_part = swapped[H_ROLLING : H_ROLLING + 3]
    if rolling == "epsd":  # M on the new lower-index body is −M
        assert np.array_equal(rolling_part, -row[H_ROLLING : H_ROLLING + 3])
    else:
        assert np.array_equal(rolling_part, row[H_ROLLING : H_ROLLING + 3])
