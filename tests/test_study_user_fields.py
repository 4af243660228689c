"""A study never changes a field the user set (docs/analysis.md): where the study's own rule (the D/d
series, a [[psd]] diameter ratio) needs to set a field the user also set, loading the study is an
error naming both."""

import pytest

from hopperflow.workflows.study import StudyError, load_study

HEAD = 'name = "s"\nbase = "quick"\n'
PSD = '[[psd]]\nlabel = "20-75um"\nfile = "psd_20-75um.csv"\ndiameter_ratio = 10\nseeds = [1]\n'


def study(tmp_path, text, head=HEAD):
    f = tmp_path / "s.toml"
    f.write_text(head + text)
    return f


def test_psd_scale_set_by_the_user_is_never_replaced_by_auto(tmp_path):
    f = study(tmp_path, 'set = { "particles.psd.file" = "psd_20-75um.csv", "particles.psd.scale" = 1.0 }\n' + PSD)
    with pytest.raises(StudyError) as err:
        load_study(f)
    msg = str(err.value)
    assert "[[psd]] '20-75um': diameter_ratio = 10" in msg and "particles.psd.scale = 1.0" in msg
    assert "the study's 'set'" in msg and "remove one" in msg


def test_psd_table_scale_conflicts_with_its_diameter_ratio(tmp_path):
    with pytest.raises(StudyError, match=r"diameter_ratio = 10 .* conflicts with particles.psd.scale = 2.0"):
        load_study(study(tmp_path, PSD + "scale = 2.0\n"))


def test_diameter_set_by_the_user_conflicts_with_the_series(tmp_path):
    f = study(tmp_path, 'set = { "particles.diameter" = 0.1 }\ndiameter_ratios = [5, 8]\n')
    with pytest.raises(StudyError) as err:
        load_study(f)
    msg = str(err.value)
    assert "'diameter_ratios' = [5, 8]" in msg and "particles.diameter = 0.1" in msg


def test_base_table_psd_field_conflict_and_kept_fields(tmp_path):
    base = '[base]\npreset = "quick"\n[base.particles.psd]\nkind = "sieve"\nfile = "psd_32-75um.csv"\nunit = "um"\n'
    with pytest.raises(StudyError, match=r"sets file = .*psd_20-75um.csv.* but particles.psd.file = 'psd_32-75um.csv'"):
        load_study(study(tmp_path, PSD + base, head='name = "s"\n'))
    # the same file in both: no conflict; the user's unit stays
    st = load_study(study(tmp_path, PSD + base.replace("32-75um", "20-75um"), head='name = "s"\n'))
    (c,) = [c for c in st.cases if c.kind == "psd"]
    assert c.scenario["particles"]["psd"]["unit"] == "um" and c.scenario["particles"]["psd"]["scale"] == "auto"


def test_no_user_field_no_error(tmp_path):
    st = load_study(study(tmp_path, "diameter_ratios = [5]\n" + PSD))
    assert [c.kind for c in st.cases] == ["series", "psd"]
    assert st.cases[1].scenario["particles"]["psd"]["scale"] == "auto"
