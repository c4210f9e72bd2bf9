"""Fig. 13 of the paper: contact force at 325 km/h for the WI 0.1–30 m, with loss of contact (the force
is never tensile, the wheel flies and lands) and with the linear contact spring that allows tension.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from tbi_env.paper._common import Band, RunOptions, band_label, markdown_table, new_figure, save_figure, simulate_case, write_text
from tbi_env.paper._histories import history, wheelset_on_bridge


def run(out_dir: Path, opts: RunOptions, *, speed_kmh: float = 325.0, band: Band = (0.1, 30.0), wheelset: int | None = None) -> dict[str, Path]:
    """Run both passages and write ``fig13_contact_force.png`` and ``jump.md``.

    The plotted wheelset is the one with the lowest contact force of the linear-contact run (the one
    closest to jumping) unless ``wheelset`` (0-based) is given.
    """
    out_dir = Path(out_dir)
    runs = {}
    for loss in (True, False):
        res = simulate_case(speed_kmh, band, replace(opts, contact_loss=loss))
        runs[loss] = (res, history(res, "time"), history(res, "contact_force"), res.summary())
    t_lin, f_lin = runs[False][1], runs[False][2]  # (n_steps,), (n_steps, n_wheelsets) [N]
    on = wheelset_on_bridge(runs[False][0])  # (n_steps, n_wheelsets) bool
    masked = np.where(on, f_lin, np.inf)
    ws = int(np.argmin(masked.min(axis=0))) if wheelset is None else int(wheelset)

    fig, axes = new_figure(width=7.5, height=3.8)
    ax = axes[0][0]
    ax.plot(t_lin, f_lin[:, ws] * 1e-3, lw=0.8, color="C3", label="linear contact (tension allowed)")
    t_nl, f_nl = runs[True][1], runs[True][2]
    ax.plot(t_nl, f_nl[:, ws] * 1e-3, lw=0.9, color="C0", label="with loss of contact (present model)")
    ax.axhline(0.0, color="k", lw=0.6)
    ax.set_xlabel("time [s]")
    ax.set_ylabel(f"contact force, wheelset {ws + 1} [kN]")
    ax.set_title(f"Fig. 13 — contact force at {speed_kmh:g} km/h, {band_label(band)}", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    p = save_figure(fig, out_dir / "fig13_contact_force.png")

    rows = []
    for loss, label in ((True, "with loss of contact"), (False, "linear (tension allowed)")):
        s = runs[loss][3]
        rows.append([label, f"{s['contact_force_max'] / 1e3:.1f}", f"{s['contact_force_min'] / 1e3:.1f}",
                     f"{s['unloading_ratio_max']:.3f}", str(bool(s["contact_lost"]))])
    md = f"## Fig. 13 — contact force at {speed_kmh:g} km/h, {band_label(band)} (seed {opts.seed})\n\n" + markdown_table(
        ["contact model", "max [kN]", "min [kN]", "max unloading ratio", "contact lost"], rows
    )
    return {"markdown": write_text(out_dir / "jump.md", md), "figure": p}
