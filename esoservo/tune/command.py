"""`esoservo tune MOTOR.toml` and `esoservo analyze SCENARIO`: the commands' work (no argparse)."""
from __future__ import annotations

import time
from dataclasses import asdict, fields
from pathlib import Path

from esoservo.controller_fmu.laws import DEFAULT_LAW, LAWS, Gains, law_named

from . import linear, refine, report, rules
from .motorfile import MotorFile, read_motor_file
from .nominal import electrical_time_constant, nominal_model
from .laws import tune_law
from .scenario import GAIN_UNITS, ensure_fmus, result_metrics, run, scenario_text

EXIT_OK, EXIT_NOT_MET, EXIT_BAD_INPUT = 0, 1, 2
BEST_ATTEMPT = "best_attempt.toml"   # written instead of scenario.toml when no run met the spec


def tune(motor_path, out_dir, law: str = DEFAULT_LAW.key, native: bool = True, fmu_dir=None,
         log=print, workers: int | None = None) -> int:
    """Derive, propose, refine, verify, write; the exit status (0 met, 1 not met; a bad motor
    file raises motorfile.MotorFileError before anything is done)."""
    from esoservo.base.paths import fmu_dir as default_fmu_dir
    start = time.perf_counter()
    motor = read_motor_file(motor_path)
    law = law_named(law).name
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    nominal, derivation = nominal_model(motor)
    doc = {"motor_file": str(Path(motor_path).resolve()), "law": law,
           "nominal": [asdict(d) for d in derivation], "warnings": [],
           "gain_units": {g: GAIN_UNITS[g] for g in tune_law(law).gain_names}}
    warnings = doc["warnings"]
    try:
        limits = rules.check_limits(motor, nominal)
    except rules.Infeasible as bad:
        return _infeasible(out, doc, motor, bad, log)
    doc["voltage_need_V"] = limits["voltage_need"]
    fmus = ensure_fmus(default_fmu_dir(fmu_dir))   # ./fmus unless --fmus
    found = refine.search(law, motor, nominal, fmus, native=native,
                          log=lambda text: log(f"esoservo tune: {text}"), workers=workers)
    doc["screened"] = len(found.candidates)
    doc["refinement"] = {"runs": len(found.trials), "where": (
        f"the first in this process, the others on a local Dask cluster of "
        f"{workers or refine.default_workers()} workers" if found.cluster else "this process")}
    doc["trials"] = [{"gains": _gains(law, t.gains), "Ts_s": t.Ts, "metrics": asdict(t.metrics),
                      "wall_time_s": t.seconds} for t in found.trials]
    if found.chosen is None:
        bad = rules.binding_limit(law, motor, found.candidates, nominal, found.trials)
        best = None
        if found.trials:
            best = min(found.trials, key=lambda t: t.score(motor))
            bad = rules.Infeasible(bad.limit, f"{bad.message}; the best of {len(found.trials)} runs left "
                                   f"{best.metrics.max_error:.3g} rad and {best.metrics.chatter:.3g} V "
                                   f"(its scenario: {BEST_ATTEMPT})")
            doc["best_attempt"] = {"gains": _gains(law, best.gains), "Ts_s": best.Ts,
                                   "scenario": BEST_ATTEMPT, "metrics": asdict(best.metrics)}
        elif bad.candidate is not None:     # screened out: the closest gain set, not run
            best = bad.candidate
            bad = rules.Infeasible(bad.limit, f"{bad.message} (the closest gain set's scenario, "
                                   f"not run: {BEST_ATTEMPT})")
            doc["best_attempt"] = {"gains": _gains(law, best.gains), "Ts_s": best.Ts,
                                   "scenario": BEST_ATTEMPT,
                                   "predicted_max_error_rad": best.predicted_error,
                                   "predicted_chatter_V": best.predicted_chatter}
        if best is not None:
            # the closest scenario, for the user to see (and a test to check) how far it is
            report.write_text(out / BEST_ATTEMPT, "# The best attempt: it does NOT meet the spec "
                              "(see tuning.md).\n" + scenario_text(motor, nominal, law, best.gains,
                                                                    best.Ts, fmus, out))
        return _infeasible(out, doc, motor, bad, log)
    chosen = found.chosen
    first = found.candidates[0]
    doc["proposed"] = {"gains": _gains(law, first.gains), "Ts_s": first.Ts,
                       "predicted_max_error_rad": first.predicted_error,
                       "predicted_chatter_V": first.predicted_chatter}
    doc["final"] = {"gains": _gains(law, chosen.gains), "Ts_s": chosen.Ts}
    analysis = linear.analyze(law, chosen.gains, nominal, chosen.Ts)
    doc["linear_analysis"] = analysis.as_dict()
    doc["linear_analysis_units"] = linear.UNITS
    doc["linear_analysis_leaves_out"] = report.LEFT_OUT
    # the verification: the written scenario, run as `esoservo run` would
    scenario_path = out / "scenario.toml"
    report.write_text(scenario_path, scenario_text(motor, nominal, law, chosen.gains, chosen.Ts,
                                                   fmus, out))
    result = run(scenario_path, native=native)
    verified = result_metrics(result, motor)
    doc["verification"] = asdict(verified)
    met = verified.meets(motor)
    doc["spec"] = {"settling_time_s": motor.settling_time, "max_error_rad": motor.max_error,
                   "max_chatter_V": motor.max_chatter, "met": met}
    warnings += tune_law(law).warnings(motor, chosen.gains)
    if verified.saturated > 0:
        warnings.append(f"u at its limit in {verified.saturated:.1%} of the samples")
    if verified.beta_hat_growth > 0.01 * max(1.0, abs(verified.beta_hat_final)):
        warnings.append(f"beta_hat still growing at {verified.beta_hat_growth:.3g} rad/s2 per s over "
                        "the last 10 % of the run (it grows without bound under quantization)")
    names = report.figures(out, law, chosen.gains, nominal, chosen.Ts, result, motor)
    doc["figures"] = names
    doc["wall_time_s"] = time.perf_counter() - start
    report.write_text(out / "tuning.md", _markdown(motor, doc, derivation, analysis, law, chosen,
                                                   first, verified))
    report.write_json(out / "tuning.json", doc)
    _remove(out, (BEST_ATTEMPT,))
    log(f"esoservo tune: {report.gains_line(law, chosen.gains, chosen.Ts)}")
    log(f"esoservo tune: verification: max error {verified.max_error:.3g} rad (spec "
        f"{motor.max_error:g} rad), chattering {verified.chatter:.3g} V"
        + (f" (spec {motor.max_chatter:g} V)" if motor.max_chatter is not None else "")
        + f"; {'met' if met else 'NOT met'}")
    for w in warnings:
        log(f"esoservo tune: warning: {w}")
    log(f"esoservo tune: wrote {scenario_path}, {out / 'tuning.md'}, {out / 'tuning.json'}, "
        + ", ".join(str(out / n) for n in names))
    return EXIT_OK if met else EXIT_NOT_MET


