"""Helpers for tests/test_engines_*.py and tests/test_ssp_*.py: run an SSP in libcosim
(libcosimpy), Ecos (ecospy, and its `ecos` command line) in a subprocess each, so a
crash of a native host shows up as a signal, not as a dead pytest.

    native_fmus(dest)                 our three FMUs built native-loadable into dest
    case1_scenario(fmus, tmp, ...)    the paper's case 1 (OFCESO) scenario on those FMUs
    run_libcosim(ssp, h, T, names)    {name: values at t_1..t_n} (libcosim's observer)
    run_ecospy(ssp, h, T, names)      {name: values at t_0..t_n} read with get_real after init/each step
    run_ecos_cli(ssp, h, T, cwd)      the ecos CSV as {column: values}
    probe_ssd(name, components, ...)  an SSD of u -> y probe FMUs, parameters in "initialValues"
Every runner returns (data, CompletedProcess) and asserts that the host was not killed.
"""
from __future__ import annotations

import csv
import importlib.util
import json
import os
import re
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from esoservo import registry
from esoservo.base import paths

REPO = Path(__file__).resolve().parent.parent
TIMEOUT = 300
MODELS = tuple(registry.MODELS)


def clean_env():
    env = dict(os.environ)
    for k in ("PYTHONHOME", "PYTHONPATH", "PYTHONFMU_NATIVE_VERBOSE"):
        env.pop(k, None)
    return env


def run(cmd, cwd=None, timeout=TIMEOUT):
    r = subprocess.run([str(c) for c in cmd], cwd=cwd, env=clean_env(), capture_output=True,
                       text=True, timeout=timeout)
    assert r.returncode >= 0, (f"host killed by {signal.Signals(-r.returncode).name}\n"
                               f"stdout:\n{r.stdout[-3000:]}\nstderr:\n{r.stderr[-3000:]}")
    return r


def native_tools_or_skip():
    from esoservo.build import wrapper as native
    if not (native.find_tool("gcc") or native.find_tool("cc")):
        pytest.skip("no C compiler (gcc): FMUs cannot be made native-loadable")


def native_fmus(dest: Path) -> dict[str, Path]:
    native_tools_or_skip()
    from conftest import python_fmu    # built once per session (conftest)
    return {m: python_fmu(m, 2, dest) for m in MODELS}


def case1_scenario(fmus: dict[str, Path], folder: Path, stop_time=2.0, algorithm="jacobi",
                   record=("plant.theta_true", "plant.u", "controller.u", "controller.theta_meas")):
    """scenarios/case1_ofceso.toml with our FMUs from `fmus`, loaded as a cosim Scenario."""
    from esoservo.cosim.scenario import load_scenario
    text = (paths.SCENARIOS / "case1_ofceso.toml").read_text()
    for m, path in fmus.items():
        text = text.replace(f'"../fmus/{m}.fmu"', json.dumps(str(path)))
    path = Path(folder) / "case1_ofceso.toml"
    path.write_text(text)
    return load_scenario(path, {"simulation.stop_time": repr(float(stop_time)),
                                "simulation.algorithm": algorithm,
                                "simulation.record": ",".join(record)})


# ---- libcosim ---------------------------------------------------------------------------
LIBCOSIM_SCRIPT = textwrap.dedent("""
    import json, sys
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    log_output_level(CosimLogLevel.ERROR)
    path, h_ns, t_ns, names = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4].split(",")
    ex = CosimExecution.from_ssp_file(path, step_size=h_ns)
    index = {s.name.decode(): s.index for s in ex.slave_infos()}
    refs = {}
    for inst, i in index.items():
        for v in ex.slave_variables(i):
            refs[inst + "." + v.name.decode()] = (i, v.reference)
    obs = CosimObserver.create_time_series()
    ex.add_observer(obs)
    for n in names:
        obs.start_time_series(*refs[n], CosimVariableType.REAL)
    ok = ex.simulate_until(t_ns)
    n_steps = ex.status().current_time // h_ns
    out = {"ok": ok, "current_time_ns": ex.status().current_time, "series": {}}
    for n in names:
        times, steps, values = obs.time_series_real_samples(*refs[n], from_step=1,
                                                            sample_count=n_steps + 10)
        out["series"][n] = {"steps": list(steps), "values": list(values)}
    print("RESULT " + json.dumps(out))
    sys.exit(0 if ok else 3)
""")


def libcosim_or_skip():
    if importlib.util.find_spec("libcosimpy") is None:
        pytest.skip("libcosimpy not installed (pip install libcosimpy)")


def run_libcosim(ssp, h, stop_time, names, cwd=None):
    libcosim_or_skip()
    r = run([sys.executable, "-c", LIBCOSIM_SCRIPT, ssp, round(h * 1e9), round(stop_time * 1e9),
             ",".join(names)], cwd=cwd)
    line = [x for x in r.stdout.splitlines() if x.startswith("RESULT ")]
    return (json.loads(line[-1][7:]) if line else None), r


