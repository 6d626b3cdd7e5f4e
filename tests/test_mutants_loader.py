"""Reading a study file (esoservo/study/loader.py) pinned where mutation testing
(benchmarks/mutation.py) found it loose: each of load_study's checks at its edge from both sides,
with the exact line it gives (the file, the key, what is wrong and what is accepted: the one-line
rule of bad input), every mistake of a file reported at once, and what a study that loads holds
(its factors, units, metrics, records, points and their keys) against the documented format
(esoservo/study/__init__.py) and the FMUs' model descriptions. In process and fast: the base
scenario is the paper's case 1 over FMUs built once per test session (kept across the forked
runs of mutmut, which share this process's temporary project folder)."""
import math
from pathlib import Path
from types import SimpleNamespace

import pytest

from conftest import PROJECT, SCENARIOS
from esoservo.study import loader as lo
from esoservo.study.spec import MAX_POINTS, StudyError
from esoservo.study.store import point_key, scenario_content

CASE1 = (SCENARIOS / "case1_ofceso.toml").read_text()
_FMUS = PROJECT / "mutants-fmus"   # built once per session, reused by every later test run


def our_fmus(request):
    """A folder with our three FMI 2 FMUs: the session's builds (conftest `fmus`), copied once
    into the session's project folder. mutmut runs each mutant in a fork of the process that
    ran the tests first: the folder is there already, and nothing is built again."""
    names = ("DCMotor.fmu", "ESOController.fmu", "Trajectory.fmu")
    if not all((_FMUS / n).is_file() for n in names):
        import shutil
        built = request.getfixturevalue("fmus")
        _FMUS.mkdir(exist_ok=True)
        for n in names:
            shutil.copy2(built[n.removesuffix(".fmu")], _FMUS / f".{n}")
            (_FMUS / f".{n}").replace(_FMUS / n)     # whole or not there
    return _FMUS


@pytest.fixture(scope="module")
def base(request, tmp_path_factory):
    """A folder with base.toml (case 1 over our FMUs, by absolute paths) and its variants."""
    our_fmus(request)
    folder = tmp_path_factory.mktemp("loader")
    text = CASE1.replace("../fmus/", f"{_FMUS}/")
    (folder / "base.toml").write_text(text)
    # its own [metrics] (error z1, no input) and a [spec]
    (folder / "own_metrics.toml").write_text(text + '\n[metrics]\nerror = "controller.z1"\nafter = 2.0\n')
    (folder / "spec.toml").write_text(text + "\n[spec]\nsettling_time = 1.0\nmax_error = 5e-4\n")
    (folder / "bad_spec.toml").write_text(text + "\n[spec]\nsettling_time = 1.0\n")
    # the reference instance renamed: no true error (reference.x1d is not in the system)
    (folder / "no_ref.toml").write_text(text.replace("reference", "ref"))
    # a record without the controller's gain and input: a study adds what its metrics read
    (folder / "short_record.toml").write_text(text.replace(
        '"controller.u", "controller.z1", "controller.beta_hat", "controller.xhat3",', '"controller.z1",'))
    return folder


def write(folder, body, scenario="base.toml", name="s.toml"):
    path = folder / name
    path.write_text(f'scenario = "{scenario}"\n' + body if scenario is not None else body)
    return path


def load(base, body, scenario="base.toml", **kw):
    return lo.load_study(write(base, body, scenario), **kw)


def mistakes(base, body, scenario="base.toml", **kw):
    """The lines of the StudyError, each without its "<file>: " (checked to be there)."""
    path = write(base, body, scenario)
    with pytest.raises(StudyError) as e:
        lo.load_study(path, **kw)
    lines = str(e.value).split("\n")
    assert all(line.startswith(f"{path}: ") for line in lines), lines
    return [line[len(f"{path}: "):] for line in lines]


W0 = '[[factor]]\nname = "w0"\nkey = "controller.w0"\nvalues = [500.0, 1000.0]\n'
TOP = ("combine, description, design, diverge, factor, figures, metrics, random, scenario, set, spec, "
       "timeout, trace")
# an unknown variable: the system's line, with the instance's variables and the closest names
OMEGAA = ("unknown variable 'plant.omegaa'; plant (DCMotor.fmu) has inputs [u, tau_ext], outputs [theta, omega, "
          "theta_true, tau_friction, i] and parameters [m, kf, B, l1, l2, l3, l4, l5, theta0, omega0, f_const, "
          "f_amp, f_omega, f_phase, noise_std, noise_seed, encoder_counts, h_internal, h_smooth, L, R, kt, i0]; "
          "did you mean plant.omega, plant.omega0, plant.f_omega?")
FACTOR_KEYS = "key, keys, levels, linspace, lognormal, logspace, name, normal, uniform, unit, values"


def factor(body, name="x"):
    return f'[[factor]]\nname = "{name}"\n{body}\n'


# ---- the arguments and the file -------------------------------------------------------------------
def test_max_points_is_a_whole_number_of_at_least_one(base):
    path = write(base, W0)
    for bad in (0, -1, 2.5, True, "10"):
        with pytest.raises(StudyError) as e:
            lo.load_study(path, max_points=bad)
        assert str(e.value) == f"--max-points {bad}: accepted: a whole number of points >= 1 (default 1,000,000)"
    assert MAX_POINTS == 1_000_000
    assert len(lo.load_study(path, max_points=2).points) == 2
    assert mistakes(base, W0, max_points=1) == [
        "(study): 2 points (w0: 2) are over the limit of 1; --max-points N raises it"]


def test_a_missing_or_unreadable_study_file(base):
    with pytest.raises(StudyError) as e:
        lo.load_study(base / "nowhere.toml")
    assert str(e.value) == f"{base / 'nowhere.toml'}: study file not found"
    path = write(base, "x = [", scenario=None)
    with pytest.raises(StudyError) as e:
        lo.load_study(path)
    assert str(e.value).startswith(f"{path}: ") and "\n" not in str(e.value)


# ---- top level ------------------------------------------------------------------------------------
def test_every_top_level_mistake_at_once(base):
    assert mistakes(base, 'combin = "zip"\ncombine = "zap"\ndesign = "sobl"\ntimeout = -1\n' + W0) == [
        f"(top level): unknown key 'combin'; accepted: {TOP}; did you mean combine?",
        "combine: unknown 'zap'; accepted: product, zip",
        "design: unknown 'sobl'; accepted: monte_carlo, sobol, morris",
        "timeout: needs a number of seconds > 0, got -1",
        "design: sobl needs at least two random factors, got 0"]
    assert mistakes(base, 'design = "sobol"\ncombine = "zip"\n' + W0)[0] == \
        'design: sobol needs combine = "product" (its points are its own design)'
    assert mistakes(base, "zzz = 1\n" + W0)[0] == f"(top level): unknown key 'zzz'; accepted: {TOP}"


def test_timeout_is_seconds_above_zero(base):
    for bad in (0, 0.0, -1e-9, True, "60"):
        assert mistakes(base, f"timeout = {bad!r}\n".replace("True", "true").replace("'", '"') + W0) == [
            f"timeout: needs a number of seconds > 0, got {bad!r}"]
    assert load(base, "timeout = 1e-9\n" + W0).timeout == 1e-9
    assert load(base, "timeout = 3\n" + W0).timeout == 3
    assert load(base, W0).timeout is None


