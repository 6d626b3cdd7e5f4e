"""The paper's figures 1-8 from the six runs, and plots of any recorded result."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

COLORS = {"pid": "tab:red", "dofc": "tab:blue", "ofceso": "tab:green"}


def _save(fig, path: Path) -> Path:
    """PNG written atomically (esoservo.cosim.outdir.atomic_file): never a half-written figure."""
    from esoservo.cosim.outdir import atomic_file
    fig.tight_layout()
    try:
        with atomic_file(path, "wb") as f:
            fig.savefig(f, dpi=120, format="png")
    finally:
        plt.close(fig)
    return path


def _axes(title, ylabel):
    fig, ax = plt.subplots(figsize=(7.5, 3.4))
    ax.set_title(title)
    ax.set_xlabel("time [s]")
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    return fig, ax


def paper_figures(results: dict, out_dir: Path) -> list[Path]:
    """results: {"case1_pid": Result, ...}; writes fig1.png ... fig8.png into out_dir."""
    out_dir = Path(out_dir)
    written = []
    ref = results["case2_ofceso"] if "case2_ofceso" in results else next(iter(results.values()))
    fig, ax = _axes("Fig. 1: desired trajectory x1d = atan(sin t)(1 - exp(-0.01 t^3))", "x1d [rad]")
    ax.plot(ref.time, ref["reference.x1d"], "k")
    written.append(_save(fig, out_dir / "fig1_trajectory.png"))

    number = 2
    for case in (1, 2):
        fig, ax = _axes(f"Fig. {number}: tracking errors, case {case}", "z1 [rad]")
        for law in ("pid", "dofc", "ofceso"):
            r = results.get(f"case{case}_{law}")
            if r is not None:
                ax.plot(r.time, r["controller.z1"], color=COLORS[law], lw=0.8, label=law.upper())
        ax.legend(loc="upper right")
        written.append(_save(fig, out_dir / f"fig{number}_case{case}_errors.png"))
        number += 1
        for law in ("dofc", "ofceso"):
            r = results.get(f"case{case}_{law}")
            if r is None:
                continue
            fig, ax = _axes(f"Fig. {number}: control input of {law.upper()}, case {case}", "u [V]")
            ax.plot(r.time, r["controller.u"], color=COLORS[law], lw=0.5)
            written.append(_save(fig, out_dir / f"fig{number}_case{case}_{law}_input.png"))
            number += 1
    fig, ax = _axes(f"Fig. {number}: adaptive gain beta_hat of OFCESO", "beta_hat [rad/s2]")
    for case, style in ((1, "-"), (2, "--")):
        r = results.get(f"case{case}_ofceso")
        if r is not None:
            ax.plot(r.time, r["controller.beta_hat"], "g" + style, label=f"case {case}")
    ax.legend(loc="lower right")
    written.append(_save(fig, out_dir / f"fig{number}_beta_hat.png"))
    return written


def plot_columns(result, names, path: Path, title: str = "") -> Path:
    """One panel per recorded variable."""
    names = list(names) or [n for n in result.names]
    fig, axes = plt.subplots(len(names), 1, figsize=(7.5, 2.0 * len(names) + 0.6), sharex=True,
                             squeeze=False)
    for ax, name in zip(axes[:, 0], names):
        ax.plot(result.time, result[name], lw=0.8)
        ax.set_ylabel(name, fontsize=8)
        ax.grid(True, alpha=0.3)
    axes[-1, 0].set_xlabel("time [s]")
    if title:
        axes[0, 0].set_title(title)
    return _save(fig, Path(path))