# ---- Ecos through ecospy ----------------------------------------------------------------
ECOSPY_SCRIPT = textwrap.dedent("""
    import json, sys
    from ecospy import EcosSimulation
    path, h, n_steps, names = sys.argv[1], float(sys.argv[2]), int(sys.argv[3]), sys.argv[4].split(",")
    ids = [n.replace(".", "::", 1) for n in names]
    sim = EcosSimulation(step_size=h, ssp_path=path)
    sim.init(parameter_set="initialValues")
    rows = [[sim.get_time()] + [sim.get_real(i) for i in ids]]
    for k in range(n_steps):
        sim.step()
        rows.append([sim.get_time()] + [sim.get_real(i) for i in ids])
    sim.terminate()
    print("RESULT " + json.dumps(rows))
""")


def ecospy_or_skip():
    if importlib.util.find_spec("ecospy") is None:
        pytest.skip("ecospy not installed (pip install ecospy)")
    ecos_exe_or_skip()   # the same native library needs libtbb12


def run_ecospy(ssp, h, stop_time, names, cwd=None, script=ECOSPY_SCRIPT):
    ecospy_or_skip()
    r = run([sys.executable, "-c", script, ssp, repr(h), round(stop_time / h), ",".join(names)],
            cwd=cwd)
    line = [x for x in r.stdout.splitlines() if x.startswith("RESULT ")]
    if not line:
        return None, r
    rows = json.loads(line[-1][7:])
    data = {"time": [row[0] for row in rows]}
    for j, n in enumerate(names):
        data[n] = [row[j + 1] for row in rows]
    return data, r


# ---- the ecos command line ----------------------------------------------------------------
def ecos_exe_or_skip() -> Path:
    spec = importlib.util.find_spec("ecospy")
    if spec is None:
        pytest.skip("ecospy not installed (pip install ecospy)")
    exe = Path(spec.origin).parent / "binaries" / "ecos"
    if not exe.is_file():
        pytest.skip(f"ecospy has no Linux ecos binary at {exe}")
    if not os.access(exe, os.X_OK):
        exe.chmod(0o755)
    r = subprocess.run([str(exe), "--version"], capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"ecos does not start (apt-get install libtbb12?): {r.stderr.strip()[:200]}")
    return exe


_SSD_NS = ('xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"\n'
           '    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"\n'
           '    xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"')


def probe_ssd(name: str, components, connections=(), stop_time: float = 1.0) -> str:
    """SystemStructure.ssd text for probe FMUs with a Real input u and a Real output y.

    components: (instance, FMU file in resources/, {parameter: (ssv type, value)});
    connections: (from instance, to instance), each y -> u.
    """
    elements = []
    for instance, fmu, parameters in components:
        values = "".join(f'\n            <ssv:Parameter name="{p}"><ssv:{kind} value="{v}"/></ssv:Parameter>'
                         for p, (kind, v) in parameters.items())
        elements.append(f"""
      <ssd:Component name="{instance}" source="resources/{fmu}">
        <ssd:Connectors>
          <ssd:Connector name="u" kind="input"><ssc:Real/></ssd:Connector>
          <ssd:Connector name="y" kind="output"><ssc:Real/></ssd:Connector>
        </ssd:Connectors>
        <ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>
          <ssv:ParameterSet version="1.0" name="initialValues"><ssv:Parameters>{values}
          </ssv:Parameters></ssv:ParameterSet>
        </ssd:ParameterValues></ssd:ParameterBinding></ssd:ParameterBindings>
      </ssd:Component>""")
    links = "".join(f'\n      <ssd:Connection startElement="{a}" startConnector="y" endElement="{b}" '
                    f'endConnector="u"/>' for a, b in connections)
    connection_block = f"\n    <ssd:Connections>{links}\n    </ssd:Connections>" if connections else ""
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription version="1.0" name="{name}"
    {_SSD_NS}>
  <ssd:System name="{name}">
    <ssd:Elements>{"".join(elements)}
    </ssd:Elements>{connection_block}
  </ssd:System>
  <ssd:DefaultExperiment startTime="0" stopTime="{stop_time:g}"/>
</ssd:SystemStructureDescription>
"""


def read_ecos_csv(path: Path) -> dict[str, list[float]]:
    with open(path, newline="") as f:
        rows = [[c.strip() for c in row] for row in csv.reader(f)]
    return {name: [float(r[i]) for r in rows[1:]] for i, name in enumerate(rows[0])}


def run_ecos_cli(ssp: Path, h, stop_time, cwd: Path, extra=()):
    """`ecos simulate` on ssp in cwd; ({column: values} of <stem>.csv or None, process).
    (ecos 0.7.2 dies of SIGFPE in its progress report when stopTime/stepSize < 10.)"""
    exe = ecos_exe_or_skip()
    r = run([exe, "simulate", "--path", ssp, "--stepSize", repr(h), "--stopTime", repr(stop_time),
             "--parameterSet", "initialValues", *extra], cwd=cwd)
    out = Path(cwd) / (Path(ssp).stem + ".csv")
    return (read_ecos_csv(out) if out.is_file() else None), r


def ecos_column(cols, name):
    """The ecos CSV column of "instance.variable" (headers look like instance::var[REAL])."""
    inst, var = name.split(".", 1)
    pattern = re.compile(rf"^{re.escape(inst)}::{re.escape(var)}\[\w+\]$")
    found = [c for c in cols if pattern.match(c)]
    assert found, f"no column for {name} in {list(cols)[:20]}..."
    return cols[found[0]]