def test_the_base_scenario_must_be_named_and_exist(base):
    assert mistakes(base, W0, scenario=None) == [
        "scenario: missing: the base scenario file, relative to the study file"]
    assert mistakes(base, "scenario = 3\n" + W0, scenario=None) == [
        "scenario: missing: the base scenario file, relative to the study file"]
    # the path is relative to the study file, not to the current folder; every mistake found
    # before the scenario was needed is reported with it
    assert mistakes(base, 'combine = "x"\n' + W0, scenario="none.toml") == [
        f"scenario: file not found: {base / 'none.toml'}", "combine: unknown 'x'; accepted: product, zip"]
    (base / "sub").mkdir(exist_ok=True)
    assert mistakes(base, W0, scenario="sub") == [f"scenario: file not found: {base / 'sub'}"]
    s = load(base, 'description = "d"\n' + W0, scenario="../" + base.name + "/base.toml")
    assert s.scenario == base / "base.toml" and s.description == "d"
    assert s.combine == "product" and s.design == "monte_carlo"


def test_a_wrong_base_scenario_is_one_more_line(base):
    (base / "broken.toml").write_text(CASE1.replace("../fmus/ESOController", "/nowhere/ESOController")
                                      .replace("../fmus/", f"{_FMUS}/"))
    lines = mistakes(base, 'combine = "x"\n' + W0, scenario="broken.toml")
    assert lines[0] == "combine: unknown 'x'; accepted: product, zip"
    assert lines[1].startswith("scenario: ") and "/nowhere/" in lines[1] and len(lines) == 2


# ---- [set] and the command line's overrides -------------------------------------------------------
def test_set_and_overrides(base):
    assert mistakes(base, 'set = 3\n' + W0) == ['set: must be a table of "instance.variable" = value']
    s = load(base, '[set]\n"plant.m" = 0.03\n"controller.law" = 1\n"simulation.stop_time" = 2\n' + W0,
             overrides={"plant.m": "0.04", "plant.B": "9"})
    assert s.fixed == {"plant.m": "0.04", "controller.law": 1, "simulation.stop_time": 2, "plant.B": "9"}
    assert all(p.overrides["plant.m"] == "0.04" and p.overrides["controller.law"] == "1"
               and p.overrides["simulation.stop_time"] == "2" for p in s.points)
    # an override from the command line is checked by the scenario (text), not here
    lines = mistakes(base, W0, overrides={"plant.mass": "1"})
    assert len(lines) == 1 and lines[0].startswith("scenario: ") and "plant.mass" in lines[0]


def test_set_values_are_checked_one_line_each(base):
    # the scenario reads each [set] value as text first (as from --set); what it accepts is then
    # checked by its type: a list is no number, no string
    s = load(base, '[set]\n"plant.B" = 9\n"controller.law" = 1\n"simulation.stop_time" = 2.5\n' + W0)
    assert s.fixed == {"plant.B": 9, "controller.law": 1, "simulation.stop_time": 2.5}
    assert type(s.fixed["plant.B"]) is int
    assert mistakes(base, '[set]\n"plant.B" = [9.0]\n"simulation.stop_time" = [2.0]\n"simulation.algorithm" = '
                          '["jacobi"]\n"controller.law" = [1]\n"plant.m" = 0.03\n' + W0) == [
        "set.plant.B: plant.B needs a finite number, got list [9.0]",
        "set.simulation.stop_time: simulation.stop_time needs a finite number, got list [2.0]",
        "set.simulation.algorithm: simulation.algorithm needs a string, got list ['jacobi']",
        "set.controller.law: controller.law: Integer variable needs an integer in [0, 3], got list [1]"]


def test_a_key_must_name_a_settable_variable(base):
    simulation = ("simulation.algorithm, simulation.order, simulation.output_interval, simulation.record, "
                  "simulation.start_time, simulation.step_size, simulation.stop_time")
    assert mistakes(base, factor('key = "simulation.stop_tim"\nvalues = [1.0]') + factor(
        'key = "simulation.bogus"\nvalues = [1.0]', "y") + factor('key = "plant.theta"\nvalues = [1.0]', "z")
        + factor('key = "controller.u"\nvalues = [1.0]', "u")) == [
        f"factor 'x': unknown key simulation.stop_tim; accepted: {simulation}; did you mean simulation.stop_time, "
        "simulation.start_time?",
        f"factor 'y': unknown key simulation.bogus; accepted: {simulation}",
        "factor 'z': plant.theta cannot be set (causality output, variability continuous); accepted: parameters, "
        "inputs, start values",
        "factor 'u': controller.u cannot be set (causality output, variability discrete); accepted: parameters, "
        "inputs, start values"]
    line = mistakes(base, factor('key = "plant.mass"\nvalues = [1.0]'))[0]
    assert line.startswith("factor 'x': unknown variable 'plant.mass'; plant (DCMotor.fmu) has inputs [u, tau_ext]")
    # an input and a parameter may be set
    s = load(base, factor('key = "plant.tau_ext"\nvalues = [0.5]') + factor('key = "plant.R"\nvalues = [2.0]', "R"))
    assert [f.unit for f in s.factors] == ["N.m", "Ohm"]


# ---- values by the variable's type ----------------------------------------------------------------
def test_a_real_needs_a_finite_number_and_keeps_its_written_form(base):
    for bad in ("nan", "inf", "-inf", "true", '"1.0"', "[1.0]"):
        line = mistakes(base, factor(f'key = "plant.m"\nvalues = [{bad}]'))[0]
        assert line.startswith("factor 'x': plant.m needs a finite number, got "), line
    s = load(base, factor('key = "plant.m"\nvalues = [1, 0.5, 0]'))
    assert s.factors[0].values == [1, 0.5, 0] and [type(v) for v in s.factors[0].values] == [int, float, int]
    assert [p.overrides["plant.m"] for p in s.points] == ["1", "0.5", "0"]
    assert mistakes(base, factor('key = "plant.m"\nvalues = [-1e-300]')) == [
        "factor 'x': plant.m: -1e-300 is outside the accepted range (its declared min/max) of this Real variable: >= 0.0"]


def test_an_integer_and_a_boolean_variable_take_what_coerce_gives(base):
    s = load(base, factor('key = "controller.law"\nvalues = [0, 3]') + factor(
        'key = "controller.saturate"\nvalues = [true, false]', "sat"))
    assert s.factors[0].values == [0, 3] and s.factors[1].values == [True, False]
    # the checked value, not the written one: a whole float of an Integer is an int, 1/0 of a Boolean a bool
    s = load(base, factor('key = "controller.law"\nvalues = [2.0]') + factor(
        'key = "controller.saturate"\nvalues = [1, 0]', "sat"))
    assert s.factors[0].values == [2] and type(s.factors[0].values[0]) is int
    assert s.factors[1].values == [True, False] and all(type(v) is bool for v in s.factors[1].values)
    assert s.points[0].overrides == {"controller.law": "2", "controller.saturate": "true"}
    assert mistakes(base, factor('key = "controller.law"\nvalues = [4]')) == [
        "factor 'x': controller.law: 4 is outside the accepted range (its type and declared min/max) of this Integer "
        "variable: [0, 3]"]


def test_simulation_keys_by_their_kind(base):
    s = load(base, factor('key = "simulation.stop_time"\nvalues = [1.0, 2]')
             + factor('key = "simulation.algorithm"\nvalues = ["jacobi"]', "alg")
             + factor('key = "simulation.record"\nvalues = [["plant.theta"]]', "rec"))
    assert [f.unit for f in s.factors] == ["s", "", ""]
    assert s.factors[0].values == [1.0, 2]
    for body, need, got in (('key = "simulation.stop_time"\nvalues = ["1"]', "a finite number", "str '1'"),
                            ('key = "simulation.stop_time"\nvalues = [nan]', "a finite number", "float nan"),
                            ('key = "simulation.stop_time"\nvalues = [true]', "a finite number", "bool True"),
                            ('key = "simulation.algorithm"\nvalues = [1]', "a string", "int 1"),
                            ('key = "simulation.record"\nvalues = ["plant.theta"]', "a list of strings",
                             "str 'plant.theta'"),
                            ('key = "simulation.record"\nvalues = [[1]]', "a list of strings", "list [1]")):
        key = body.split('"')[1]
        assert mistakes(base, factor(body)) == [f"factor 'x': {key} needs {need}, got {got}"]
    # a string value given in [set] is text as from --set: the scenario reads it
    s = load(base, '[set]\n"simulation.stop_time" = "3.5"\n' + W0)
    assert s.points[0].overrides["simulation.stop_time"] == "3.5"


