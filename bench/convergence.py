"""Convergence study of the TRBI solver in the time step dt and the element length h (prints JSON).

For each irregularity band (default 0.1–30 m and 1–30 m, German low interference, seed 1, one shared
profile for every run) and speed, the paper model is run at dt = 1e-3 … 2.5e-5 s and the key outputs
(car body acceleration, contact force max, bridge acceleration, rail acceleration at mid-span) are
compared with the finest dt; then, at a fixed dt, the element length is refined. The JSON gives the
values, the relative errors against the finest run, the observed log-log slopes, the wall time per run,
and the dt the study supports (the largest dt with every output within ``--tol`` of the finest).

Usage::

    OMP_NUM_THREADS=1 python bench/convergence.py                 # full study (a few minutes)
    python bench/convergence.py --quick                           # 3 dts, 1 band, no mesh study
    python bench/convergence.py --speeds 300 400 --bands 1 30 --dts 1e-3 5e-4 2.5e-4
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
import warnings

import numpy as np

import tbi_env
from tbi_env.paper._common import RunOptions, shared_profiles

KEYS = ("carbody_acceleration_max", "contact_force_max", "bridge_acceleration_max", "rail_acceleration_max")
DEFAULT_DTS = (1e-3, 5e-4, 2.5e-4, 1.25e-4, 6.25e-5, 2.5e-5)
DEFAULT_H = (1.0, 0.5, 0.25, 0.125)


def _run(speed, profile, model, dt):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        t0 = time.perf_counter()
        try:
            res = tbi_env.simulate(speed_kmh=speed, irregularity=profile, model=model, dt=dt)
        except Exception as exc:  # a failed run is data too
            return {"error": f"{type(exc).__name__}: {exc}", "wall_s": time.perf_counter() - t0}
        wall = time.perf_counter() - t0
    s = res.summary()
    out = {k: float(s[k]) for k in KEYS}
    # the dynamic part of the contact force (its static part would hide the error)
    out["contact_force_dynamic_max"] = float(s["contact_force_max"] - res.static_wheel_loads.max())
    out["wall_s"] = wall
    return out


def _slope(xs, errs):
    xs, errs = np.asarray(xs, float), np.asarray(errs, float)
    ok = np.isfinite(errs) & (errs > 0)
    if ok.sum() < 2:
        return None
    return float(np.polyfit(np.log(xs[ok]), np.log(errs[ok]), 1)[0])


def _study(values, param_name, params):
    """Relative errors of every output against the finest (last) run, and slopes."""
    keys = (*KEYS, "contact_force_dynamic_max")
    finest = values[-1]
    rows = []
    for p, v in zip(params, values, strict=True):
        row = {param_name: p, **v}
        if "error" not in v and "error" not in finest:
            row["rel_err"] = {k: abs(v[k] - finest[k]) / abs(finest[k]) for k in keys}
        rows.append(row)
    slopes = {}
    if "error" not in finest:
        usable = [(p, r) for p, r in zip(params[:-1], rows[:-1], strict=True) if "rel_err" in r]
        for k in keys:
            slopes[k] = _slope([p for p, _ in usable], [r["rel_err"][k] for _, r in usable])
    return rows, slopes


ENV_KEYS = ("carbody_acceleration_max", "unloading_ratio_max", "contact_force_max", "bridge_acceleration_max")


def env_study(args, model) -> dict:
    """The RL environment's setting (lead decision 18:05): a fixed dt with the input anti-aliased to
    λ ≥ λc = v · steps_per_wavelength · dt, against the full band fully resolved (dt_ref = λmin/(20 v)).
    Also the band cut at λc run at dt_ref, which separates the truncation error from the dt error."""
    n_spw = args.env_steps_per_wavelength or model.solver.steps_per_wavelength
    full = (args.env_band[0], args.env_band[1])
    out = {"band_m": list(full), "steps_per_wavelength": n_spw, "seeds": list(args.env_seeds), "cases": []}
    for seed in args.env_seeds:
        for v in args.speeds:
            vms = v / 3.6
            cuts = {dt: max(full[0], vms * n_spw * dt) for dt in args.env_dts}
            bands = [full, *sorted({(c, full[1]) for c in cuts.values()})]
            profs = shared_profiles(bands, RunOptions(seed=seed, model=model, spectrum=args.spectrum), [v])
            dt_ref = full[0] / (20.0 * vms)

            def summ(band, dt, profs=profs, v=v):
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", UserWarning)
                    t0 = time.perf_counter()
                    s = tbi_env.simulate(speed_kmh=v, irregularity=profs[band], model=model, dt=dt).summary()
                    return {**{k: float(s[k]) for k in ENV_KEYS}, "wall_s": time.perf_counter() - t0}

            ref = summ(full, dt_ref)
            rows = []
            for dt in args.env_dts:
                cut = (cuts[dt], full[1])
                aa = summ(cut, dt)
                trunc = summ(cut, dt_ref)
                rows.append(
                    {
                        "dt": dt,
                        "lambda_c_m": cuts[dt],
                        "anti_aliased": aa,
                        "truncated_at_dt_ref": trunc,
                        "rel_err_anti_aliased": {k: (aa[k] - ref[k]) / ref[k] for k in ENV_KEYS},
                        "rel_err_truncation_only": {k: (trunc[k] - ref[k]) / ref[k] for k in ENV_KEYS},
                    }
                )
                print(
                    f"env seed {seed} {v:g} km/h dt {dt:g} lc {cuts[dt]:.3f}: "
                    f"{rows[-1]['rel_err_anti_aliased']}",
                    file=sys.stderr,
                )
            out["cases"].append(
                {"seed": seed, "speed_kmh": v, "dt_ref_s": dt_ref, "reference": ref, "rows": rows}
            )
    return out


def plot(report: dict, path: str) -> None:
    """Relative error vs dt (one panel per output, one line per band and speed) from a study's JSON."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(KEYS), figsize=(13, 3.4), constrained_layout=True)
    for ax, key in zip(axes, KEYS, strict=True):
        for c in report["cases"]:
            rows = [r for r in c["dt_study"] if "rel_err" in r][:-1]
            ax.loglog(
                [r["dt"] for r in rows],
                [max(r["rel_err"][key], 1e-6) for r in rows],
                "o-",
                ms=3,
                label=f"{c['band_m'][0]:g}–{c['band_m'][1]:g} m, {c['speed_kmh']:g} km/h",
            )
        ax.axhline(0.05, color="k", lw=0.6, ls="--")
        ax.set_title(key.replace("_max", "").replace("_", " "), fontsize=9)
        ax.set_xlabel("dt [s]")
        ax.grid(alpha=0.3, which="both")
    axes[0].set_ylabel("relative error vs dt = 2.5e-5 s")
    axes[0].legend(fontsize=7)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--speeds", type=float, nargs="+", default=[300.0], help="km/h (default 300)")
    ap.add_argument(
        "--bands",
        type=float,
        nargs="+",
        default=[0.1, 30.0, 1.0, 30.0],
        help="pairs LMIN LMAX [m] (default 0.1 30 1 30)",
    )
    ap.add_argument(
        "--dts", type=float, nargs="+", default=list(DEFAULT_DTS), help="time steps [s]; last = reference"
    )
    ap.add_argument(
        "--elements",
        type=float,
        nargs="+",
        default=list(DEFAULT_H),
        help="element lengths [m]; last = reference",
    )
    ap.add_argument("--element-dt", type=float, default=1e-4, help="dt of the element-length study [s]")
    ap.add_argument("--model", default="paper")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument(
        "--tol", type=float, default=0.05, help="relative tolerance for the supported dt (default 5 %%)"
    )
    ap.add_argument(
        "--quick", action="store_true", help="1 band (1-30 m), dts 1e-3 5e-4 2.5e-4 1e-4, no mesh study"
    )
    ap.add_argument("--no-elements", action="store_true", help="skip the element-length study")
    ap.add_argument("--window-margin", type=float, default=None, help="override solver.window_margin [m]")
    ap.add_argument(
        "--env", action="store_true", help="the RL env study (anti-aliased input at fixed dt) instead"
    )
    ap.add_argument("--env-dts", type=float, nargs="+", default=[1e-3, 5e-4, 2.5e-4])
    ap.add_argument("--env-band", type=float, nargs=2, default=[0.1, 150.0])
    ap.add_argument("--env-seeds", type=int, nargs="+", default=[1])
    ap.add_argument("--spectrum", default="german-low")
    ap.add_argument(
        "--env-steps-per-wavelength",
        type=float,
        default=None,
        help="n of the anti-aliasing cut λc = v·n·dt (default: the model's solver.steps_per_wavelength)",
    )
    ap.add_argument(
        "--plot-from", default=None, help="only plot an earlier dt study's JSON (with --plot-out)"
    )
    ap.add_argument("--plot-out", default="convergence.png")
    args = ap.parse_args(argv)
    if args.plot_from:
        with open(args.plot_from) as fh:
            plot(json.load(fh), args.plot_out)
        return 0
    if args.env:
        model = tbi_env.load_model(args.model)
        model = dataclasses.replace(model, solver=dataclasses.replace(model.solver, dt_min=1e-6))
        json.dump(env_study(args, model), sys.stdout, indent=1)
        print()
        return 0
    if len(args.bands) % 2:
        ap.error("--bands takes pairs LMIN LMAX")
    bands = [(args.bands[i], args.bands[i + 1]) for i in range(0, len(args.bands), 2)]
    dts = sorted(args.dts, reverse=True)
    hs = sorted(args.elements, reverse=True)
    if args.quick:
        bands, dts, args.no_elements = [(1.0, 30.0)], [1e-3, 5e-4, 2.5e-4, 1e-4], True
    model = tbi_env.load_model(args.model)
    sol = dataclasses.replace(model.solver, dt_min=min(min(dts), model.solver.dt_min))
    if args.window_margin is not None:
        sol = dataclasses.replace(sol, window_margin=args.window_margin)
    model = dataclasses.replace(model, solver=sol)
    opts = RunOptions(seed=args.seed, model=model)
    report = {"model": args.model, "seed": args.seed, "spectrum": opts.spectrum, "tol": args.tol, "cases": []}
    for band in bands:
        prof = shared_profiles([band], opts, args.speeds)[band]
        for v in args.speeds:
            vals = [_run(v, prof, model, dt) for dt in dts]
            for dt, val in zip(dts, vals, strict=True):
                print(f"band {band} {v:g} km/h dt {dt:g}: {val}", file=sys.stderr)
            rows, slopes = _study(vals, "dt", dts)
            ok = [
                r["dt"]
                for r in rows[:-1]
                if "rel_err" in r and max(r["rel_err"][k] for k in KEYS) <= args.tol
            ]
            # the largest dt from which every finer dt also meets the tolerance
            supported = None
            for r in rows[:-1]:
                if all(rr["dt"] in ok for rr in rows[:-1] if rr["dt"] <= r["dt"]):
                    supported = r["dt"]
                    break
            case = {
                "band_m": list(band),
                "speed_kmh": v,
                "wheel_travel_per_step_m": [v / 3.6 * dt for dt in dts],
                "steps_per_shortest_wavelength": [band[0] / (v / 3.6 * dt) for dt in dts],
                "dt_study": rows,
                "dt_slopes": slopes,
                "largest_dt_within_tol_s": supported,
            }
            if supported is not None:
                case["steps_per_shortest_wavelength_at_supported_dt"] = band[0] / (v / 3.6 * supported)
            if not args.no_elements:
                hvals = []
                for h in hs:
                    mh = dataclasses.replace(
                        model, solver=dataclasses.replace(model.solver, element_length=h)
                    )
                    val = _run(v, prof, mh, args.element_dt)
                    print(f"band {band} {v:g} km/h h {h:g}: {val}", file=sys.stderr)
                    hvals.append(val)
                hrows, hslopes = _study(hvals, "element_length_m", hs)
                case.update(element_dt_s=args.element_dt, element_study=hrows, element_slopes=hslopes)
            report["cases"].append(case)
    json.dump(
        report,
        sys.stdout,
        indent=1,
        default=lambda o: None if isinstance(o, float) and not math.isfinite(o) else o,
    )
    print()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
