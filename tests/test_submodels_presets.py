"""Contact sub-models (docs/physics.md): the presets ``hertz_mindlin`` and ``hertz_history`` keep their trajectories bit for
bit on the native engine after the sub-model composition was added. The reference
(tests/data/preset_trajectories.npz) was produced by tests/submodel_reference.py with the code
before docs/physics.md, contact sub-models (commit 1e18ccd)."""

import llvmlite.binding as ll
import numba
import numpy as np
import pytest

from submodel_reference import DATA, LAWS, run_preset

REF = np.load(DATA)


@pytest.mark.parametrize("law", LAWS)
def test_preset_trajectory_is_bit_identical_to_the_code_before_the_submodels(law):
    if str(REF["host_cpu"]) != ll.get_host_cpu_name() or str(REF["numba"]) != numba.__version__:
        pytest.skip(
            f"reference made on {REF['host_cpu']} with numba {REF['numba']}; this is "
            f"{ll.get_host_cpu_name()} with numba {numba.__version__} (fastmath code is CPU specific): "
            "regenerate it on this machine from the pre-issue-18 commit to compare"
        )
    got = run_preset(law)
    touching = REF[f"{law}/touching"]
    assert touching[-1].min() > 10  # the run is full of pair and wall contacts
    for key in ("x", "v", "w", "f", "tq", "hist", "nbr", "whist", "dt", "touching"):
        np.testing.assert_array_equal(got[key], REF[f"{law}/{key}"], err_msg=f"{law}: {key}")
