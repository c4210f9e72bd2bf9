"""The ``tbi`` command line (also ``python -m tbi_env``).

Subcommands live in :mod:`tbi_env.commands`, one module each; see that package's docstring.
"""

from __future__ import annotations

import argparse
import importlib
import sys

# Subcommand modules, in the order ``tbi --help`` lists them.
COMMAND_MODULES = (
    "irregularity",
    "simulate",
    "model",
    "paper",
    "env_demo",
    "benchmark",
)


def build_parser() -> argparse.ArgumentParser:
    """Return the top-level parser with every available subcommand."""
    parser = argparse.ArgumentParser(
        prog="tbi",
        description="tbi-env: train-rail-bridge interaction solver and track-maintenance RL environment.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        modname = f"tbi_env.commands.{name}"
        try:
            module = importlib.import_module(modname)
        except ModuleNotFoundError as exc:  # a subcommand not built yet
            if exc.name == modname:
                continue
            raise
        module.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the CLI; return the process exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except (ValueError, TypeError) as exc:
        print(f"tbi {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
