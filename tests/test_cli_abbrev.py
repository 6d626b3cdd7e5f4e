"""No abbreviated options on any command line of ours (argparse takes an unambiguous prefix of a
long option for it by default: `--nativ` would silently mean `--native`), and an unknown option
after a subcommand shows that subcommand's usage, not the top-level one."""
import argparse
import subprocess
import sys

import pytest

from conftest import REPO
from esoservo.base.arguments import Parser
from esoservo.cli import build_parser


def _subparsers(parser, path=()):
    """(command path, parser) of the parser and of every subparser below it."""
    yield path, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _subparsers(sub, path + (name,))


def _long_options(parser):
    return [s for a in parser._actions for s in a.option_strings if s.startswith("--")]


def _cases():
    cases = []
    for path, parser in _subparsers(build_parser()):
        options = _long_options(parser)
        for option in options:
            # every prefix that argparse would have taken for this option alone
            for end in range(3, len(option)):
                prefix = option[:end]
                if sum(o.startswith(prefix) for o in options) == 1 and prefix not in options:
                    cases.append((path, option, prefix))
    return cases


CASES = _cases()


def _required(parser, path):
    """Arguments that satisfy everything else the command requires (its positionals, its
    required options; a command for the top level), so that the prefix is the only fault."""
    if not path:
        return ["scenarios"]
    out = []
    for action in parser._actions:
        if not action.option_strings and action.nargs not in ("*", "?"):
            out.append("x")
        elif action.option_strings and action.required:
            out += [action.option_strings[0], "x"]
    return out


def test_every_subcommand_is_walked_and_has_long_options():
    commands = {path for path, _ in _subparsers(build_parser())}
    assert {("run",), ("reproduce",), ("build",), ("study",), ("tune",), ("scenarios",)} <= commands
    assert all(isinstance(p, Parser) for _, p in _subparsers(build_parser()))
    assert any(option == "--native" for path, option, _ in CASES if path == ("run",))


@pytest.mark.parametrize("path,option,prefix", CASES,
                         ids=[" ".join(p) + " " + x for p, _, x in CASES])
def test_a_prefix_of_a_long_option_is_refused(path, option, prefix, capsys):
    parser = build_parser()
    with pytest.raises(SystemExit) as stop:
        parser.parse_args([*path, prefix, *_required(dict(_subparsers(parser))[path], path)])
    assert stop.value.code == 2
    err = capsys.readouterr().err
    # refused as the unknown option it is (not "expected one argument" of the full option, nor
    # a missing positional of a command that took it for the option)
    assert f"unrecognized arguments: {prefix}" in err, err
    assert err.splitlines()[0].startswith("usage: esoservo" + "".join(f" {p}" for p in path))


def test_the_full_option_and_its_equals_form_still_work():
    args = build_parser().parse_args(["run", "x.toml", "--native", "--out=here"])
    assert args.native and str(args.out) == "here"
    assert build_parser().parse_args(["reproduce", "--jobs", "1"]).jobs == 1


def _esoservo(*args):
    done = subprocess.run([sys.executable, "-m", "esoservo.cli", *args], cwd=REPO,
                          capture_output=True, text=True, timeout=60)
    return done.returncode, done.stderr


def test_an_unknown_option_after_a_subcommand_shows_its_usage_and_one_error_line():
    rc, err = _esoservo("run", "case1_pid", "--no-such-option", "2")
    assert rc == 2 and "Traceback" not in err
    assert err.startswith("usage: esoservo run ")
    assert "{build,run" not in err                     # not the top-level usage
    errors = [line for line in err.splitlines() if "error" in line]
    assert errors == ["esoservo run: error: unrecognized arguments: --no-such-option 2"]


def test_an_unknown_option_before_the_subcommand_is_the_top_levels():
    rc, err = _esoservo("--nativ", "run", "case1_pid")
    assert rc == 2 and err.startswith("usage: esoservo [-h]")
    assert err.splitlines()[-1] == "esoservo: error: unrecognized arguments: --nativ"


def test_python_m_cosim_refuses_abbreviations_too():
    done = subprocess.run([sys.executable, "-m", "esoservo.cosim", "x.toml", "--no-prog"],
                          cwd=REPO, capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert "unrecognized arguments: --no-prog" in done.stderr
