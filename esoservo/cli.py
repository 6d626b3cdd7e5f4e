"""esoservo: build the FMUs, co-simulate scenarios, reproduce the paper.

    esoservo build [--fmi 2|3|both] [--out DIR] [--platforms LIST] [--force]
                                          (default: ./fmus; only what changed; every platform found)
    esoservo run SCENARIO [--set inst.var=value ...] [--signal NAME=FILE.csv ...] [--out DIR]
                                                                 (TOML, .ssp or .ssd)
    esoservo inspect FMU|SCENARIO
    esoservo export-ssp SCENARIO -o FILE.ssp [--ssv]
    esoservo reproduce [--out DIR] [--stop-time T]
    esoservo plot RESULT.csv [VAR ...] [-o FILE.png] [--from T] [--to T] [--title TEXT] [--format png|svg|pdf]
    esoservo crosscheck [--out DIR] [--simulate]
    esoservo study STUDY.toml [--out DIR] [--scheduler ADDRESS] [--workers N] [--limit N] [--native]
                              [--max-points N] [--format png|svg|pdf]
    esoservo scenarios [--copy DIR]
    esoservo tune MOTOR.toml [--out DIR] [--law LAW] [--python] [--workers N] [--target-share S]
    esoservo analyze SCENARIO [--controller NAME]
    esoservo report DIR                                          (DIR/report.html)
    esoservo --version

The paper's scenarios and the studies are shipped with esoservo and found by name from any
folder (`esoservo run case2_ofceso`, `esoservo study studies/monte_carlo.toml`); FMUs and results
go to the current folder (./fmus, ./out), our FMUs built there on first use.
"""
from __future__ import annotations

import argparse
import importlib
import sys
from pathlib import Path

from esoservo.base.arguments import Parser   # no abbreviations, subcommands' own usage
from esoservo.base.paths import SCENARIOS as SCENARIO_DIR
from esoservo.runs.figure_files import FORMATS as FIGURE_FORMATS
from esoservo.controller_fmu.laws import DEFAULT_LAW, LAWS   # the one list of laws

# each command's handler, in its room ("module:function"); imported when the command runs
COMMANDS = {
    "build": "esoservo.runs.commands:build",
    "run": "esoservo.runs.commands:run",
    "inspect": "esoservo.runs.commands:inspect",
    "export-ssp": "esoservo.runs.commands:export_ssp",
    "reproduce": "esoservo.runs.commands:reproduce",
    "plot": "esoservo.runs.commands:plot",
    "scenarios": "esoservo.runs.commands:scenarios",
    "crosscheck": "esoservo.verify.crosscheck:command",
    "study": "esoservo.study.command:command",
    "tune": "esoservo.tune.cli_handler:tune",
    "analyze": "esoservo.tune.cli_handler:tune",
    "report": "esoservo.report.command:command",
}


def _handler(command):
    module, _, name = COMMANDS[command].partition(":")
    return getattr(importlib.import_module(module), name)


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version
    try:
        return version("esoservo")
    except PackageNotFoundError:   # run from a source tree that is not installed
        return "unknown (not installed)"