def _gains(law, gains) -> dict:
    """{parameter of the ESOController FMU: value}; their units are tuning.json's gain_units."""
    return {g: getattr(gains, g) for g in tune_law(law).gain_names}


def _remove(out: Path, names) -> None:
    """Files of an earlier tune into the same folder that this one does not write: none may stay
    stale (a scenario.toml of an earlier success next to a failure's tuning.md)."""
    for name in names:
        (out / name).unlink(missing_ok=True)


def _infeasible(out, doc, motor, bad: rules.Infeasible, log) -> int:
    _remove(out, ("scenario.toml", "bode.png", "verification.png")
            + (() if "best_attempt" in doc else (BEST_ATTEMPT,)))
    doc["spec"] = {"met": False, "binding_limit": bad.limit, "why": str(bad)}
    report.write_json(out / "tuning.json", doc)
    lines = [f"# Tuning of {motor.path}: no tuning meets the spec", "",
             f"Binding limit: **{bad.limit}**. {bad}", ""]
    if doc.get("trials"):
        lines += [f"Runs of our FMUs ({doc['refinement']['where']}), against max_error = "
                  f"{motor.max_error:g} rad and max_chatter = "
                  f"{'none' if motor.max_chatter is None else format(motor.max_chatter, 'g') + ' V'}:", ""]
        lines += _trials_table(doc["trials"])
    if "best_attempt" in doc:
        lines += ["", f"The closest tuning is in {BEST_ATTEMPT} (`esoservo run {BEST_ATTEMPT}` shows "
                  "how far it is)."]
    report.write_text(out / "tuning.md", "\n".join(lines) + "\n")
    log(f"esoservo tune: no tuning meets the spec; binding limit: {bad}")
    return EXIT_NOT_MET


def _trials_table(trials) -> list[str]:
    lines = ["| run | gains | max error [rad] | chattering [V] | wall time [s] |",
             "|---|---|---|---|---|"]
    for i, t in enumerate(trials, 1):
        m = t["metrics"]
        g = ", ".join(f"{k} {v:.4g} {GAIN_UNITS[k]}" for k, v in t["gains"].items())
        lines.append(f"| {i} | {g} | {m['max_error']:.3g} | {m['chatter']:.3g} | {t['wall_time_s']:.2f} |")
    return lines


