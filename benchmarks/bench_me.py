"""Model Exchange in our master: its speed against Co-Simulation and fmpy, and the integrator.

One run of each (this machine's speed changes by up to two times within minutes: the ratios
are of runs made side by side, the load average is printed with them):
  * case 1 (OFCESO, --seconds of simulated time, native builds) with the DCMotor plant run as
    Model Exchange against the same run with the plant as Co-Simulation: microseconds per
    macro step, the ratio, the largest difference of theta_true [rad]; and fmpy's own ME driver
    (CVode) on the plant with the CS run's voltages held over each sample. Skipped, saying why,
    when the DCMotor offers no Model Exchange;
  * Dymola's DC motor (the vendor FMUs, where present): the electrical part as Model Exchange
    against all Co-Simulation;
  * our master against fmpy's simulate_fmu(fmi_type="ModelExchange") on our ME test FMUs
    (tests/me_fmus.py: BouncingBall 3 s, VanDerPol 20 s, output every 10 ms);
  * the integrator: CVODE (fmpy.sundials, as the master uses it: stopping at every
    communication point) against scipy's solve_ivp (LSODA, BDF, RK45) on VanDerPol through the
    same FMU calls at the same tolerances: wall time, derivative evaluations, largest error
    against a DOP853 solution at rtol 1e-13; first free (solve_ivp in one call over the whole
    horizon with t_eval: its best case), then forced by f = sin(3 t) held between the points of
    10 ms (an input that changes at every communication point, as a controller's: each
    integrator restarts at every point; solve_ivp called once per step).

    python benchmarks/bench_me.py [--seconds 10] [--quick]
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "tests"))
from me_fmus import build_me_fmu, fmpy_replay  # noqa: E402  (our ME test FMUs; fmpy's ME driver)
from _our_fmus import current_fmus  # noqa: E402  (benchmarks/: the script's folder)

from esoservo.cosim import System, fmufile, simulate  # noqa: E402

RTOL = 1e-8


def load():
    return "load average " + " ".join(f"{x:.2f}" for x in os.getloadavg())


def case1(seconds, fmus):
    """(CS us/step, ME us/step, max |theta_true ME - CS| [rad]) or None with the reason."""
    from esoservo.runs.workspace import load
    over = {"simulation.stop_time": repr(seconds), "simulation.record": "plant.theta_true"}
    scenario = REPO / "scenarios" / "case1_ofceso.toml"
    cs = load(scenario, over, native=True, fmus=str(fmus))
    md = fmufile.model_description(cs.system.instances["plant"].fmu_path)
    if md.modelExchange is None:
        return None, "the DCMotor FMU offers no ModelExchange yet (issue 24 item 2)"
    me = load(scenario, over, native=True, fmus=str(fmus))
    me.system.set_interface("plant", "me")   # the native build's interface
    r_cs = simulate(cs.system, progress=False, **cs.settings)
    r_me = simulate(me.system, progress=False, **me.settings)
    diff = float(np.max(np.abs(r_me["plant.theta_true"] - r_cs["plant.theta_true"])))
    # fmpy's own ME driver (CVode, rtol 1e-10) on the same plant, the CS run's voltages held
    # over each sample (fmpy runs one FMU: the loop's u replayed)
    over["simulation.record"] = "plant.theta_true,controller.u"
    replay = load(scenario, over, native=True, fmus=str(fmus))
    r = simulate(replay.system, progress=False, **replay.settings)
    start = time.perf_counter()
    fm = fmpy_replay(replay.system.instances["plant"].fmu_path, r["time"], r["controller.u"], seconds,
                     {"f_const": 1.0})
    fmpy_us = (time.perf_counter() - start) / (len(r["time"]) - 1) * 1e6
    fmpy_diff = float(np.max(np.abs(np.interp(r["time"], fm["time"], fm["theta_true"]) - r["plant.theta_true"])))
    return (r_cs.metadata["us_per_step"], r_me.metadata["us_per_step"], diff, fmpy_us, fmpy_diff), None


def vendor(seconds):
    folder = REPO.parent / "shared" / "vendor-fmus" / "dymola-dcmotor"
    env = os.environ.get("ESOSERVO_VENDOR_FMUS")
    if env:
        folder = Path(env) / "dymola-dcmotor"
    if not folder.is_dir():
        return None, f"no vendor FMUs at {folder}"

    def run(interface):
        s = System()
        s.add("stimuli", folder / "stimuli_model.fmu")
        s.add("emachine", folder / "emachine_model.fmu", interface=interface)
        s.add("mass", folder / "edrive_mass.fmu")
        for a, b in (("stimuli.U", "emachine.U"), ("emachine.M", "mass.M_A"),
                     ("mass.wA", "emachine.w"), ("mass.phiA", "emachine.phi"),
                     ("stimuli.M_load", "mass.M_B")):
            s.connect(a, b)
        return simulate(s, stop_time=seconds, step_size=1e-4, record=["mass.wA"], progress=False)
    cs, me = run("cs"), run("me")
    diff = float(np.max(np.abs(me["mass.wA"] - cs["mass.wA"])))
    return (cs.metadata["us_per_step"], me.metadata["us_per_step"], diff), None


def against_fmpy(fmus, quick):
    from fmpy import simulate_fmu
    rows = []
    for model, stop, outputs in (("BouncingBall", 3.0, ["h", "v"]),
                                 ("VanDerPol", 5.0 if quick else 20.0, ["x0", "x1"])):
        path = fmus[model]
        t0 = time.perf_counter()
        s = System()
        s.add("m", path, interface="me")
        ours = simulate(s, stop_time=stop, step_size=0.01, record=[f"m.{o}" for o in outputs],
                        progress=False)
        t1 = time.perf_counter()
        theirs = simulate_fmu(str(path), fmi_type="ModelExchange", stop_time=stop,
                              output_interval=0.01, relative_tolerance=RTOL, output=outputs,
                              record_events=False)
        t2 = time.perf_counter()
        diff = max(float(np.max(np.abs(theirs[o] - ours[f"m.{o}"]))) for o in outputs)
        rows.append((model, stop, t1 - t0, t2 - t1, diff))
    return rows


def integrators(path, stop):
    """[(name, wall s, derivative evaluations, max error)] on VanDerPol from t = 0 to stop."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Model
    from scipy.integrate import solve_ivp
    grid = np.arange(round(stop / 0.01) + 1) * 0.01
    exact = solve_ivp(lambda t, x: [x[1], (1 - x[0] ** 2) * x[1] - x[0]], (0, stop), [2.0, 0.0],
                      method="DOP853", rtol=1e-13, atol=1e-13, t_eval=grid).y[0]
    rows = []
    t0 = time.perf_counter()
    s = System()
    s.add("m", path, interface="me", relative_tolerance=RTOL)
    r = simulate(s, stop_time=stop, step_size=0.01, record=["m.x0"], progress=False)
    rows.append(("CVODE BDF (our master, stops at every point)", time.perf_counter() - t0,
                 r.metadata["model_exchange"]["m"]["derivative_evaluations"],
                 float(np.max(np.abs(r["m.x0"] - exact)))))
    md = read_model_description(str(path))
    with tempfile.TemporaryDirectory() as tmp:
        folder = extract(str(path), unzipdir=tmp)
        for method in ("LSODA", "BDF", "RK45"):
            fmu, rhs, calls, x = _fmu_rhs(FMU2Model, md, folder)
            t0 = time.perf_counter()
            sol = solve_ivp(rhs, (0, stop), x.copy(), method=method, rtol=RTOL, atol=RTOL,
                            t_eval=grid)
            wall = time.perf_counter() - t0
            rows.append((f"scipy solve_ivp {method} (one call, t_eval)", wall, calls[0],
                         float(np.max(np.abs(sol.y[0] - exact)))))
            fmu.terminate()
            fmu.freeInstance()
    return rows