def _platform_names(text: str) -> list[str]:
    """--platforms of build: names of esoservo.base.cc.PLATFORMS (one line listing them else)."""
    from esoservo.base import cc
    try:
        return [cc.platform(name.strip()).name for name in text.split(",") if name.strip()]
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def build_parser() -> Parser:
    """esoservo's parser with every subcommand (tests/test_cli_abbrev.py walks them)."""
    parser = Parser(prog="esoservo", description=__doc__,
                    formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"esoservo {_version()}",
                        help="print esoservo's version and exit")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("build", help="build the DCMotor, ESOController and Trajectory FMUs")
    p.add_argument("--out", "--dest", dest="dest", type=Path, default=None, metavar="DIR",
                   help="folder for the FMUs (default: fmus/ in the current folder; the native "
                   "builds go to DIR/native/)")
    p.add_argument("--fmi", choices=("2", "3", "both"), default="both",
                   help="FMI version: 2 (Model.fmu), 3 (Model_fmi3.fmu) or both (default)")
    p.add_argument("--platforms", type=_platform_names, default=None, metavar="LIST",
                   help="the native FMUs' binaries, comma-separated: x86_64-linux (linux64), "
                   "x86_64-windows (win64), aarch64-linux (default: every one whose compiler "
                   "is installed; a missing one is named with its package)")
    p.add_argument("--force", action="store_true", help="rebuild every FMU, also those whose "
                   "sources did not change since their build (X.fmu.stamp beside each)")
    p = sub.add_parser("run", help="one co-simulation from a scenario file")
    p.add_argument("scenario", type=Path, help="a TOML scenario, an .ssp or an .ssd; or the name "
                   "of a shipped scenario (esoservo scenarios lists them)")
    p.add_argument("--set", action="append", metavar="INST.VAR=VALUE",
                   help="override a parameter (or simulation.stop_time etc.); repeatable")
    p.add_argument("--out", type=Path, default=None,
                   help="output folder (default: out/<name> in the current folder: the "
                   "scenario file's name, or its folder's for scenario.toml, e.g. "
                   "out/tune/X/scenario.toml -> out/X)")
    p.add_argument("--stop-time", type=float, default=None, metavar="T",
                   help="end the run at T s (as --set simulation.stop_time=T)")
    p.add_argument("--signal", action="append", metavar="NAME=FILE.csv",
                   help="a signal table: replaces [signals.NAME] of the scenario, or binds an "
                   "SSP's system inputs named like its columns; repeatable")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr (one "
                   "is drawn on a terminal only)")
    p.add_argument("--native", action="store_true", help="use the Python-free builds of our FMUs "
                   "(fmus/native/) wherever the scenario names one")
    p = sub.add_parser("inspect", help="what an FMU or a scenario contains (variables, wiring)")
    p.add_argument("path", type=Path, help="an .fmu, a TOML scenario, an .ssp or an .ssd")
    p = sub.add_parser("export-ssp", help="write a scenario as an SSP 1.0 archive (FMUs included)")
    p.add_argument("scenario", type=Path, help="the TOML scenario to export")
    p.add_argument("-o", "--output", type=Path, required=True, help="the .ssp file to write")
    p.add_argument("--ssv", action="store_true", help="parameters in resources/<instance>.ssv "
                   "files instead of inline parameter sets")
    p.add_argument("--set", action="append", metavar="INST.VAR=VALUE",
                   help="override a parameter or simulation setting before export; repeatable")
    p = sub.add_parser("reproduce", help="build, run the paper's six cases, write figures and metrics")
    p.add_argument("--out", type=Path, default=None,
                   help="output folder (default: out/paper in the current folder)")
    p.add_argument("--stop-time", type=float, default=None, help="shorten every run (s)")
    p.add_argument("--jobs", type=int, default=2, help="parallel processes (default 2)")
    p.add_argument("--native", action="store_true", help="use the Python-free builds of our FMUs")
    p.add_argument("--scenarios", type=Path, default=SCENARIO_DIR,
                   help="folder of the paper's scenario files (default: the shipped ones, with "
                   "the FMUs built into ./fmus); the FMUs of another folder are built into the "
                   "fmus/ folder beside it")
    p.add_argument("--format", action="append", choices=FIGURE_FORMATS, default=None,
                   help="figure format: png (200 dpi, default), svg or pdf; repeatable")
    p = sub.add_parser("plot", help="plot recorded variables of a result CSV")
    p.add_argument("csv", type=Path, help="a result.csv written by esoservo run, or a result.npy "
                   "of esoservo reproduce")
    p.add_argument("names", nargs="*", help="columns to plot (default: all)")
    p.add_argument("-o", "--output", type=Path, default=None,
                   help="the figure to write (default: the CSV's name with the format's suffix)")
    p.add_argument("--from", dest="start", type=float, default=None, metavar="T",
                   help="plot from this time on (s)")
    p.add_argument("--to", dest="stop", type=float, default=None, metavar="T",
                   help="plot up to this time (s)")
    p.add_argument("--title", default=None,
                   help="the figure's title (default: the run's description from run.json)")
    p.add_argument("--format", choices=FIGURE_FORMATS, default=None,
                   help="png (200 dpi), svg or pdf (default: -o's suffix, else png)")
    p.add_argument("--partial", action="store_true",
                   help="also plot the partial result of a run that did not complete")
    p = sub.add_parser("crosscheck", help="FMI cross-check folders of our FMUs (esoservo/verify/crosscheck.py)")
    p.add_argument("--out", type=Path, default=None,
                   help="output folder (default: out/crosscheck in the current folder)")
    p.add_argument("--simulate", action="store_true", help="also simulate with fmpy and validate")
    p = sub.add_parser("study", help="a parameter study / Monte Carlo of a scenario on Dask "
                       "(esoservo/study/)")
    p.add_argument("study", type=Path, help="the study file, or the name of a shipped study "
                   "(esoservo scenarios lists them)")
    p.add_argument("--out", type=Path, default=None, help="output folder (default: out/studies/<study>)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="an existing Dask cluster's scheduler, e.g. tcp://10.0.0.5:8786")
    p.add_argument("--workers", type=int, default=None, help="local worker processes "
                   "(default: one per core); 0: run in this process without Dask")
    p.add_argument("--limit", type=int, default=None, help="run only the first N points")
    p.add_argument("--max-points", type=int, default=None, metavar="N",
                   help="refuse a study of more than N points before any is made "
                   "(default: 1000000)")
    p.add_argument("--set", action="append", metavar="INST.VAR=VALUE",
                   help="override for every point (e.g. simulation.stop_time=10); repeatable")
    p.add_argument("--native", action="store_true", help="use the Python-free builds of our FMUs")
    p.add_argument("--format", action="append", choices=FIGURE_FORMATS, default=None,
                   help="figure format: png (200 dpi, default), svg or pdf; repeatable")
    p = sub.add_parser("scenarios", help="list the shipped scenarios and studies, or copy them "
                       "into a folder to edit")
    p.add_argument("--copy", type=Path, default=None, metavar="DIR",
                   help="copy them into DIR/scenarios and DIR/scenarios/studies (existing files are kept)")
    _tune_parsers(sub)
    p = sub.add_parser("report", help="DIR/report.html: one self-contained interactive page "
                       "(traces, metrics, spec, a study's points) of an output folder")
    p.add_argument("folder", type=Path, metavar="DIR", help="the output folder of esoservo run, "
                   "reproduce, tune or study")
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)

    from esoservo.cosim import interrupt
    from esoservo.base.tempdirs import remove_leftovers
    from esoservo.runs.commandline import handle
    remove_leftovers()      # what SIGKILLed runs left in the temporary folder
    with interrupt.installed():
        return handle(_handler(args.command), args)


