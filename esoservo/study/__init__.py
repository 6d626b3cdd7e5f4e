"""Parameter studies of any scenario: grids and Monte Carlo, run on Dask, nothing lost.

The room, by job: spec (what a study is), loader (reading a study file), factors (grids,
random draws, designs, points), measure (one run's metrics and spec verdict), store (points'
keys, records, counts, runs.csv), cluster (reaching Dask), runner (running the points), report
(figures, summary.md), coverage (the fraction of runs meeting the spec, per design),
sensitivity (Sobol' and Morris indices), command (`esoservo study`).

A study file (TOML, paths relative to it):

    description = "Sample time"
    scenario = "../case1_ofceso.toml"     # the base scenario, relative to this file
    combine = "product"      # full factorial (default) or "zip" (all factors of one length)
    timeout = 600            # s of wall time per point (default: none)
    [set]                    # overrides of every point, like `esoservo run --set`
    "simulation.stop_time" = 10.0
    [random]                 # for random factors: one Monte Carlo sample = one draw of each
    samples = 500
    seed = 1
    [[factor]]
    name = "Ts"              # the column name (unit = "..." to name its unit; default: the variable's)
                             # `key = "controller.Ts"`, or several keys set to the same value:
    keys = ["controller.Ts", "simulation.step_size", "simulation.output_interval"]
    values = [1e-4, 2e-4]    # or linspace = {start, stop, count}, logspace = {start, stop, count}
                             # (start/stop are values, not exponents), or one random law:
                             # uniform = {low, high}, normal = {mean, std}, lognormal = {median, sigma}
    [[factor]]
    name = "law"             # a factor of whole override sets, one table per level
    [factor.levels.baseline]
    "controller.law" = 0
    [metrics]
    scenario = true          # the metrics of metrics.json (esoservo/runs/metrics.py), without wall
                             # time, as `esoservo run` computes and names them for the base
                             # scenario (its own [metrics] table: error, input, windows); the
                             # true-error ones (rms_true_error_after_5s, ...) where the base
                             # scenario has reference.x1d and plant.theta_true
    signals = { "plant.omega" = ["final", "max_abs", "rms"] }    # also: max, min, mean, rms_after_5s
                             # a signal may be a difference: "reference.x1d - plant.theta_true"
    [diverge]                # max |signal| beyond which a run counts as diverged
    "controller.z1" = 1.0
    [trace]                  # optional: a down-sampled trace per run, in runs/<key>.json
    signals = ["controller.z1"]
    points = 200
    [figures]
    metrics = ["rms_z1_after_5s"]
    [spec]                   # optional: upper limits of metrics, drawn in the figures;
    rms_z1_after_5s = 1e-5   # summary.md gives the fraction of runs within each, and
    settling_time = 2.0      # the run's spec (esoservo/runs/spec.py; replaces the base scenario's
    max_error = 2e-3         # [spec]; max_chatter, max_voltage too): each run stores its verdict
                             # (met, each bound's value, limit, margin), summary.md and the last
                             # line give the fraction meeting it (esoservo/study/coverage.py says
                             # what it counts for each design, with a 95 % Wilson interval where
                             # the runs are a random sample)

    design = "sobol"         # optional: the random factors' design: "monte_carlo" (default: joint
                             # draws), "sobol" (Saltelli: N (2D + 2) rows for D random factors,
                             # samples = N a power of 2; Sobol' S1 and ST with 95 % intervals) or
                             # "morris" (samples = N trajectories of D + 1 points, uniform factors,
                             # [random] levels = 4); indices by SALib in sensitivity.json and
                             # summary.md, a bar chart per figure metric (esoservo/study/sensitivity.py)

Counts: a design may repeat a point (Saltelli's design of two factors: rows AB_1 = BA_2 and
AB_2 = BA_1); a repeated point is the same run, made and stored once, so every count says
points and distinct runs ("384 points = 256 distinct runs: 256 ok", esoservo/study/store.py).
Ctrl-C stops a study with one line, the stored runs kept (the local cluster's workers ignore
SIGINT: esoservo/study/cluster.py); a progress bar shows on a terminal only.

Random factors are drawn together (`samples` joint draws, each factor from its own
stream seeded by (seed, factor index)) and enter the product as one factor; under "zip"
every factor needs `samples` values. Every mistake of the file is reported at once, one
StudyError line each, before any point runs. Each finished point is stored at once as DIR/runs/<key>.json (key: a hash of
the FMUs' GUIDs, the base scenario's text and the point's overrides); a rerun skips them,
and moves a stored file it cannot use (not JSON, the wrong shape) to DIR/runs-aside/ and runs
its point again. The number of points is known before any is made: more than --max-points
(default 10^6) is refused. One study at a time per DIR (the lock of `esoservo run`).
"""
from esoservo.study.spec import MAX_POINTS, STATUSES, Factor, Point, Study, StudyError
from esoservo.study.loader import load_point_scenario, load_study
from esoservo.study.measure import measure_point
from esoservo.study.store import load_record, point_key, store_record, write_table
from esoservo.study.cluster import connect
from esoservo.study.runner import run_point, run_study

__all__ = ["MAX_POINTS", "STATUSES", "Factor", "Point", "Study", "StudyError", "connect",
           "load_point_scenario", "load_record", "load_study", "measure_point", "point_key",
           "run_point", "run_study", "store_record", "write_table"]
