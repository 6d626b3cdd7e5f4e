"""The paper's figures keep their legends clear of the data: no point of any plotted line lies
under a legend (figures 2 and 5 had theirs over PID's peaks), and every legend is inside the
figure (not cut off)."""
import numpy as np
import pytest

from esoservo.cosim.result import Result
from esoservo.runs.figures import PAPER_COLUMNS, paper_figure_objects
from esoservo.runs.reproduce import PAPER_RUNS


def _results():
    """Signals that fill their axes: a dense oscillation over the whole time and range, so a
    legend anywhere inside the axes covers some of its points."""
    t = np.linspace(0.0, 50.0, 20001)
    results = {}
    for i, name in enumerate(PAPER_RUNS):
        values = np.zeros(len(t), dtype=[("time", "<f8")] + [(c, "<f8") for c in PAPER_COLUMNS])
        values["time"] = t
        wave = np.sin(2 * np.pi * (3.0 + i) * t)
        for j, column in enumerate(PAPER_COLUMNS):
            values[column] = (1 + 0.1 * j) * 1e-3 * wave + (2e-3 if column.endswith("beta_hat") else 0)
        results[name] = Result(values)
    return results


FIGURES = list(paper_figure_objects(_results()))


def test_the_legended_figures_are_the_errors_and_beta_hat():
    legended = [name for fig, name in FIGURES if any(ax.get_legend() for ax in fig.axes)]
    assert legended == ["fig2_case1_errors.png", "fig5_case2_errors.png", "fig8_beta_hat.png"]


@pytest.mark.parametrize("index", range(len(FIGURES)), ids=[name for _, name in FIGURES])
def test_no_data_point_lies_under_a_legend(index):
    fig, name = FIGURES[index]
    fig.tight_layout()               # as the figure is saved (runs/figures._save)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    legends = [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None]
    lines = [line for ax in fig.axes for line in ax.get_lines()]
    assert lines
    for legend in legends:
        box = legend.get_window_extent(renderer)
        assert fig.bbox.x0 <= box.x0 and box.x1 <= fig.bbox.x1, (name, box, fig.bbox)
        assert fig.bbox.y0 <= box.y0 and box.y1 <= fig.bbox.y1, (name, box, fig.bbox)
        for line in lines:
            points = line.get_transform().transform(np.column_stack(line.get_data()))
            under = ((points[:, 0] >= box.x0) & (points[:, 0] <= box.x1)
                     & (points[:, 1] >= box.y0) & (points[:, 1] <= box.y1))
            assert not under.any(), (name, line.get_label(), int(under.sum()))