# ---- [random] -------------------------------------------------------------------------------------
UNIFORM = factor('key = "plant.m"\nuniform = { low = 0.01, high = 0.03 }', "m")
NORMAL = factor('key = "plant.B"\nnormal = { mean = 10.0, std = 1.0 }', "B")


def test_random_needs_its_samples_and_a_seed(base):
    assert mistakes(base, UNIFORM) == ["random: a random factor needs [random] samples = N (and seed = N)"]
    for bad in (0, -2, 1.5, True):
        text = repr(bad).replace("True", "true")
        assert mistakes(base, f"[random]\nsamples = {text}\n" + UNIFORM) == [
            f"random.samples: needs an integer >= 1, got {bad!r}"]
    for bad in (-1, 0.5, False):
        text = repr(bad).replace("False", "false")
        assert mistakes(base, f"[random]\nsamples = 3\nseed = {text}\n" + UNIFORM) == [
            f"random.seed: needs an integer >= 0, got {bad!r}"]
    s = load(base, "[random]\nsamples = 1\n" + UNIFORM)
    assert (s.samples, s.seed, s.morris_levels, len(s.points)) == (1, 0, 4, 1)
    s = load(base, "[random]\nsamples = 3\nseed = 0\n" + UNIFORM)
    assert len(s.points) == 3 and all(0.01 <= p.values["m"] <= 0.03 for p in s.points)
    assert mistakes(base, "[random]\nsamples = 3\nsample = 2\n" + UNIFORM) == [
        "random: unknown key 'sample'; accepted: levels, samples, seed; did you mean samples?"]
    # a wrong [random] table is reported once, not again by each random factor
    assert mistakes(base, "random = 3\n" + UNIFORM + NORMAL) == [
        "random: must be a table with samples = N, seed = N (and levels = N for morris)"]
    assert mistakes(base, "[random]\nsamples = 3\nxx = 1\n" + UNIFORM + NORMAL) == [
        "random: unknown key 'xx'; accepted: levels, samples, seed"]
    # without a random factor [random] is not needed, nor read
    assert load(base, "[random]\nsamples = 0\n" + W0).samples == 0


def test_random_samples_up_to_the_point_limit(base):
    assert len(load(base, "[random]\nsamples = 4\n" + UNIFORM, max_points=4).points) == 4
    assert mistakes(base, "[random]\nsamples = 5\n" + UNIFORM, max_points=4) == [
        "random.samples: 5 samples are over the limit of 4 points; --max-points N raises it"]
    assert "1,000,001 samples are over the limit of 1,000,000 points" in mistakes(
        base, "[random]\nsamples = 1000001\n" + UNIFORM)[0]


def test_monte_carlo_draws_are_seeded_per_factor(base):
    a = load(base, "[random]\nsamples = 4\nseed = 3\n" + UNIFORM + NORMAL)
    b = load(base, "[random]\nsamples = 4\nseed = 3\n" + UNIFORM + NORMAL)
    c = load(base, "[random]\nsamples = 4\nseed = 4\n" + UNIFORM + NORMAL)
    m = a.factors[0]
    assert m.kind == "random" and m.law == ("uniform", [0.01, 0.03]) and m.unit == "kg.m2"
    assert a.factors[1].law == ("normal", [10.0, 1.0])
    assert m.values == b.factors[0].values != c.factors[0].values
    assert a.factors[0].values != a.factors[1].values and len(set(m.values)) == 4
    assert a.seed == 3 and a.samples == 4 and len(a.points) == 4   # joint draws: one factor


def test_sobol_needs_a_power_of_two(base):
    two = "[random]\nsamples = {}\n" + UNIFORM + NORMAL
    for n in (1, 2, 4, 8):
        s = load(base, 'design = "sobol"\n' + two.replace('{}', str(n)))
        assert len(s.points) == n * (2 * 2 + 2) and s.design == "sobol"
    for n in (3, 6, 7):
        assert mistakes(base, 'design = "sobol"\n' + two.replace('{}', str(n))) == [
            f"random.samples: sobol needs a power of 2 (Saltelli sampling keeps the Sobol' sequence's "
            f"balance only then), got {n}"]
    # a Monte Carlo takes any number
    assert len(load(base, two.replace('{}', '3')).points) == 3


def test_morris_levels_are_even_and_at_least_two(base):
    two = '[random]\nsamples = 2\n{}' + UNIFORM + factor('key = "plant.B"\nuniform = { low = 9.0, high = 11.0 }',
                                                          "B")
    for levels in (2, 4, 6):
        s = load(base, 'design = "morris"\n' + two.replace('{}', f"levels = {levels}\n"))
        assert s.morris_levels == levels and len(s.points) == 2 * (2 + 1)
        grid = {round((v - 9.0) / 2.0 * (levels - 1), 9) for v in s.factors[1].values}
        assert grid <= set(range(levels))   # on the grid of `levels` levels
    assert load(base, 'design = "morris"\n' + two.replace('{}', "")).morris_levels == 4
    for bad in (0, 1, 3, 2.0, True):
        text = repr(bad).replace("True", "true")
        assert mistakes(base, 'design = "morris"\n' + two.replace('{}', f"levels = {text}\n")) == [
            f"random.levels: morris needs an even number of grid levels >= 2, got {bad!r}"]
    assert mistakes(base, 'design = "morris"\n[random]\nsamples = 2\n' + UNIFORM + NORMAL) == [
        "factor 'B'.normal: morris needs uniform factors (its grid reaches the ends of each range)"]
    # a Monte Carlo does not read levels
    assert load(base, "[random]\nsamples = 2\nlevels = 3\n" + UNIFORM).morris_levels == 3


def test_a_sensitivity_design_needs_two_random_factors_and_no_grid(base):
    assert mistakes(base, 'design = "sobol"\n[random]\nsamples = 2\n' + UNIFORM) == [
        "design: sobol needs at least two random factors, got 1"]
    assert mistakes(base, 'design = "sobol"\n[random]\nsamples = 2\n' + UNIFORM + NORMAL + W0) == [
        "design: sobol varies the random factors; make ['w0'] levels (each level is analysed on its own) "
        "or random factors"]
    # levels are analysed one by one: allowed
    s = load(base, 'design = "sobol"\n[random]\nsamples = 2\n' + UNIFORM + NORMAL
             + '[[factor]]\nname = "law"\n[factor.levels.a]\n"controller.law" = 0\n[factor.levels.b]\n'
               '"controller.law" = 2\n')
    assert len(s.points) == 2 * 6 * 2
    # the design's columns are checked as any value: a normal law reaching below plant.B's minimum
    lines = mistakes(base, 'design = "sobol"\n[random]\nsamples = 4\n' + UNIFORM
                     + factor('key = "plant.B"\nnormal = { mean = 0.0, std = 1.0 }', "B"))
    assert len(lines) == 1 and lines[0].startswith("factor 'B': plant.B: -") and \
        lines[0].endswith(" is outside the accepted range (its declared min/max) of this Real variable: >= 0.0")
    # a broken factor: the count of random factors is not known, so not reported
    lines = mistakes(base, 'design = "sobol"\n[random]\nsamples = 2\n' + UNIFORM
                     + factor('key = "plant.bogus"\nuniform = { low = 0.0, high = 1.0 }', "b"))
    assert len(lines) == 1 and lines[0].startswith("factor 'b': unknown variable 'plant.bogus'; plant (DCMotor.fmu)")


