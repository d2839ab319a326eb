"""The `formation` command: simulate, sitl, fly, bench, mission, sweep.

Each subcommand lives in its own module with ``add_arguments(parser)`` and ``run(args) -> int``;
only the one named on the command line is imported, so `formation --help` stays fast.  User errors (``UserError``:
a bad mission file, argument or connection URL) print one line on stderr and exit with status 2;
Ctrl-C exits with 130.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import sys
from typing import NoReturn

from rich.console import Console

from .errors import UserError

# subcommand -> (module, help)
COMMANDS = {
    "simulate": ("autopilot.simulate", "fly a mission in-process (plant + controllers, no MAVLink)"),
    "sitl": ("autopilot.sitl_cli", "serve a mission's vehicles (or ad-hoc ones) as MAVLink autopilots"),
    "bench": ("autopilot.bench", "benchmarks: simulate, sitl, loop"),
    "sweep": ("autopilot.campaign.cli", "run a campaign of simulate runs (grid / Monte Carlo) on Dask"),
}
OPTIONAL_COMMANDS = {
    "fly": ("autopilot.companion.cli", "fly a mission's formation over MAVLink (bundled SITL by default)"),
    "mission": ("autopilot.inspection.cli", "check and plan inspection missions"),
}


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # one line, exit 2, like our other user errors
        self.exit(2, f"{self.prog}: error: {message}\n")


def _available_commands() -> dict[str, tuple[str, str]]:
    out = dict(COMMANDS)
    for name, (module, help_text) in OPTIONAL_COMMANDS.items():
        if importlib.util.find_spec(module.rsplit(".", 1)[0]) is not None:
            out[name] = (module, help_text)
    return out


def build_parser(argv: list[str]) -> argparse.ArgumentParser:
    """The parser; only the subcommand named in ``argv`` (if any) gets its arguments imported."""
    commands = _available_commands()
    chosen = next((a for a in argv if not a.startswith("-")), None)
    parser = _Parser(prog="formation", description="Leader-follower UAV/UGV formations over MAVLink (ANSTS-SMC).")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name, (module, help_text) in commands.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        if name == chosen:
            importlib.import_module(module).add_arguments(p)
            p.set_defaults(module=module)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    args = build_parser(argv).parse_args(argv)
    try:
        return int(importlib.import_module(args.module).run(args) or 0)
    except UserError as exc:
        Console(stderr=True).print(f"formation {args.command}: error: {exc}", markup=False, highlight=False,
                                   soft_wrap=True)
        return 2
    except KeyboardInterrupt:
        Console(stderr=True).print("interrupted", markup=False)
        return 130


if __name__ == "__main__":
    sys.exit(main())
