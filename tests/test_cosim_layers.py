"""The FMU host layer by job (esoservo.cosim.values, fmufile, fmulog, fmi_calls, pool,
instance): what each part promises on its own, and the homes shared with the studies
(name suggestions, atomic writes, value checks)."""
import os
import shutil
import subprocess
import sys

import pytest

from conftest import FMUS, SCENARIOS

CASE = SCENARIOS / "case1_ofceso.toml"


@pytest.fixture(scope="module")
def paper_fmus():
    """The FMUs the shipped scenarios name, built where the tests' copy of them looks."""
    from conftest import python_fmus
    return python_fmus(FMUS)   # built once per session (conftest)


def test_checking_values_and_settings_loads_neither_fmpy_nor_the_master():
    code = ("import sys, esoservo.cosim.values, esoservo.cosim.settings, esoservo.cosim.errors\n"
            "print(sorted(m for m in sys.modules if m == 'fmpy' or m.startswith('fmpy.')"
            " or m in ('esoservo.cosim.master', 'esoservo.cosim.instance')))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "[]"


def test_an_fmu_file_is_parsed_once_for_the_system_and_its_instance(fmus, tmp_path, monkeypatch):
    import fmpy.model_description
    from esoservo.cosim.instance import Instance
    from esoservo.cosim.system import System
    parsed = []
    real = fmpy.model_description.read_model_description
    monkeypatch.setattr(fmpy.model_description, "read_model_description",
                        lambda path, *a, **k: parsed.append(path) or real(path, *a, **k))
    copy = tmp_path / "DCMotor.fmu"            # a file version no one has read yet
    shutil.copy(fmus["DCMotor"], copy)
    System().add("plant", copy)
    System().add("plant", copy)
    with Instance("plant", copy) as inst:
        inst.instantiate()
    assert parsed == [str(copy)]
    os.utime(copy, ns=(1, 1))                  # a new version of the file is read again
    System().add("plant", copy)
    assert len(parsed) == 2


@pytest.mark.parametrize("version", ["fmus", "fmus3"])
def test_both_fmi_versions_step_and_restore_states_through_their_adapter(version, request):
    from esoservo.cosim.instance import Instance
    path = request.getfixturevalue(version)["DCMotor"]
    with Instance("plant", path) as inst:
        inst.instantiate()
        assert inst.calls.version == (3 if version == "fmus3" else 2)
        inst.setup(0.0, 1.0)
        inst.enter_initialization()
        inst.set("u", 1.0)
        inst.exit_initialization()
        inst.do_step(0.0, 1e-3)
        state = inst.get_state()
        inst.do_step(1e-3, 1e-3)
        after_two = inst.get("omega")
        inst.set_state(state)
        inst.do_step(1e-3, 1e-3)
        assert inst.get("omega") == after_two > 0.0
        inst.free_state(state)
        assert inst.step_call == ("fmi3DoStep" if version == "fmus3" else "fmi2DoStep")


def test_a_misspelt_set_variable_suggests_the_closest_names(paper_fmus, capsys):
    from esoservo.cli import main
    assert main(["run", str(CASE), "--set", "controller.W0=1000", "--no-progress"]) == 2
    err = [x for x in capsys.readouterr().err.splitlines() if x.strip()]
    assert len(err) == 1, err
    assert "controller.W0: unknown variable" in err[0]
    assert err[0].endswith("; did you mean controller.w0?"), err[0]


def test_an_unknown_variable_far_from_every_name_suggests_none(paper_fmus):
    from esoservo.cosim import ScenarioError, load_scenario
    with pytest.raises(ScenarioError) as e:
        load_scenario(CASE, overrides={"controller.zzzzzz": "1"})
    assert "unknown variable" in str(e.value) and "did you mean" not in str(e.value)


def test_a_connection_to_a_misspelt_variable_suggests_the_right_one(fmus):
    from esoservo.cosim.system import System
    from esoservo.cosim.errors import ConfigurationError
    system = System()
    system.add("plant", fmus["DCMotor"])
    system.add("controller", fmus["ESOController"])
    with pytest.raises(ConfigurationError, match=r"did you mean controller\.u\?$"):
        system.connect("controller.U", "plant.u")


def test_a_study_record_that_fails_to_write_leaves_nothing_behind(tmp_path, monkeypatch):
    from types import SimpleNamespace
    from esoservo import study as st
    (tmp_path / "runs").mkdir()
    study = SimpleNamespace(guids={}, scenario="s.toml", metrics_definition=None)
    point = SimpleNamespace(key="k1", overrides={"plant.m": 1.0})

    def cannot_rename(src, dst):
        raise OSError(28, "No space left on device")
    monkeypatch.setattr(os, "replace", cannot_rename)
    with pytest.raises(OSError):
        st.store_record(tmp_path, study, point, {"status": "ok"})
    assert list((tmp_path / "runs").iterdir()) == []


def test_a_killed_study_leaves_no_temporary_file_in_runs(paper_fmus, tmp_path):
    from esoservo import study as st
    from test_study import TINY, quiet, write_study
    s = st.load_study(write_study(tmp_path, TINY))
    out = tmp_path / "out"
    st.run_study(s, out, workers=0, progress=False, log=quiet, limit=1)
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    left = out / "runs" / f".{s.points[0].key}.json.{dead.pid}.0badf00d.part"
    left.write_text('{"status": "o')        # what a store killed mid-write leaves
    st.run_study(s, out, workers=0, progress=False, log=quiet, limit=1)
    assert not left.exists()
    assert [p.name for p in (out / "runs").iterdir()] == [f"{s.points[0].key}.json"]


def test_a_study_checks_integers_by_their_declared_type(paper_fmus, tmp_path):
    """The one rule of cosim.values: an FMI 2 Integer holds 32 bits, and the message says the
    accepted range, as `esoservo run --set` does."""
    from esoservo import study as st
    from test_study import write_study
    path = write_study(tmp_path, '[set]\n"controller.law" = 4294967296\n'
                       '[[factor]]\nname = "w0"\nkey = "controller.w0"\nvalues = [1e3]\n')
    with pytest.raises(st.StudyError) as e:
        st.load_study(path)
    assert "controller.law: 4294967296 is outside the accepted range" in str(e.value)


def test_a_misspelt_parameter_in_a_scenario_file_suggests_the_closest_settable_names(
        paper_fmus, tmp_path):
    from esoservo.cosim import ScenarioError, load_scenario
    path = tmp_path / "mine.toml"
    path.write_text(f'extends = "{CASE}"\n[instances.controller.parameters]\nW0 = 1000.0\n')
    with pytest.raises(ScenarioError) as e:
        load_scenario(path)
    lines = str(e.value).splitlines()
    assert len(lines) == 1 and "instances.controller.parameters.W0: " in lines[0], lines
    assert lines[0].endswith("; did you mean controller.w0?"), lines[0]


def test_atomic_writes_fsync_unless_told_not_to(tmp_path, monkeypatch):
    from esoservo.base.files import atomic_write
    synced = []
    real = os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: synced.append(fd) or real(fd))
    atomic_write(tmp_path / "a.json", b"{}\n")
    atomic_write(tmp_path / "b.json", b"[]\n", durable=False)
    assert len(synced) == 1
    assert (tmp_path / "a.json").read_bytes() == b"{}\n" and (tmp_path / "b.json").read_bytes() == b"[]\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json", "b.json"]