def test_sensitivity_columns_are_floats_within_their_laws(base):
    s = load(base, 'design = "sobol"\n[random]\nsamples = 4\n' + UNIFORM + NORMAL
             + factor('key = "plant.l1"\nlognormal = { median = 0.1, sigma = 0.1 }', "l1"))
    assert [len(f.values) for f in s.factors] == [4 * 8] * 3
    assert all(type(v) is float for f in s.factors for v in f.values)
    assert all(0.01 <= v <= 0.03 for v in s.factors[0].values)
    assert all(v > 0 for v in s.factors[2].values)
    assert s.points[0].row == 0 and s.points[-1].row == 31


# ---- factors --------------------------------------------------------------------------------------
def test_factors_are_needed(base):
    for doc in ("", "factor = []\n", "factor = 3\n", "factor = {x = 1}\n"):
        assert mistakes(base, doc) == ["factor: needs at least one [[factor]] table"]


def test_each_mistake_of_a_factor_table(base):
    cases = [
        ("factor = [3]\n", "factor[0]: must be a table"),
        (factor('key = "plant.m"\nvalue = [1.0]'),
         f"factor[0]: unknown key 'value'; accepted: {FACTOR_KEYS}; did you mean values?"),
        ('[[factor]]\nkey = "plant.m"\nvalues = [1.0]\n', "factor[0].name: missing: the factor's column name"),
        ('[[factor]]\nname = ""\nkey = "plant.m"\nvalues = [1.0]\n', "factor[0].name: missing: the factor's column name"),
        ('[[factor]]\nname = 3\nkey = "plant.m"\nvalues = [1.0]\n', "factor[0].name: missing: the factor's column name"),
        (factor('key = "plant.m"'), "factor 'x': needs exactly one of values, linspace, logspace, uniform, "
                                    "normal, lognormal, levels; got none"),
        (factor('key = "plant.m"\nvalues = [1.0]\nuniform = {low = 0.0, high = 1.0}'),
         "factor 'x': needs exactly one of values, linspace, logspace, uniform, normal, lognormal, levels; "
         "got ['values', 'uniform']"),
        (factor('values = [1.0]'), 'factor \'x\': needs key = "instance.variable" or keys = ["...", ...]'),
        (factor('keys = []\nvalues = [1.0]'), 'factor \'x\': needs key = "instance.variable" or keys = ["...", ...]'),
        (factor('keys = "plant.m"\nvalues = [1.0]'), 'factor \'x\': needs key = "instance.variable" or keys = ["...", ...]'),
        (factor('keys = ["plant.m", 3]\nvalues = [1.0]'),
         'factor \'x\': needs key = "instance.variable" or keys = ["...", ...]'),
        (factor('key = "plant.m"\nkeys = ["plant.m"]\nvalues = [1.0]'),
         'factor \'x\': needs key = "instance.variable" or keys = ["...", ...]'),
        (factor('key = "plant.m"\nvalues = []'), "factor 'x'.values: empty: needs a list of at least one value"),
        (factor('key = "plant.m"\nvalues = 1.0'), "factor 'x'.values: empty: needs a list of at least one value"),
        (factor('key = "plant.m"\nlinspace = {start = 0.0, stop = 1.0, count = 0}'),
         "factor 'x'.linspace.count: empty range: needs an integer count >= 1, got 0"),
        (factor('key = "plant.m"\nuniform = {low = 0.0, high = 1.0}'),
         "random: a random factor needs [random] samples = N (and seed = N)"),
    ]
    for body, line in cases:
        assert mistakes(base, body) == [line], body
    assert mistakes(base, W0 + W0) == ["factor 'w0': a factor of this name exists already"]


def test_keys_set_together_and_each_key_has_one_source(base):
    s = load(base, factor('keys = ["controller.Ts", "simulation.step_size"]\nvalues = [1e-4, 2e-4]', "Ts"))
    assert s.factors[0].keys == ["controller.Ts", "simulation.step_size"] and s.factors[0].unit == "s"
    assert [(p.overrides["controller.Ts"], p.overrides["simulation.step_size"]) for p in s.points] == [
        ("0.0001", "0.0001"), ("0.0002", "0.0002")]
    # each key is checked: 1e-4 is no multiple of the horizon... but -1 is out of Ts's range
    assert mistakes(base, factor('keys = ["simulation.step_size", "controller.Ts"]\nvalues = [-1.0]', "Ts"))[0] \
        == ("factor 'Ts': controller.Ts: -1.0 is outside the accepted range (its declared min/max) of this Real "
            "variable: >= 0.0")
    assert mistakes(base, '[set]\n"controller.w0" = 1.0\n' + W0) == [
        "factor 'w0': controller.w0 is set by [set] too; each key has one source"]
    assert mistakes(base, W0 + factor('key = "controller.w0"\nvalues = [1.0]', "again")) == [
        "factor 'again': controller.w0 is set by factor 'w0' too; each key has one source"]
    assert mistakes(base, W0 + '[[factor]]\nname = "L"\n[factor.levels.a]\n"controller.w0" = 1.0\n') == [
        "factor 'L': controller.w0 is set by factor 'w0' too; each key has one source"]
    assert mistakes(base, W0, overrides={"controller.w0": "3"}) == [
        "factor 'w0': controller.w0 is set by [set] too; each key has one source"]


def test_a_factor_of_levels(base):
    levels = '[[factor]]\nname = "L"\n[factor.levels.PID]\n"controller.law" = 0\n"controller.kp" = 50\n' \
             '[factor.levels.OFCESO]\n"controller.law" = 2\n'
    s = load(base, levels)
    f = s.factors[0]
    assert (f.name, f.keys, f.values, f.kind, f.unit) == ("L", [], ["PID", "OFCESO"], "levels", "")
    assert f.levels == {"PID": {"controller.law": 0, "controller.kp": 50}, "OFCESO": {"controller.law": 2}}
    assert [p.values["L"] for p in s.points] == ["PID", "OFCESO"] and "L" not in s.nominal
    assert s.points[0].overrides == {"controller.law": "0", "controller.kp": "50"}
    cases = [
        ('[[factor]]\nname = "L"\nkey = "controller.law"\n[factor.levels.a]\n"controller.law" = 0\n',
         "factor 'L': a factor of levels names its keys in each level, not in key/keys"),
        ('[[factor]]\nname = "L"\nkeys = ["controller.law"]\n[factor.levels.a]\n"controller.law" = 0\n',
         "factor 'L': a factor of levels names its keys in each level, not in key/keys"),
        ('[[factor]]\nname = "L"\nlevels = {}\n', "factor 'L'.levels: needs at least one [factor.levels.NAME] table"),
        ('[[factor]]\nname = "L"\nlevels = 3\n', "factor 'L'.levels: needs at least one [factor.levels.NAME] table"),
        ('[[factor]]\nname = "L"\nlevels = { a = 1 }\n',
         'factor \'L\'.levels.a: must be a table of "instance.variable" = value'),
        ('[[factor]]\nname = "L"\nlevels = { a = {} }\n',
         'factor \'L\'.levels.a: must be a table of "instance.variable" = value'),
        ('[[factor]]\nname = "L"\n[factor.levels.a]\n"controller.law" = 9\n',
         "factor 'L'.levels.a: controller.law: 9 is outside the accepted range (its type and declared min/max) of "
         "this Integer variable: [0, 3]"),
    ]
    for body, line in cases:
        assert mistakes(base, body) == [line], body
    three = '[[factor]]\nname = "L"\nlevels = { a = { "plant.m" = 0.01 }, b = { "plant.m" = 0.02 }, ' \
            'c = { "plant.m" = 0.03 } }\n'
    assert len(load(base, three, max_points=3).points) == 3
    assert mistakes(base, three, max_points=2) == [
        "factor 'L'.levels: 3 levels are over the limit of 2 points; --max-points N raises it"]


