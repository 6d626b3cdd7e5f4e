"""The paper's figures 1-8 from the six runs, and plots of any recorded result."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from esoservo.runs.figure_files import save_figure  # noqa: E402

from esoservo.controller_fmu.laws import LAWS  # noqa: E402 (the one list of laws)

# the paper's three laws (their runs are case<c>_<key>), in its colours
PAPER_LAWS = [law for law in LAWS if law.in_paper]
COLORS = dict(zip((law.key for law in PAPER_LAWS), ("tab:red", "tab:blue", "tab:green")))
SWITCHING = [law.key for law in PAPER_LAWS if law.robust_gain]   # figs 3, 4, 6, 7: their inputs
ADAPTIVE = next(law.key for law in PAPER_LAWS if law.robust_gain == "adaptive")   # figs 1, 8
# the columns paper_figures reads (what reproduce records of each case)
PAPER_COLUMNS = ("reference.x1d", "controller.z1", "controller.u", "controller.beta_hat")


def _save(fig, path: Path, formats=None) -> list[Path] | Path:
    """formats None: `path` as it is named (PNG); else one file per format beside it, a list."""
    fig.tight_layout()
    targets = [Path(path)] if formats is None else [Path(path).with_suffix("." + f) for f in formats]
    save_figure(fig, targets)
    return targets[0] if formats is None else targets


def _axes(title, ylabel):
    fig, ax = plt.subplots(figsize=(7.5, 3.4))
    ax.set_title(title)
    ax.set_xlabel("time [s]")
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    return fig, ax


def _legend(ax):
    """The legend outside the axes, right of them: never over the data (figs 2 and 5 had it over
    a law's peaks, fig 8 over case 1's beta_hat); tight_layout makes room for it."""
    return ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0,
                     frameon=False)


def paper_figures(results: dict, out_dir: Path, formats=("png",)) -> list[Path]:
    """results: {"case1_<law key>": Result, ...}; writes fig1 ... fig8 into out_dir in each format."""
    out_dir = Path(out_dir)
    written = []
    for fig, name in paper_figure_objects(results):
        written.extend(_save_formats(fig, out_dir / name, formats))
    return written


def paper_figure_objects(results: dict):
    """(matplotlib Figure, file name) of the paper's figures 1-8, one at a time (each is closed
    when it is saved); results as for paper_figures."""
    import numpy as np
    first = f"case2_{ADAPTIVE}"
    ref = results[first] if first in results else next(iter(results.values()))
    fig, ax = _axes("Fig. 1: desired trajectory x1d = atan(sin t)(1 - exp(-0.01 t^3))", "x1d [rad]")
    ax.plot(ref.time, ref["reference.x1d"], "k")
    yield fig, "fig1_trajectory.png"

    number = 2
    for case in (1, 2):
        # the paper's linear panel, and |z1| on a log scale below it: the adaptive law's error
        # decays to 1e-7 rad, a flat line on the linear scale
        fig, (ax, ax_log) = plt.subplots(2, 1, figsize=(8.4, 5.6), sharex=True,
                                         gridspec_kw={"height_ratios": [1, 1]})
        ax.set_title(f"Fig. {number}: tracking errors, case {case}")
        ax.set_ylabel("z1 [rad]")
        ax_log.set_ylabel("|z1| [rad]")
        ax_log.set_xlabel("time [s]")
        for law in COLORS:
            r = results.get(f"case{case}_{law}")
            if r is not None:
                z1 = np.asarray(r["controller.z1"], dtype=float)
                ax.plot(r.time, z1, color=COLORS[law], lw=0.8, label=law.upper())
                ax_log.semilogy(r.time, np.maximum(np.abs(z1), 1e-12), color=COLORS[law], lw=0.6)
        for a in (ax, ax_log):
            a.grid(True, alpha=0.3, which="both")
        ax_log.set_ylim(bottom=1e-9)
        _legend(ax)
        yield fig, f"fig{number}_case{case}_errors.png"
        number += 1
        for law in SWITCHING:
            r = results.get(f"case{case}_{law}")
            if r is None:
                continue
            fig, ax = _axes(f"Fig. {number}: control input of {law.upper()}, case {case}", "u [V]")
            ax.plot(r.time, r["controller.u"], color=COLORS[law], lw=0.5)
            yield fig, f"fig{number}_case{case}_{law}_input.png"
            number += 1
    fig, ax = _axes(f"Fig. {number}: adaptive gain beta_hat of {ADAPTIVE.upper()}", "beta_hat [rad/s2]")
    fig.set_size_inches(8.4, 3.4)
    for case, style in ((1, "-"), (2, "--")):
        r = results.get(f"case{case}_{ADAPTIVE}")
        if r is not None:
            ax.plot(r.time, r["controller.beta_hat"], "g" + style, label=f"case {case}")
    _legend(ax)
    yield fig, f"fig{number}_beta_hat.png"


def _save_formats(fig, path, formats):
    return _save(fig, path, formats)


def read_result(path):
    """A recorded result as an esoservo.cosim Result: result.npy (numpy.load; what reproduce
    writes) or a result CSV (esoservo.cosim.read_csv), by the file's suffix."""
    if Path(path).suffix.lower() != ".npy":
        from esoservo.cosim import read_csv
        return read_csv(path)
    import numpy as np
    from esoservo.cosim import ConfigurationError
    from esoservo.cosim.result import Result
    try:
        with open(path, "rb") as f:
            if f.read(6) != b"\x93NUMPY":
                raise ValueError("no .npy header")
        values = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as e:
        raise ConfigurationError(f"{path}: not a NumPy .npy result ({str(e)[:80]})") from None
    if values.dtype.names is None or values.dtype.names[0] != "time":
        raise ConfigurationError(f"{path}: not a result of ours (a structured array with "
                                 f"\"time\" first)")
    return Result(values, {"source": str(path)})


