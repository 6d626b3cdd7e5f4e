"""The argument parser of every esoservo command line (`esoservo` and its subcommands,
`python -m esoservo.cosim`): no abbreviated long options, and an unknown option after a
subcommand reported with that subcommand's usage.

argparse by default takes any unambiguous prefix of a long option for it (`--nativ` silently
means `--native`, and a later `--native-x` option would change what `--nativ` means); this parser
refuses it. add_subparsers makes every subparser of the parser's own class, so a new subcommand
cannot forget either rule.
"""
from __future__ import annotations

import argparse


class Parser(argparse.ArgumentParser):
    """argparse.ArgumentParser with allow_abbrev=False, always, and the subparsers of its class."""

    def __init__(self, *args, **kwargs):
        kwargs["allow_abbrev"] = False
        super().__init__(*args, **kwargs)

    def add_subparsers(self, **kwargs):
        kwargs.setdefault("parser_class", Subcommand)
        return super().add_subparsers(**kwargs)


class Subcommand(Parser):
    """A subcommand's parser: what it does not know (given after the subcommand's name) is an
    error of its own, with its usage, not the top-level usage argparse would print."""

    def parse_known_args(self, args=None, namespace=None):
        namespace, extras = super().parse_known_args(args, namespace)
        if extras:
            self.error(f"unrecognized arguments: {' '.join(extras)}")
        return namespace, extras