def test_grids_and_units(base):
    s = load(base, factor('key = "plant.m"\nlinspace = {start = 0.01, stop = 0.03, count = 3}', "m")
             + factor('key = "controller.w0"\nlogspace = {start = 10.0, stop = 1000.0, count = 3}\nunit = "1/s"',
                      "w0"))
    assert s.factors[0].values == pytest.approx([0.01, 0.02, 0.03], rel=1e-12)
    assert s.factors[1].values == pytest.approx([10.0, 100.0, 1000.0], rel=1e-12)
    assert [f.unit for f in s.factors] == ["kg.m2", "1/s"] and [f.kind for f in s.factors] == ["grid"] * 2
    assert len(s.points) == 9
    # the dimensionless "1" is no unit; an empty unit = "" falls back to the variable's
    s = load(base, factor('key = "controller.alpha"\nvalues = [1.0]') + factor(
        'key = "plant.B"\nvalues = [1.0]\nunit = ""', "B") + factor('key = "controller.law"\nvalues = [1]', "law"))
    assert [f.unit for f in s.factors] == ["", "N.m.s/rad", ""]
    assert mistakes(base, factor('key = "plant.m"\nlinspace = {start = 0.0, stop = 1.0, count = 3}'),
                    max_points=2) == ["factor 'x'.linspace.count: 3 values are over the limit of 2 points; "
                                      "--max-points N raises it"]


def test_a_unit_without_a_declared_one():
    var = SimpleNamespace(unit=None, declaredType=SimpleNamespace(unit="rad"))
    assert lo.variable_unit(var) == "rad"
    assert lo.variable_unit(SimpleNamespace(unit="V", declaredType=SimpleNamespace(unit="rad"))) == "V"
    assert lo.variable_unit(SimpleNamespace(unit=None, declaredType=None)) == ""
    assert lo.variable_unit(SimpleNamespace(unit=None, declaredType=SimpleNamespace(unit=None))) == ""
    assert lo.variable_unit(SimpleNamespace(unit="1", declaredType=None)) == ""
    assert lo.variable_unit(SimpleNamespace(unit=None, declaredType=SimpleNamespace(unit="1"))) == ""


# ---- [metrics], [diverge], [trace], [figures], [spec] ----------------------------------------------
def test_metrics_of_the_scenario_and_of_signals(base):
    s = load(base, W0 + '[metrics]\nsignals = { "plant.omega" = ["final", "max"], '
                        '"reference.x1d - plant.theta_true" = ["rms"] }\n')
    assert s.scenario_metrics is True and s.signal_stats == {"plant.omega": ["final", "max"],
                                                             "reference.x1d - plant.theta_true": ["rms"]}
    assert s.units["final(plant.omega)"] == "rad/s" and s.units["rms(reference.x1d - plant.theta_true)"] == "rad"
    assert s.units["rms_z1_after_5s"] == "rad" and s.units["u_max"] == "V"
    assert s.metric_names[-3:] == ["final(plant.omega)", "max(plant.omega)", "rms(reference.x1d - plant.theta_true)"]
    s = load(base, W0 + '[metrics]\nscenario = false\nsignals = { "plant.omega" = ["max_abs"] }\n')
    assert s.scenario_metrics is False and s.metric_names == ["max_abs(plant.omega)"]
    assert s.units == {"max_abs(plant.omega)": "rad/s"} and s.figure_metrics == ["max_abs(plant.omega)"]
    assert s.scenario_units["rms_z1_after_5s"] == "rad"   # known, though not collected


def test_each_mistake_of_metrics(base):
    stats = "final, max, min, max_abs, mean, rms, rms_after_5s"
    cases = [
        ("metrics = 3\n", "metrics: must be a table with scenario = true/false and signals = {...}"),
        ("[metrics]\nscenari = true\n", "metrics: unknown key 'scenari'; accepted: scenario, signals; "
                                         "did you mean scenario?"),
        ("[metrics]\nscenario = 1\n", "metrics.scenario: needs true or false, got 1"),
        ("[metrics]\nsignals = 3\n",
         'metrics.signals: must be a table: "instance.variable" = ["final", "max", "rms"]'),
        ('[metrics]\nsignals = { "plant.omega" = [] }\n', f"metrics.signals.plant.omega: needs a list of {stats}; got []"),
        ('[metrics]\nsignals = { "plant.omega" = "max" }\n',
         f"metrics.signals.plant.omega: needs a list of {stats}; got 'max'"),
        ('[metrics]\nsignals = { "plant.omega" = ["maxx"] }\n',
         f"metrics.signals.plant.omega: needs a list of {stats}; got ['maxx']; did you mean max?"),
        ('[metrics]\nsignals = { "plant.omega" = ["max", 3] }\n',
         f"metrics.signals.plant.omega: needs a list of {stats}; got ['max', 3]"),
        ('[metrics]\nsignals = { "plant.omegaa" = ["max"] }\n',
         "metrics.signals.plant.omegaa: " + OMEGAA),
        ('[metrics]\nsignals = { "plant.omega - plant.theta" = ["max"] }\n',
         "metrics.signals.plant.omega - plant.theta: 'plant.omega - plant.theta': the two signals have "
         "different units ['rad/s', 'rad']"),
        ('[metrics]\nsignals = { "plant.omega - plant.theta - plant.u" = ["max"] }\n',
         "metrics.signals.plant.omega - plant.theta - plant.u: 'plant.omega - plant.theta - plant.u': "
         'a signal is "inst.var" or a difference "inst.a - inst.b"'),
    ]
    for body, line in cases:
        assert mistakes(base, body + W0) == [line], body
    # a signal with a mistake collects nothing: no figure metric is named from it
    assert mistakes(base, W0 + '[metrics]\nscenario = false\nsignals = { "plant.omegaa" = ["max"], '
                               '"plant.u" = ["rmss"] }\n[figures]\nmetrics = ["max(plant.omegaa)"]\n') == [
        "metrics.signals.plant.omegaa: " + OMEGAA,
        f"metrics.signals.plant.u: needs a list of {stats}; got ['rmss']; did you mean rms?",
        "figures.metrics: unknown ['max(plant.omegaa)']; the study collects []"]


def test_diverge_limits(base):
    assert load(base, W0).diverge == {"controller.z1": 1.0}
    assert load(base, W0, scenario="no_ref.toml").diverge == {"controller.z1": 1.0}
    s = load(base, W0 + '[diverge]\n"plant.omega" = 1e-9\n"reference.x1d - plant.theta" = 2\n')
    assert s.diverge == {"plant.omega": 1e-9, "reference.x1d - plant.theta": 2}
    for toml, value in (("0", 0), ("-1.0", -1.0), ("true", True), ('"1"', "1")):
        assert mistakes(base, W0 + f'[diverge]\n"plant.omega" = {toml}\n') == [
            f"diverge.plant.omega: needs a limit > 0, got {value!r}"]
    assert mistakes(base, 'diverge = 3\n' + W0) == ['diverge: must be a table: "instance.variable" = limit']
    assert mistakes(base, W0 + '[diverge]\n"plant.omegaa" = 1.0\n') == [
        "diverge.plant.omegaa: " + OMEGAA]


