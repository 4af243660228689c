"""`study paper --dry-run --engine gpu` and the GPU speed the device check measures (docs/gpu.md):
the figure from benchmarks/gpu_speed.json once a device wrote it, "provisional" until then."""

import json

from hopperflow.present.tables import dry_run_text
from hopperflow.workflows import study as S
from hopperflow.workflows.study import dry_run_data


def _write(path, **kw):
    d = {
        "device": "NVIDIA H100 80GB HBM3",
        "simulator": False,
        "measured_utc": "2027-01-01 10:00 UTC",
        "command": "bash benchmarks/gpu_check.sh",
        "particle_steps_per_s": 1.25e9,
        "source": "paper D/d=10 case through the whole protocol",
    }
    d.update(kw)
    path.write_text(json.dumps(d))
    return path


def test_speed_file_read_only_when_measured_on_a_device(tmp_path):
    assert S.gpu_speed_from_file(tmp_path / "missing.json") is None
    assert S.gpu_speed_from_file(_write(tmp_path / "sim.json", simulator=True)) is None
    assert S.gpu_speed_from_file(_write(tmp_path / "none.json", particle_steps_per_s=None)) is None
    assert S.gpu_speed_from_file(_write(tmp_path / "zero.json", particle_steps_per_s=0)) is None
    (tmp_path / "bad.json").write_text("{not json")
    assert S.gpu_speed_from_file(tmp_path / "bad.json") is None
    thr, src = S.gpu_speed_from_file(_write(tmp_path / "gpu_speed.json"))
    assert thr == 1.25e9 and "measured on NVIDIA H100 80GB HBM3" in src and "gpu_speed.json" in src


def test_dry_run_says_provisional_until_measured_then_uses_the_measured_speed(tmp_path, monkeypatch):
    st = S.load_study("paper", engine="gpu")
    if S.gpu_speed_from_file() is None:  # no device has written benchmarks/gpu_speed.json yet
        text = dry_run_text(dry_run_data(st), 200)
        line = next(ln for ln in text.splitlines() if "throughput gpu" in ln)
        assert "provisional" in line
    thr, src = S.gpu_speed_from_file(_write(tmp_path / "gpu_speed.json"))
    monkeypatch.setitem(S.THROUGHPUT_PARTICLE_STEPS_PER_S, "gpu", thr)
    monkeypatch.setitem(S.THROUGHPUT_SOURCE, "gpu", src)
    data = dry_run_data(st)
    assert data["throughput_particle_steps_per_s"]["gpu"] == 1.25e9
    c = S.estimate_cost(st.cases[0].scenario, st.cases[0].name)
    assert c.wall_time_s["gpu"] == c.particle_steps / 1.25e9
    text = dry_run_text(data, 200)
    line = next(ln for ln in text.splitlines() if "throughput gpu" in ln)
    assert "measured on NVIDIA H100" in line and "provisional" not in line
