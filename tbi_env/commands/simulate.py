"""``tbi simulate``: one train passage over the bridge; prints the summary (``--json``) or a table.

Examples::

    tbi simulate --speed 300 --band 0.1 30 --seed 1 --json
    tbi simulate --speed 300 --smooth --dt 0.001 --plot passage.png
    tbi simulate --speed 325 --band 0.1 30 --seed 1 --no-contact-loss --model my_model.toml --json

Units at this edge: speed in km/h, band in m; the JSON summary is SI (m, m/s², N).
"""

from __future__ import annotations

import argparse
import json
import sys


def _dt(text: str):
    if text == "auto":
        return "auto"
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--dt must be 'auto' or seconds, got {text!r}") from None


def add_parser(sub) -> None:
    p = sub.add_parser(
        "simulate",
        help="simulate one train passage over the bridge",
        description="Simulate one passage (paper model by default) and print its summary.",
    )
    p.add_argument("--speed", type=float, default=300.0, help="train speed [km/h] (default 300)")
    p.add_argument(
        "--band",
        type=float,
        nargs=2,
        metavar=("LMIN", "LMAX"),
        default=None,
        help="irregularity wavelength band [m] (default: smooth rail)",
    )
    p.add_argument("--seed", type=int, default=None, help="seed of the generated irregularity")
    p.add_argument("--spectrum", default="german-low", help="irregularity spectrum (default german-low)")
    p.add_argument("--smooth", action="store_true", help="smooth rail (ignores --band)")
    p.add_argument("--no-contact-loss", action="store_true", help="linear contact spring, tension allowed")
    p.add_argument(
        "--dt", type=_dt, default=None, help="time step [s] or 'auto' (default: the solver default)"
    )
    p.add_argument("--model", default=None, help="model preset name or (partial) TOML file (default paper)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--plot", default=None, metavar="PNG", help="draw the time histories to this PNG")
    p.set_defaults(func=run)


def run(args) -> int:
    import tbi_env
    from tbi_env.physics.api import DEFAULT_DT

    band = None if args.smooth else (tuple(args.band) if args.band else None)
    seed = args.seed
    if band is not None and seed is None:
        raise ValueError("--band needs --seed (randomness is always explicit)")
    res = tbi_env.simulate(
        speed_kmh=args.speed,
        band=band,
        seed=seed if band is not None else None,
        model=args.model,
        dt=DEFAULT_DT if args.dt is None else args.dt,
        contact_loss=not args.no_contact_loss,
        spectrum=args.spectrum,
    )
    summ = res.summary()
    if args.plot:
        plot_passage(res, args.plot)
        summ["plot"] = str(args.plot)
    if args.json:
        json.dump(summ, sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        for k, v in summ.items():
            print(f"{k:32s} {v}")
    return 0


def plot_passage(res, path: str) -> None:
    """Draw the main time histories of a :class:`PassageResult` to a PNG (Agg backend)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    t = res.time
    fig, ax = plt.subplots(5, 1, figsize=(8, 11), sharex=True)
    ax[0].plot(t, 1e3 * res.bridge_displacement, lw=0.8)
    ax[0].set_ylabel("mid-span disp. [mm]")
    ax[1].plot(t, res.bridge_acceleration, lw=0.6)
    ax[1].set_ylabel("mid-span acc. [m/s²]")
    ax[2].plot(t, res.rail_acceleration, lw=0.4)
    ax[2].set_ylabel("rail acc. [m/s²]")
    ax[3].plot(t, res.carbody_acceleration, lw=0.8)
    ax[3].set_ylabel("car-body acc. [m/s²]")
    F = np.where(res.on_bridge, res.contact_force, np.nan)
    ax[4].plot(t, 1e-3 * F, lw=0.4)
    ax[4].set_ylabel("contact force on bridge [kN]")
    ax[4].set_xlabel("time [s]")
    for a in ax:
        a.grid(alpha=0.3)
    fig.suptitle(f"{res.model_name}: {res.speed_kmh:g} km/h, dt = {res.dt:g} s")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