def test_trace(base):
    assert load(base, W0).trace is None
    s = load(base, W0 + '[trace]\nsignals = ["plant.omega", "reference.x1d - plant.theta"]\n')
    assert s.trace == {"signals": ["plant.omega", "reference.x1d - plant.theta"], "points": 200}
    assert load(base, W0 + '[trace]\nsignals = ["plant.omega"]\npoints = 2\n').trace["points"] == 2
    need = 'trace: must be a table with signals = ["instance.variable", ...] and points = N'
    cases = [("trace = 3\n", need), ("[trace]\npoints = 3\n", need), ("[trace]\nsignals = []\n", need),
             ('[trace]\nsignals = "plant.omega"\n', need),
             ('[trace]\nsignals = ["plant.omega"]\npoint = 3\n',
              "trace: unknown key 'point'; accepted: points, signals; did you mean points?"),
             ('[trace]\nsignals = ["plant.omegaa"]\n',
              "trace.signals: " + OMEGAA)]
    for toml, value in (("1", 1), ("0", 0), ("2.0", 2.0), ("true", True)):
        cases.append((f'[trace]\nsignals = ["plant.omega"]\npoints = {toml}\n',
                      f"trace.points: needs an integer >= 2, got {value!r}"))
    for body, line in cases:
        assert mistakes(base, body + W0) == [line], body


def test_figures(base):
    assert load(base, W0).figure_metrics == ["max_abs_z1"]
    s = load(base, W0 + '[figures]\nmetrics = ["u_max", "rms_true_error_after_5s"]\n')
    assert s.figure_metrics == ["u_max", "rms_true_error_after_5s"]
    assert load(base, W0 + '[figures]\nmetrics = []\n').figure_metrics == []
    assert load(base, W0, scenario="spec.toml").figure_metrics == ["spec.max_error"]
    assert mistakes(base, "figures = 3\n" + W0) == ['figures: must be a table with metrics = ["..."]']
    assert mistakes(base, W0 + "[figures]\nmetric = []\n") == [
        "figures: unknown key 'metric'; accepted: metrics; did you mean metrics?"]
    line = mistakes(base, W0 + '[figures]\nmetrics = ["u_maxx", "nope"]\n')
    assert len(line) == 1 and line[0].startswith("figures.metrics: unknown ['u_maxx', 'nope']; the study collects [")
    assert line[0].endswith("]; did you mean u_max?")


def test_spec_limits_of_metrics(base):
    s = load(base, W0 + "[spec]\nrms_z1_after_5s = 1\nu_max = 1e-5\n")
    assert s.spec_limits == {"rms_z1_after_5s": 1.0, "u_max": 1e-5}
    assert type(s.spec_limits["rms_z1_after_5s"]) is float and s.run_spec is None
    for toml, value in (("nan", math.nan), ("inf", math.inf), ("true", True), ('"1"', "1")):
        assert mistakes(base, W0 + f"[spec]\nu_max = {toml}\n") == [
            f"spec.u_max: needs a finite number (the metric's upper limit), got {value!r}"]
    line = mistakes(base, W0 + "[spec]\nu_maxx = 1.0\n")[0]
    assert line.startswith("spec.u_maxx: unknown: neither a metric the study collects (max_abs_z1, ")
    assert line.endswith("nor a key of the run's spec (settling_time, max_error, max_chatter, max_voltage); "
                         "did you mean u_max?")
    assert mistakes(base, "spec = 3\n" + W0) == [
        "spec: must be a table of metric = upper limit, e.g. rms_z1_after_5s = 1e-5, or the run's spec "
        "(settling_time, max_error, ...)"]


def test_the_runs_spec_from_the_study_or_the_scenario(base):
    s = load(base, W0 + "[spec]\nsettling_time = 2.0\nmax_error = 1e-3\nmax_voltage = 10.0\nu_max = 5.0\n")
    assert (s.run_spec.settling_time, s.run_spec.max_error, s.run_spec.max_voltage) == (2.0, 1e-3, 10.0)
    assert s.spec_limits == {"u_max": 5.0} and s.spec_input == "controller.u"
    assert s.units["spec.max_error"] == "rad" and s.units["spec.max_voltage"] == "V"
    s = load(base, W0, scenario="spec.toml")
    assert (s.run_spec.settling_time, s.run_spec.max_error) == (1.0, 5e-4) and s.spec_input == "controller.u"
    assert load(base, W0).run_spec is None
    # the study's spec replaces the scenario's
    assert load(base, W0 + "[spec]\nsettling_time = 3.0\nmax_error = 1.0\n", scenario="spec.toml").run_spec \
        .settling_time == 3.0
    line = mistakes(base, W0 + "[spec]\nsettling_time = 2.0\n")
    assert len(line) == 1 and line[0].startswith("spec: spec") and "max_error" in line[0]
    line = mistakes(base, W0, scenario="bad_spec.toml")
    assert len(line) == 1 and line[0].startswith(f"scenario {base / 'bad_spec.toml'}: {base / 'bad_spec.toml'}: spec")
    # a spec bounds the true error: the system needs reference.x1d and plant.theta_true
    assert mistakes(base, W0 + "[spec]\nsettling_time = 2.0\nmax_error = 1e-3\n", scenario="no_ref.toml") == [
        "spec: bounds the true position error reference.x1d - plant.theta_true; the system has no reference.x1d"]


def test_a_spec_of_the_input_needs_an_input(base):
    # own_metrics.toml's [metrics] names no input, but the system has controller.u: that one
    s = load(base, W0 + "[spec]\nsettling_time = 2.0\nmax_error = 1e-3\nmax_chatter = 0.1\n",
             scenario="own_metrics.toml")
    assert s.spec_input == "controller.u" and s.metrics_definition["error"] == ["controller.z1"]
    assert s.metrics_definition["after"] == 2.0 and "rms_z1_after_2s" in s.units
    (base / "other_input.toml").write_text((base / "own_metrics.toml").read_text().replace(
        'after = 2.0', 'after = 2.0\ninput = "plant.u"'))
    s = load(base, W0 + "[spec]\nsettling_time = 2.0\nmax_error = 1e-3\nmax_voltage = 9.0\n",
             scenario="other_input.toml")
    assert s.spec_input == "plant.u"
    # the controller renamed: no controller.u, and a [metrics] without input
    (base / "no_u.toml").write_text(CASE1.replace("../fmus/", f"{_FMUS}/").replace("controller", "ctl")
                                    + '\n[metrics]\nerror = "ctl.z1"\n')
    for bound in ("max_chatter = 0.1\n", "max_voltage = 9.0\n", "max_chatter = 0.1\nmax_voltage = 9.0\n"):
        lines = mistakes(base, W0.replace("controller", "ctl") + "[spec]\nsettling_time = 2.0\nmax_error = 1e-3\n"
                         + bound, scenario="no_u.toml")
        named = ", ".join(k for k in ("max_chatter", "max_voltage") if k in bound)
        assert lines == [f"spec: {named} bound the input; the system has no controller.u and the "
                         "scenario's [metrics] names no input"], lines
    s = load(base, W0.replace("controller", "ctl") + "[spec]\nsettling_time = 2.0\nmax_error = 1e-3\n",
             scenario="no_u.toml")
    assert s.spec_input is None and s.diverge == {}