def column_units(csv_path) -> dict:
    """{column: unit} of a result CSV, from the model descriptions of the FMUs its run.json
    names ({} where that file or an FMU is gone: the plot then has no units)."""
    import json
    from esoservo.cosim.fmufile import model_description as read_model_description
    try:
        instances = json.loads((Path(csv_path).parent / "run.json").read_text())["instances"]
    except (OSError, ValueError, KeyError, TypeError):
        return {}
    units = {}
    for name, info in (instances.items() if isinstance(instances, dict) else ()):
        try:
            md = read_model_description(info["fmu"])
        except Exception:   # a moved or foreign FMU: no units from it, the plot still comes
            continue
        for v in md.modelVariables:
            unit = v.unit or (v.declaredType.unit if v.declaredType is not None else None)
            if unit:
                units[f"{name}.{v.name}"] = unit
    return units


def plot_columns(result, names, path: Path, title: str = "", units=None, start=None,
                 stop=None, formats=None):
    """One panel per recorded variable, y labels with their units ({name: unit}); only the
    rows with start <= time <= stop (s) when given. formats: see _save."""
    import numpy as np
    names = list(names) or [n for n in result.names]
    units = units or {}
    time = np.asarray(result.time)
    keep = np.ones(len(time), dtype=bool)
    if start is not None:
        keep &= time >= start
    if stop is not None:
        keep &= time <= stop
    fig, axes = plt.subplots(len(names), 1, figsize=(7.5, 2.0 * len(names) + 0.6), sharex=True,
                             squeeze=False)
    for ax, name in zip(axes[:, 0], names):
        ax.plot(time[keep], np.asarray(result[name])[keep], lw=0.8)
        ax.set_ylabel(f"{name} [{units[name]}]" if units.get(name) else name, fontsize=8)
        ax.grid(True, alpha=0.3)
    axes[-1, 0].set_xlabel("time [s]")
    if title:
        axes[0, 0].set_title(title)
    return _save(fig, Path(path), formats)