def forced(path, stop):
    """The same comparison with the forcing f = sin(3 t_k) held over [t_k, t_k+1)."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Model
    from scipy.integrate import solve_ivp
    from esoservo.cosim import SignalTable
    h = 0.01
    grid = np.arange(round(stop / h) + 1) * h
    f = np.sin(3 * grid)
    exact = [np.array([2.0, 0.0])]
    for k in range(len(grid) - 1):
        fk = f[k]
        exact.append(solve_ivp(lambda t, x: [x[1], (1 - x[0] ** 2) * x[1] - x[0] + fk],
                               (grid[k], grid[k + 1]), exact[-1], method="DOP853", rtol=1e-13,
                               atol=1e-13).y[:, -1])
    exact = np.array(exact)[:, 0]
    rows = []
    t0 = time.perf_counter()
    s = System()
    s.add("m", path, interface="me", relative_tolerance=RTOL)
    s.add_signal("force", SignalTable.from_columns("force", list(grid), {"f": list(f)},
                                                   interpolation="previous"))
    s.connect("force.f", "m.f")
    r = simulate(s, stop_time=stop, step_size=h, record=["m.x0"], progress=False)
    rows.append(("CVODE BDF (our master, restarted at every point)", time.perf_counter() - t0,
                 r.metadata["model_exchange"]["m"]["derivative_evaluations"],
                 float(np.max(np.abs(r["m.x0"] - exact)))))
    md = read_model_description(str(path))
    vr_f = [v.valueReference for v in md.modelVariables if v.name == "f"]
    with tempfile.TemporaryDirectory() as tmp:
        folder = extract(str(path), unzipdir=tmp)
        for method in ("LSODA", "RK45"):
            fmu, rhs, calls, x = _fmu_rhs(FMU2Model, md, folder)
            t0 = time.perf_counter()
            out = [x[0]]
            for k in range(len(grid) - 1):
                fmu.setReal(vr_f, [f[k]])
                x = solve_ivp(rhs, (grid[k], grid[k + 1]), x, method=method, rtol=RTOL,
                              atol=RTOL).y[:, -1]
                out.append(x[0])
            wall = time.perf_counter() - t0
            rows.append((f"scipy solve_ivp {method} (a call per step)", wall, calls[0],
                         float(np.max(np.abs(np.array(out) - exact)))))
            fmu.terminate()
            fmu.freeInstance()
    return rows


def _fmu_rhs(cls, md, folder):
    """fmpy's FMU2Model of the FMU in continuous-time mode, its derivatives as a function of
    (t, x) for solve_ivp, the count of its calls and the start states."""
    fmu = cls(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.modelExchange.modelIdentifier)
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    fmu.newDiscreteStates()
    fmu.enterContinuousTimeMode()
    x, dx, calls = np.zeros(2), np.zeros(2), [0]
    fmu.getContinuousStates(x.ctypes.data_as(_pointer()), 2)

    def rhs(t, y):
        calls[0] += 1
        fmu.setTime(t)
        fmu.setContinuousStates(np.ascontiguousarray(y).ctypes.data_as(_pointer()), 2)
        fmu.getDerivatives(dx.ctypes.data_as(_pointer()), 2)
        return dx.copy()
    return fmu, rhs, calls, x


def _pointer():
    from ctypes import POINTER, c_double
    return POINTER(c_double)


def _print(rows):
    base = rows[0][1]
    for name, wall, calls, err in rows:
        print(f"  {name}: {wall * 1e3:.1f} ms, {calls} derivative evaluations, max error "
              f"{err:.1e}; {name.split(' (')[0]} / CVODE = {wall / base:.2f}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0,
                        help="simulated time of case 1 (s)")
    parser.add_argument("--quick", action="store_true",
                        help="short mode (seconds): case 1 over 0.2 s, VanDerPol over 5 s")
    args = parser.parse_args()
    seconds = 0.2 if args.quick else args.seconds
    with tempfile.TemporaryDirectory(prefix="bench-me-") as tmp:
        tmp = Path(tmp)
        fmus = {m: build_me_fmu(m, 2, tmp / "me") for m in ("BouncingBall", "VanDerPol")}
        print(f"Model Exchange in the master ({load()})")

        numbers, why = case1(seconds, current_fmus(tmp / "fmus"))   # ./fmus's, built unless current
        print(f"case 1 OFCESO, {seconds:g} s, native builds, plant ME vs CS:")
        if numbers is None:
            print(f"  skipped: {why}")
        else:
            cs, me, diff, fmpy_us, fmpy_diff = numbers
            print(f"  CS plant {cs:.1f} us/step, ME plant {me:.1f} us/step; "
                  f"ME / CS = {me / cs:.2f}; max |theta_true ME - CS| = {diff:.2e} rad")
            print(f"  fmpy's ME driver (CVode, rtol 1e-10) on the plant with the CS run's u held: "
                  f"{fmpy_us:.1f} us/sample; fmpy / CS = {fmpy_us / cs:.2f}; "
                  f"max |theta_true - CS| = {fmpy_diff:.2e} rad")

        numbers, why = vendor(min(seconds, 0.2) if args.quick else 1.0)
        print("Dymola DC motor (vendor FMUs), emachine ME vs CS, step 0.1 ms:")
        if numbers is None:
            print(f"  skipped: {why}")
        else:
            cs, me, diff = numbers
            print(f"  all CS {cs:.1f} us/step, emachine ME {me:.1f} us/step; ME / CS = "
                  f"{me / cs:.2f}; max |wA ME - CS| = {diff:.2e} rad/s")

        print(f"our master vs fmpy's ME driver (rtol {RTOL:g}, output every 10 ms):")
        for model, stop, ours, theirs, diff in against_fmpy(fmus, args.quick):
            print(f"  {model} {stop:g} s: ours {ours * 1e3:.1f} ms, fmpy {theirs * 1e3:.1f} ms; "
                  f"ours / fmpy = {ours / theirs:.2f}; largest difference {diff:.1e}")

        stop = 5.0 if args.quick else 20.0
        rows = integrators(fmus["VanDerPol"], stop)
        print(f"the integrator on VanDerPol {stop:g} s (rtol = atol = {RTOL:g}; error against "
              "DOP853 at 1e-13):")
        _print(rows)
        print(f"the integrator on VanDerPol forced by sin(3 t) held between the points, {stop:g} s:")
        _print(forced(fmus["VanDerPol"], stop))
    return 0


if __name__ == "__main__":
    sys.exit(main())