# ---- what the runs record -------------------------------------------------------------------------
def test_the_record_gets_what_the_study_reads(base):
    s = load(base, W0 + '[metrics]\nsignals = { "plant.omega" = ["max"], "plant.theta - plant.theta_true" = ["rms"] }\n'
                        '[trace]\nsignals = ["controller.xhat2"]\n', scenario="short_record.toml")
    record = ["reference.x1d", "reference.dx1d", "plant.theta", "plant.theta_true", "plant.omega", "controller.z1"]
    assert s.fixed["simulation.record"] == record + ["controller.xhat2", "controller.u", "controller.beta_hat"]
    assert all(p.overrides["simulation.record"] == ",".join(s.fixed["simulation.record"]) for p in s.points)
    # nothing to add: the record is left to the scenario
    assert "simulation.record" not in load(base, W0).fixed
    # without scenario metrics only the signals' variables
    s = load(base, W0 + '[metrics]\nscenario = false\n[diverge]\n"controller.xhat1" = 1.0\n', scenario="short_record.toml")
    assert s.fixed["simulation.record"] == record + ["controller.xhat1"]
    # a run spec reads the true error and the input
    s = load(base, W0 + '[metrics]\nscenario = false\n[diverge]\n"plant.omega" = 1.0\n'
                        "[spec]\nsettling_time = 2.0\nmax_error = 1e-3\nmax_voltage = 9.0\n",
             scenario="short_record.toml")
    assert s.fixed["simulation.record"] == record + ["controller.u"]
    (base / "shorter.toml").write_text((base / "short_record.toml").read_text().replace(
        '"plant.theta", "plant.theta_true",', '"plant.theta",'))
    s = load(base, W0 + '[metrics]\nscenario = false\n[diverge]\n"plant.omega" = 1.0\n'
                        "[spec]\nsettling_time = 2.0\nmax_error = 1e-3\n", scenario="shorter.toml")
    # (the input too: the verdict's chatter and voltage figures read it)
    assert s.fixed["simulation.record"] == [r for r in record if r != "plant.theta_true"] + [
        "plant.theta_true", "controller.u"]
    # the scenario's own [metrics]: its error and input
    (base / "own_record.toml").write_text((base / "short_record.toml").read_text()
                                          + '\n[metrics]\nerror = ["controller.xhat1", "plant.theta"]\n'
                                            'input = "plant.u"\n')
    s = load(base, W0, scenario="own_record.toml")
    assert s.fixed["simulation.record"] == record + ["controller.xhat1", "plant.u", "controller.beta_hat"]
    # [set] may give the record; a factor may not when more must be recorded
    s = load(base, '[set]\n"simulation.record" = ["plant.theta"]\n' + W0)
    assert s.fixed["simulation.record"][0] == "plant.theta"
    assert mistakes(base, factor('key = "simulation.record"\nvalues = [["plant.theta"]]', "rec"),
                    scenario="short_record.toml") == [
        "metrics: ['controller.u', 'controller.beta_hat'] must be recorded, but simulation.record is a factor"]


def test_no_true_error_no_true_error_metrics(base):
    s = load(base, W0, scenario="no_ref.toml")
    assert s.true_error is False and not any("true_error" in m for m in s.metric_names)
    s = load(base, W0)
    assert s.true_error is True and "rms_true_error_after_5s" in s.metric_names


# ---- the points -----------------------------------------------------------------------------------
def test_points_keys_and_nominal_values(base):
    s = load(base, '[set]\n"plant.f_const" = 0.5\n' + W0 + factor('key = "simulation.stop_time"\nvalues = [1.0]', "T")
             + '[[factor]]\nname = "L"\n[factor.levels.a]\n"controller.law" = 0\n')
    assert s.nominal == {"w0": 1000.0, "T": 50.0}      # the base scenario's, before any override
    guids = s.guids
    assert set(guids) == {"reference", "plant", "controller"} and all(len(g) == 36 for g in guids.values())
    content = scenario_content(lo.load_point_scenario(base / "base.toml", {}, False, None))
    assert [p.key for p in s.points] == [point_key(guids, content, p.overrides) for p in s.points]
    assert len({p.key for p in s.points}) == 2 and s.native is False
    assert s.fmus == str(Path.cwd() / "fmus")   # the default folder, absolute
    assert lo.load_study(write(base, W0), fmus=base).fmus == str(base)
    assert s.points[0].overrides == {"plant.f_const": "0.5", "controller.w0": "500.0",
                                     "simulation.stop_time": "1.0", "controller.law": "0"}
    # a parameter the scenario sets: its value there; one it leaves: the FMU's start
    s = load(base, factor('key = "reference.shape"\nvalues = [1]', "shape") + factor(
        'key = "plant.m"\nvalues = [0.01]', "m") + factor('key = "simulation.algorithm"\nvalues = ["jacobi"]', "alg"))
    assert s.nominal == {"shape": 0.0, "m": 0.02, "alg": None}


def test_each_distinct_simulation_setting_is_loaded(base):
    lines = mistakes(base, factor('key = "simulation.step_size"\nvalues = [2e-4, 3e-4, 7e-4]', "h")
                     + factor('key = "plant.m"\nvalues = [0.01, 0.02]', "m"))
    # one check: its first mistake (point 0's step 2e-4 divides the horizon, 3e-4 does not)
    assert len(lines) == 1 and lines[0].startswith("point 2 (h=0.0003, m=0.01): ") and "multiple" in lines[0]


def test_nominal_of_a_key():
    scenario = SimpleNamespace(settings={"stop_time": 2.0, "algorithm": "jacobi"})
    assert lo._nominal(scenario, "simulation.stop_time") == 2.0
    assert lo._nominal(scenario, "simulation.algorithm") is None
    assert lo._nominal(scenario, "simulation.step_size") is None
    var = SimpleNamespace(name="m", start="0.25")
    system = SimpleNamespace(variable=lambda key: (SimpleNamespace(parameters={}), var))
    assert lo._nominal(SimpleNamespace(system=system), "plant.m") == 0.25
    system = SimpleNamespace(variable=lambda key: (SimpleNamespace(parameters={"m": 3}), var))
    assert lo._nominal(SimpleNamespace(system=system), "plant.m") == 3.0


def test_a_simulation_key_has_one_dot(base):
    simulation = ("simulation.algorithm, simulation.order, simulation.output_interval, simulation.record, "
                  "simulation.start_time, simulation.step_size, simulation.stop_time")
    assert mistakes(base, factor('key = "simulation.stop_time.x"\nvalues = [1.0]')
                    + factor('key = "simulation.x.stop_time"\nvalues = [1.0]', "y")) == [
        f"factor 'x': unknown key simulation.stop_time.x; accepted: {simulation}; did you mean simulation.stop_time, "
        "simulation.start_time, simulation.step_size?",
        f"factor 'y': unknown key simulation.x.stop_time; accepted: {simulation}; did you mean "
        "simulation.stop_time, simulation.start_time, simulation.step_size?"]