def _tune_parsers(sub):
    """The tune and analyze subcommands (esoservo/tune)."""
    p = sub.add_parser("tune", help="from a motor file (datasheet + spec) to a tuned, verified "
                       "controller: scenario.toml, tuning.md, tuning.json, figures")
    p.add_argument("motor", type=Path, help="the motor file (TOML; docs/your_motor.md)")
    p.add_argument("--out", type=Path, default=None, help="output folder (default: out/tune/<motor>)")
    p.add_argument("--law", choices=[law.key for law in LAWS], default=DEFAULT_LAW.key,
                   help=f"the control law to tune (default: {DEFAULT_LAW.key})")
    p.add_argument("--native", dest="native", action="store_true", default=True,
                   help="run the Python-free builds of our FMUs (the default)")
    p.add_argument("--python", dest="native", action="store_false",
                   help="run the Python builds instead (slower)")
    p.add_argument("--fmus", type=Path, default=None, help="folder of our FMUs, built there if "
                   "missing (default: fmus/ in the current folder); scenario.toml names them")
    p.add_argument("--workers", type=int, default=None, metavar="N", help="the refinement's "
                   "runs after the first on a local Dask cluster of N workers when that is "
                   "expected faster (default: one per core; 0 or 1: never)")
    from esoservo.tune import DEFAULT_TARGET_SHARE
    p.add_argument("--target-share", type=float, default=None, metavar="SHARE", help="the share "
                   "of each spec bound (max_error, max_chatter) a run is aimed to take, in (0, 1] "
                   f"(default {DEFAULT_TARGET_SHARE:g}): tune stops at the first run within it; the "
                   "verdict is the spec itself (exit 0 whenever the verification meets it)")
    p = sub.add_parser("analyze", help="linear analysis of a scenario's ESOController: margins, "
                       "bandwidth, sensitivity, sensor noise to u")
    p.add_argument("scenario", type=Path, help="a TOML scenario with our ESOController, or the "
                   "name of a shipped scenario (esoservo scenarios lists them)")
    p.add_argument("--controller", default="controller", help="the ESOController instance's name")


if __name__ == "__main__":
    sys.exit(main())
