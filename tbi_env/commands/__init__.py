"""Subcommands of the ``tbi`` command-line interface, one module each.

Every module defines ``add_parser(subparsers)``, which adds its subparser and sets
``func=<callable(args) -> int>`` as the parser default.
"""
