"""Fig. 13 of the paper: contact force at 325 km/h for the WI 0.1–30 m, with loss of contact (the force
is never tensile, the wheel flies and lands) and with the linear contact spring that allows tension.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from tbi_env.paper._common import (
    Band,
    RunOptions,
    band_label,
    case_kwargs,
    markdown_table,
    new_figure,
    save_figure,
    shared_profiles,
    simulate_cases,
    write_text,
)
from tbi_env.paper._histories import history, wheelset_on_bridge


def run(
    out_dir: Path,
    opts: RunOptions,
    *,
    speed_kmh: float = 325.0,
    band: Band = (0.1, 30.0),
    wheelset: int | None = None,
) -> dict[str, Path]:
    """Run both passages and write ``fig13_contact_force.png`` and ``jump.md``.

    The plotted wheelset is the one with the lowest contact force of the linear-contact run (the one
    closest to jumping) unless ``wheelset`` (0-based) is given.
    """
    out_dir = Path(out_dir)
    profile = shared_profiles([band], opts, [speed_kmh])[band]
    runs = {}
    losses = (True, False)  # both passages in one batch (independent; the same as one after the other)
    results = simulate_cases(
        [case_kwargs(speed_kmh, band, replace(opts, contact_loss=x), profile) for x in losses]
    )
    for loss, res in zip(losses, results, strict=True):
        runs[loss] = (res, history(res, "time"), history(res, "contact_force"), res.summary())
    t_lin, f_lin = runs[False][1], runs[False][2]  # (n_steps,), (n_steps, n_wheelsets) [N]
    on = wheelset_on_bridge(runs[False][0])  # (n_steps, n_wheelsets) bool
    masked = np.where(on, f_lin, np.inf)
    ws = int(np.argmin(masked.min(axis=0))) if wheelset is None else int(wheelset)

    t_nl, f_nl = runs[True][1], runs[True][2]
    on_w = on[:, ws]
    i_min = int(np.argmin(np.where(on_w, f_lin[:, ws], np.inf)))  # deepest unloading of the linear run
    half = 0.04  # [s] half-width of the zoom
    fig, axes = new_figure(2, 1, width=7.5, height=6.0)
    for ax, sel in ((axes[0][0], on_w), (axes[1][0], np.abs(t_lin - t_lin[i_min]) <= half)):
        ax.plot(
            t_lin[sel], f_lin[sel, ws] * 1e-3, lw=0.8, color="C3", label="linear contact (tension allowed)"
        )
        ax.plot(
            t_nl[sel], f_nl[sel, ws] * 1e-3, lw=0.9, color="C0", label="with loss of contact (present model)"
        )
        ax.axhline(0.0, color="k", lw=0.6)
        ax.set_ylabel(f"contact force, wheelset {ws + 1} [kN]")
        ax.grid(alpha=0.3)
    axes[0][0].set_title(
        f"Fig. 13 — contact force at {speed_kmh:g} km/h, {band_label(band)}, {opts.spectrum} "
        f"(seed {opts.seed}); wheelset on the bridge",
        fontsize=9,
    )
    axes[1][0].set_title(f"zoom on the lowest force (t = {t_lin[i_min]:.3f} s)", fontsize=9)
    axes[1][0].set_xlabel("time [s]")
    axes[0][0].legend(fontsize=7, loc="upper right")
    p = save_figure(fig, out_dir / "fig13_contact_force.png")

    rows = []
    for loss, label in ((True, "with loss of contact"), (False, "linear (tension allowed)")):
        s = runs[loss][3]
        rows.append(
            [
                label,
                f"{s['contact_force_max'] / 1e3:.1f}",
                f"{s['contact_force_min'] / 1e3:.1f}",
                f"{s['unloading_ratio_max']:.3f}",
                str(bool(s["contact_lost"])),
            ]
        )
    md = (
        f"## Fig. 13 — contact force at {speed_kmh:g} km/h, {band_label(band)}, {opts.spectrum} "
        f"(seed {opts.seed})\n\n"
        + markdown_table(
            ["contact model", "max [kN]", "min [kN]", "max unloading ratio", "contact lost"], rows
        )
    )
    if runs[False][3]["contact_force_min"] > 0.0:
        md += (
            "\nThe linear contact never goes into tension in this case, so both models coincide; a rougher "
            "track (e.g. `--spectrum german-high`) shows the wheel jump.\n"
        )
    else:
        flying = (f_nl[:, ws] <= 0.0) & on_w
        md += (
            f"\nWheelset {ws + 1}: {int(flying.sum())} steps without contact on the bridge "
            f"({flying.sum() * (t_nl[1] - t_nl[0]) * 1e3:.1f} ms in all); the linear spring instead pulls "
            "the "
            f"wheel with up to {-runs[False][3]['contact_force_min'] / 1e3:.1f} kN of tension.\n"
        )
    return {"markdown": write_text(out_dir / "jump.md", md), "figure": p}