def test_zip_pairs_factors_of_one_length(base, capsys):
    """(Factors of unequal lengths ended in the loader's internal _Mistake, a traceback with
    exit 1, before this was tested: the mutant that dropped the failure callback survived.)"""
    s = load(base, 'combine = "zip"\n' + W0 + factor('key = "plant.m"\nvalues = [0.01, 0.02]', "m"))
    assert [(p.values["w0"], p.values["m"]) for p in s.points] == [(500.0, 0.01), (1000.0, 0.02)]
    assert mistakes(base, 'combine = "zip"\n' + W0 + factor('key = "plant.m"\nvalues = [0.01, 0.02, 0.03]', "m")) == [
        "combine: zip needs factors of one length; got {'w0': 2, 'm': 3}"]
    from esoservo.cli import main
    path = write(base, 'combine = "zip"\n' + W0 + factor('key = "plant.m"\nvalues = [0.01, 0.02, 0.03]', "m"))
    assert main(["study", str(path), "--workers", "0", "--out", str(base / "zip_out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"esoservo: error: {path}: combine: zip needs factors of one length; got " + "{'w0': 2, 'm': 3}"]
    assert not (base / "zip_out").exists()


def test_every_load_uses_the_studys_builds_and_each_setting_once(base, monkeypatch):
    """native and fmus reach every load of the scenario (the base, each distinct simulation
    setting once, the points' keys); the loads here are of the Python builds, a spy records
    what was asked."""
    asked, real = [], lo.load_point_scenario

    def spy(path, overrides, native, fmus):
        asked.append((native, fmus, dict(overrides or {})))
        return real(path, overrides, False, fmus)
    monkeypatch.setattr(lo, "load_point_scenario", spy)
    s = lo.load_study(write(base, W0 + factor('key = "simulation.stop_time"\nvalues = [1.0, 2.0]', "T")),
                      native=True, fmus=base)
    assert len(s.points) == 4 and s.native is True and s.fmus == str(base)
    assert [a[:2] for a in asked] == [(True, str(base))] * 4
    # the base, the two stop times (not once per point), then the base again for the keys
    assert [a[2].get("simulation.stop_time") for a in asked] == [None, "1.0", "2.0", None]


def test_a_string_variable_is_no_signal(base, monkeypatch):
    """Our FMUs have no String variable: plant.omega's declared type is made one, in the model
    description the loads share (fmufile caches it per file)."""
    _, mu = lo.load_point_scenario(base / "base.toml", {}, False, None).system.variable("controller.mu")
    monkeypatch.setattr(mu, "type", "String")     # not recorded by the scenario: it loads
    assert mistakes(base, W0 + '[metrics]\nsignals = { "controller.mu" = ["max"] }\n') == [
        "metrics.signals.controller.mu: controller.mu is a String; only numbers are accepted"]
    assert mistakes(base, W0 + '[diverge]\n"controller.z1 - controller.mu" = 1.0\n') == [
        "diverge.controller.z1 - controller.mu: controller.mu is a String; only numbers are accepted"]


def test_each_mistake_of_a_random_law_names_its_table(base):
    assert mistakes(base, "[random]\nsamples = 2\n" + factor('key = "plant.m"\nuniform = { low = 0.03, high = 0.01 }',
                                                             "m")) == [
        "factor 'm'.uniform: empty range: needs low < high, got 0.03, 0.01"]
    assert mistakes(base, "[random]\nsamples = 2\n" + factor('key = "plant.m"\nnormal = { mean = 1.0 }', "m"))[0] \
        .startswith("factor 'm'.normal: ")
    s = load(base, "[random]\nsamples = 2\n" + UNIFORM + W0)
    assert [f.law for f in s.factors] == [("uniform", [0.01, 0.03]), None]   # a grid has no law


def test_a_sensitivity_design_draws_nothing_before_the_size_is_known(base):
    """Its columns are made (and checked) once the rest of the study is right: a random factor
    of an Integer variable, whose every value is refused, gives no line beside the others."""
    body = ('design = "sobol"\n[random]\nsamples = 2\n' + UNIFORM
            + factor('key = "plant.noise_seed"\nuniform = { low = 0.2, high = 0.8 }', "n"))
    assert mistakes(base, body + "[metrics]\nscenario = 1\n") == ["metrics.scenario: needs true or false, got 1"]
    line = mistakes(base, body)
    assert len(line) == 1 and line[0].startswith("factor 'n': plant.noise_seed: Integer variable needs an integer")


def test_a_broken_factor_leaves_the_count_of_random_factors_unknown(base):
    """A factor with a mistake may be one more random factor: a sensitivity design's count of
    them is not judged, whether the mistake is in its table or in its keys, and whatever
    factors follow it."""
    sobol = 'design = "sobol"\n[random]\nsamples = 2\n'
    assert mistakes(base, sobol + '[set]\n"plant.B" = 9.0\n' + NORMAL + UNIFORM) == [
        "factor 'B': plant.B is set by [set] too; each key has one source"]
    assert mistakes(base, sobol + factor('key = "plant.B"\nnormal = { mean = 1.0, std = 0.1 }\nbogus = 1', "B")
                    + UNIFORM) == [f"factor[0]: unknown key 'bogus'; accepted: {FACTOR_KEYS}"]


def test_what_a_study_holds_when_tables_are_left_out(base):
    path = write(base, W0)
    s = lo.load_study(path)
    assert s.path == path and s.description == "" and s.trace is None and s.timeout is None
    # [random] is read only for random factors: without one its values are not used
    s = load(base, '[random]\nseed = "x"\nsamples = "y"\n' + W0)
    assert (s.seed, s.samples) == (0, None)
    s = load(base, '[random]\nseed = 5\nsamples = 7\n' + W0)
    assert (s.seed, s.samples) == (5, 7)


def test_a_wrong_metrics_table_keeps_the_scenario_metrics(base):
    """metrics = 3 is one line; the scenario's metrics (the default) are still known, so a
    figure of one of them is not a second mistake."""
    assert mistakes(base, 'metrics = 3\n' + W0 + '[figures]\nmetrics = ["u_max"]\n') == [
        "metrics: must be a table with scenario = true/false and signals = {...}"]
    stats = "final, max, min, max_abs, mean, rms, rms_after_5s"
    assert mistakes(base, W0 + '[metrics]\nsignals = { "plant.omega" = 3 }\n') == [
        f"metrics.signals.plant.omega: needs a list of {stats}; got 3"]


def test_the_units_of_a_scenarios_own_metrics(base):
    s = load(base, W0, scenario="own_metrics.toml")
    assert s.units["rms_z1_after_2s"] == "rad" and s.units["max_abs_z1_last_10s"] == "rad"
    assert s.scenario_units == {k: v for k, v in s.units.items() if k in s.scenario_units}


def test_load_point_scenario_passes_the_builds_on(base, monkeypatch):
    from esoservo.runs import workspace
    asked, real = [], workspace.load

    def spy(path, overrides=None, signals=None, native=False, fmus=None):
        asked.append((native, fmus))
        return real(path, overrides, signals, False, fmus)
    monkeypatch.setattr(workspace, "load", spy)
    lo.load_point_scenario(base / "base.toml", {}, True, str(base))
    assert asked == [(True, str(base))]


def test_where_a_spec_mistake_is(base):
    text = (base / "base.toml").read_text()
    (base / "no_ref_spec.toml").write_text(text.replace("reference", "ref")
                                           + "\n[spec]\nsettling_time = 1.0\nmax_error = 5e-4\n")
    assert mistakes(base, W0, scenario="no_ref_spec.toml") == [
        f"scenario {base / 'no_ref_spec.toml'}: spec: bounds the true position error reference.x1d - "
        "plant.theta_true; the system has no reference.x1d"]
    # neither variable: both named
    (base / "neither.toml").write_text(text.replace("reference", "ref").replace("plant", "motor"))
    assert mistakes(base, W0 + "[spec]\nsettling_time = 2.0\nmax_error = 1e-3\n", scenario="neither.toml") == [
        "spec: bounds the true position error reference.x1d - plant.theta_true; the system has no "
        "reference.x1d / plant.theta_true"]


def test_the_record_of_the_true_error_and_of_a_scenario_without_one(base):
    text = (base / "short_record.toml").read_text().replace('"plant.theta", "plant.theta_true",', '"plant.theta",')
    (base / "no_true.toml").write_text(text)
    record = ["reference.x1d", "reference.dx1d", "plant.theta", "plant.omega", "controller.z1"]
    # the scenario metrics of the true error read plant.theta_true
    assert load(base, W0, scenario="no_true.toml").fixed["simulation.record"] == record + [
        "controller.u", "controller.beta_hat", "plant.theta_true"]
    # a run spec adds its variables to those of the signals
    s = load(base, W0 + '[metrics]\nscenario = false\n[diverge]\n"controller.xhat1" = 1.0\n'
                        "[spec]\nsettling_time = 2.0\nmax_error = 1e-3\n", scenario="no_true.toml")
    assert s.fixed["simulation.record"] == record + ["controller.xhat1", "plant.theta_true", "controller.u"]
    # a scenario that records nothing: the study's variables only
    (base / "no_record.toml").write_text(text.split("record = [")[0] + text.split('"controller.z1",\n]\n')[1])
    assert load(base, W0, scenario="no_record.toml").fixed["simulation.record"] == [
        "controller.z1", "controller.u", "controller.beta_hat", "reference.x1d", "plant.theta_true"]