def _markdown(motor: MotorFile, doc, derivation, analysis, law, chosen, first, verified) -> str:
    lines = [f"# Tuning of {Path(motor.path).name} ({law})", "",
             "Units: SI, radians. Written by `esoservo tune`; `esoservo run scenario.toml` "
             "repeats the verification run.", "",
             "## Nominal model (the controller's, and the plant's in scenario.toml)", "",
             "| parameter | value | formula |", "|---|---|---|"]
    lines += [f"| {d.name} | {d.value:.6g} {d.unit} | {d.formula} |" for d in derivation]
    lines += ["", f"Our DCMotor has no electrical dynamics: the inductance "
              f"({motor.inductance:g} H, L/R = {electrical_time_constant(motor):.3g} s) is left out. "
              f"The load torque {motor.load_torque:g} N.m is the plant's f_const (positive opposes "
              "positive motion); the controller's ESO estimates it.", ""]
    need = doc["voltage_need_V"]
    lines += ["## Voltage the reference and the load need", "",
              ", ".join(f"{k} {v:.4g} V" for k, v in need.items()) +
              f" (limit {motor.voltage_limit:g} V).", ""]
    lines += ["## Gains", "",
              f"Screened {doc['screened']} gain sets of the rules' grid with the linear loop "
              f"(esoservo/tune/rules.py), then ran {len(doc['trials'])} short runs of our FMUs "
              f"({doc['refinement']['where']}).", "",
              f"* proposed by the rules: {report.gains_line(law, first.gains, first.Ts)} "
              f"(linear prediction: max error {first.predicted_error:.3g} rad, chattering "
              f"{first.predicted_chatter:.3g} V)",
              f"* final: {report.gains_line(law, chosen.gains, chosen.Ts)}", "",
              *_trials_table(doc["trials"])]
    lines += ["", "## Linear analysis of the final tuning", "",
              f"Left out of the linear loop: {report.LEFT_OUT}.", ""]
    lines += report.analysis_lines(analysis)
    spec_chatter = f"{motor.max_chatter:g} V" if motor.max_chatter is not None else "none"
    lines += ["", "## Verification (scenario.toml, our FMUs)", "",
              "| metric | value | spec |", "|---|---|---|",
              f"| max \\|x1d - theta_true\\| after {motor.settling_time:g} s | {verified.max_error:.3g} rad | {motor.max_error:g} rad |",
              f"| RMS error after {motor.settling_time:g} s | {verified.rms_error:.3g} rad | |",
              f"| mean \\|u_k - u_(k-1)\\| after {motor.settling_time:g} s | {verified.chatter:.3g} V | {spec_chatter} |",
              f"| peak error (whole run) | {verified.peak_error:.3g} rad | |",
              f"| max \\|u\\| | {verified.u_peak:.3g} V | {motor.voltage_limit:g} V |",
              f"| samples at the voltage limit | {verified.saturated:.3g} (fraction, 1) | 0 (fraction, 1) |",
              f"| final beta_hat | {verified.beta_hat_final:.3g} rad/s2 | |",
              f"| beta_hat slope, last 10 % | {verified.beta_hat_growth:.3g} rad/s2 per s | |",
              "", f"Spec met: **{doc['spec']['met']}**.", ""]
    if doc["warnings"]:
        lines += ["## Warnings", ""] + [f"* {w}" for w in doc["warnings"]] + [""]
    lines += ["## Figures", ""] + [f"![{n}]({n})" for n in doc.get("figures", [])] + [""]
    return "\n".join(lines)


def analyze(scenario_path, controller: str = "controller") -> str:
    """The linear analysis (Markdown) of a scenario's instance of our ESOController."""
    from esoservo.runs.workspace import load as load_scenario   # shipped ones: our FMUs in ./fmus
    from esoservo.servo.model import PARAMETERS, MotorParameters
    from esoservo.controller_fmu import interface
    scenario = load_scenario(scenario_path)
    system = scenario.system
    if controller not in system.instances:
        raise ValueError(f"{scenario_path}: no instance {controller!r}; instances: "
                         f"{', '.join(system.instances)}")
    spec = system.instances[controller]
    start = {v.name: v.start for v in interface.VARIABLES}
    values = dict(start)
    values.update(getattr(spec, "parameters", {}) or {})
    law = LAWS[int(values["law"])].name
    gains = Gains(**{f.name: float(values[f.name]) for f in fields(Gains)})   # named as the parameters
    nominal = MotorParameters(*(float(values[p.name + interface.NOMINAL]) for p in PARAMETERS))
    Ts = float(values["Ts"])
    a = linear.analyze(law, gains, nominal, Ts)
    return "\n".join([f"# Linear analysis of {scenario_path} ({controller}, {law})", "",
                      f"{report.gains_line(law, gains, Ts)}; nominal m = {nominal.m:g} kg.m2, "
                      f"kf = {nominal.kf:g} N.m/V, B = {nominal.B:g} N.m.s/rad.", "",
                      f"Left out: {report.LEFT_OUT}.", ""] + report.analysis_lines(a)) + "\n"
