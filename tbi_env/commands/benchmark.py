"""``tbi benchmark``: the maintenance-policy benchmark (delegates to :mod:`agents.benchmark`)."""

from __future__ import annotations


def add_parser(subparsers) -> None:
    """Add the ``benchmark`` subcommand."""
    from agents import benchmark as B

    p = subparsers.add_parser(
        "benchmark",
        help="evaluate baselines, the oracle and saved PPO models on the fixed test scenarios",
        description=B.__doc__.split("\n\n")[0],
    )
    B.build_parser(p)
    p.set_defaults(func=_run)


def _run(args) -> int:
    from agents import benchmark as B
    from agents.evaluation import set_single_thread

    set_single_thread()
    return B.run_from_args(args)
