"""The small command-line things of issue 17: --version, a help text on every option, `plot`
with units from the FMUs' model descriptions, a time window, the run's title and --format,
closest-name suggestions, and `esoservo study --format`."""
import argparse
import re
import xml.etree.ElementTree as ET

import pytest

from conftest import python_fmus
from esoservo.cli import main
from conftest import FMUS, SCENARIOS

CASE = SCENARIOS / "case1_ofceso.toml"


@pytest.fixture(scope="module", autouse=True)
def paper_fmus():
    return python_fmus(FMUS)   # built once per session (conftest)


def test_version(capsys):
    from importlib.metadata import version
    with pytest.raises(SystemExit) as stop:
        main(["--version"])
    assert stop.value.code == 0 and capsys.readouterr().out.strip() == f"esoservo {version('esoservo')}"


def test_every_option_and_argument_has_help(monkeypatch):
    seen = {}

    def capture(self, *args, **kwargs):
        seen["parser"] = self
        raise SystemExit(0)
    monkeypatch.setattr(argparse.ArgumentParser, "parse_args", capture)
    with pytest.raises(SystemExit):
        main(["run"])
    parser = seen["parser"]
    missing = []
    subs = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for name, sub in [("esoservo", parser)] + list(subs.choices.items()):
        for action in sub._actions:
            if isinstance(action, (argparse._HelpAction, argparse._SubParsersAction)):
                continue
            if not action.help:
                missing.append(f"{name} {'/'.join(action.option_strings) or action.dest}")
    for choice in subs._choices_actions:
        if not choice.help:
            missing.append(f"command {choice.dest}")
    assert not missing, missing


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    assert main(["run", str(CASE), "--set", "simulation.stop_time=0.4", "--out", str(out),
                 "--no-progress"]) == 0
    return out


def svg_texts(path):
    return [t.text or "" for t in ET.parse(path).iter() if t.tag.endswith("text")] or \
        re.findall(r"<!-- (.*?) -->", path.read_text())


def test_plot_has_units_a_window_the_run_title_and_svg(run_dir, capsys):
    svg = run_dir / "z1.svg"
    rc = main(["plot", str(run_dir / "result.csv"), "controller.z1", "controller.u", "--from", "0.1",
               "--to", "0.3", "-o", str(svg)])
    assert rc == 0, capsys.readouterr().err
    text = svg.read_text()
    assert text.lstrip().startswith("<?xml") and "<svg" in text
    # matplotlib's SVG keeps each text as a comment beside its glyphs
    labels = re.findall(r"<!-- (.*?) -->", text)
    assert "controller.z1 [rad]" in labels and "controller.u [V]" in labels
    assert "Case 1, OFCESO" in labels and not any("result.csv" in x for x in labels)
    # the window: the time axis' tick labels (the numbers just before its label) span 0.1 .. 0.3 s
    ticks = []
    for x in reversed(labels[:labels.index("time [s]")]):
        if not re.fullmatch(r"[-\d.]+", x):
            break
        ticks.append(float(x))
    assert ticks and min(ticks) >= 0.1 - 1e-9 and max(ticks) <= 0.3 + 1e-9
    png = run_dir / "z1.png"
    assert main(["plot", str(run_dir / "result.csv"), "controller.z1", "--title", "mine",
                 "-o", str(png)]) == 0
    import matplotlib.image
    assert matplotlib.image.imread(png).shape[1] >= 1400     # 200 dpi: 1500 px across


def test_plot_suggests_the_closest_column_and_checks_the_window(run_dir, capsys):
    assert main(["plot", str(run_dir / "result.csv"), "controller.Z1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "did you mean controller.z1?" in err[0]
    assert main(["plot", str(run_dir / "result.csv"), "--from", "0.3", "--to", "0.1"]) == 2
    assert "--from 0.3 s is not before --to 0.1 s" in capsys.readouterr().err


def test_a_study_misspelt_variable_suggests_the_right_one(tmp_path):
    from esoservo import study as st
    path = tmp_path / "s.toml"
    path.write_text(f'scenario = "{CASE}"\n[[factor]]\nname = "w0"\nkey = "controller.W0"\nvalues = [1e3]\n')
    with pytest.raises(st.StudyError, match=r"did you mean controller\.w0\?$"):
        st.load_study(path)
