import os
import tempfile

import pytest

# keep numba's thread count fixed so that tests are deterministic on any machine
os.environ.setdefault("NUMBA_NUM_THREADS", "2")
# runs of the tests record their speed in a cache of their own, not the user's (hopperflow/cost.py)
os.environ.setdefault("HOPPERFLOW_CACHE_DIR", tempfile.mkdtemp(prefix="hopperflow-test-cache-"))


@pytest.fixture
def tmp_run(tmp_path):
    return tmp_path / "run"


# The fast tier, ``pytest -m "not slow"``: everything but the real engine runs. Tests that run
# whole scenarios, studies or LAMMPS are marked slow here (one list, so the test files stay as
# they are); a test file may also mark its own with @pytest.mark.slow.
SLOW_FILES = {
    "test_engine.py",
    "test_lammps_engine.py",
    "test_lammps_collision.py",
    # whole runs, studies, LAMMPS fills, the CUDA simulator and the browser
    "test_faults.py",
    "test_lammps_fill.py",
    "test_gpu.py",
    "test_fill.py",
    "test_wall_candidates.py",
    "test_snapshots_movie.py",
    "test_report_browser.py",
    "test_study.py",
    "test_lammps_snapshots.py",  # LAMMPS runs
}
SLOW_TESTS = {
    "test_real_study_regimes_and_analysis",
    "test_analyze_and_report_cli",
    "test_kill_and_resume_gives_the_same_study",
    "test_sphere_slides_then_rolls_on_incline",
    "test_energy_is_conserved_without_dissipation",
    "test_hertz_mindlin_restitution_equals_input",
    "test_real_run_regimes",  # two whole discharges
    "test_a_measurement_gets_its_lammps_column",  # a LAMMPS run
    "test_add_a_wall_shape_flat_bottomed_silo",  # compiles and runs the native engine in a silo
    "test_the_native_driver_runs_the_protocol_phases_it_is_given",  # a fill and a discharge
}


def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.path.name in SLOW_FILES or getattr(item, "originalname", item.name) in SLOW_TESTS:
            item.add_marker(pytest.mark.slow)
