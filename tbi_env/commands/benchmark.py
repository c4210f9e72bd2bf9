"""``tbi benchmark``: the maintenance-policy benchmark (delegates to :mod:`agents.benchmark`).

The options are those of ``python -m agents.benchmark``. Every path and list is checked here before
anything is evaluated or written. Saved PPO models (``--ppo MODEL.zip``) are pickles: loading one
executes code, so evaluate only files you trust.
"""

from __future__ import annotations

import argparse
import json

from tbi_env.commands._args import (
    CliError,
    check_input_dir,
    check_input_file,
    check_installed,
    check_output_dir,
    int_type,
    scenarios_type,
)


def _json_object(text: str) -> dict:
    try:
        value = json.loads(text)
    except json.JSONDecodeError as exc:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not valid JSON ({exc.msg}); valid: a JSON object"
        ) from None
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(
            f'{text!r} is not a JSON object; valid: e.g. \'{{"model": "small"}}\''
        )
    return value


# option dest -> stricter argparse type (the parser itself is agents.benchmark.build_parser)
_TYPES = {
    "scenarios": scenarios_type,
    "oracle_scenarios": scenarios_type,
    "n_scenarios": int_type(1),
    "env_kwargs": _json_object,
    "n_workers": int_type(1, 256),
    "grid_scenarios": int_type(1),
    "seed": int_type(0),
}


def configure(p: argparse.ArgumentParser) -> None:
    """Add the options of ``tbi benchmark`` (those of :func:`agents.benchmark.build_parser`) to ``p``."""
    from agents import benchmark as B

    p.description = B.__doc__.split("\n\n")[0] + "\n\n" + __doc__.split("\n\n", 1)[1]
    B.build_parser(p)
    for action in p._actions:  # argparse has no public API to change an option's type
        if action.dest in _TYPES:
            action.type = _TYPES[action.dest]
    p.set_defaults(func=_run)


def _check(args) -> None:
    """Every check of the arguments, before any evaluation or write."""
    from agents import benchmark as B

    names = None if args.policies is None else [n.strip() for n in args.policies.split(",") if n.strip()]
    unknown = [n for n in names or () if n not in B.DEFAULT_POLICIES]
    if names is not None and (not names or unknown):
        raise CliError(
            f"--policies = {args.policies!r}: unknown {unknown or 'empty list'}; "
            f"valid: comma-separated from {','.join(B.DEFAULT_POLICIES)}"
        )
    if args.scenarios is not None and args.n_scenarios is not None:
        raise CliError("give --scenarios or --n-scenarios, not both")
    for path in args.ppo:
        if not str(path).endswith(".zip"):
            raise CliError(f"--ppo = {str(path)!r} is not a .zip file (a saved stable-baselines3 model)")
        check_input_file("--ppo", path, what="model .zip")
    if args.reference_dir is not None:
        check_input_dir("--reference-dir", args.reference_dir)
    if not args.no_plot:
        check_installed("tbi benchmark (without --no-plot)", ["matplotlib"], "plot")
    if args.ppo:
        check_installed("--ppo", ["stable_baselines3", "torch"], "rl")
    check_output_dir("--out", args.out)
    if not args.no_cache:
        check_output_dir("--cache-dir", args.cache_dir)


def _run(args) -> int:
    from agents import benchmark as B
    from agents.evaluation import set_single_thread

    _check(args)
    # the parsed lists go back as the text agents.benchmark parses (same indices)
    for dest in ("scenarios", "oracle_scenarios"):
        value = getattr(args, dest)
        if isinstance(value, list):
            setattr(args, dest, ",".join(str(i) for i in value))
    set_single_thread()
    return B.run_from_args(args)
