"""Figs. 9–12 of the paper: maximum bridge mid-span acceleration, rail acceleration at mid-span, car body
acceleration and contact force over 200–400 km/h, for the wavelength intervals 0.1–30, 0.1–1, 1–5,
5–12, 12–20, 20–30 m (one shared phase series) and the smooth rail.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from tbi_env.paper._common import (
    SWEEP_BANDS,
    SWEEP_FIGURES,
    SWEEP_SPEEDS_KMH,
    Band,
    RunOptions,
    band_colors,
    band_label,
    markdown_table,
    new_figure,
    run_grid,
    save_figure,
    write_text,
)


def to_markdown(results: dict, speeds: Sequence[float], bands: Sequence[Band]) -> str:
    """One markdown table per figure: rows = speed, columns = WI."""
    parts = ["## Figs. 9–12 — maximum responses over speed\n"]
    for key, factor, label, num in SWEEP_FIGURES:
        rows = []
        for v in speeds:
            row = [f"{v:g}"]
            for b in bands:
                val = results[(v, b)][key] * factor
                row.append(f"{val:.1f}" if key == "contact_force_max" else f"{val:.3g}")
            rows.append(row)
        parts.append(
            f"### Fig. {num}: {label}\n\n" + markdown_table(["km/h", *[band_label(b) for b in bands]], rows)
        )
    return "\n".join(parts)


def plot(
    results: dict, speeds: Sequence[float], bands: Sequence[Band], out_dir: Path, *, log_rail: bool = True
) -> list[Path]:
    """One PNG per figure (``fig09_bridge_acceleration.png`` …) plus the 2 × 2 overview ``sweep.png``."""
    colors = band_colors(bands)
    paths = []
    overview, oax = new_figure(2, 2, width=10.0, height=7.0)
    for k, (key, factor, label, num) in enumerate(SWEEP_FIGURES):
        fig, axes = new_figure(width=6.0, height=3.8)
        for ax in (axes[0][0], oax[k // 2][k % 2]):
            for b in bands:
                y = [results[(v, b)][key] * factor for v in speeds]
                style = {"lw": 2.0} if b in ((0.1, 30.0), None) else {"lw": 1.2}
                ax.plot(speeds, y, marker="o", ms=2.5, color=colors[b], label=band_label(b), **style)
            ax.set_xlabel("train speed [km/h]")
            ax.set_ylabel(label)
            ax.set_title(f"Fig. {num}", fontsize=9)
            ax.grid(alpha=0.3)
            if key == "rail_acceleration_max" and log_rail:
                ax.set_yscale("log")
        axes[0][0].legend(fontsize=7, ncol=2)
        name = key.replace("_max", "")
        paths.append(save_figure(fig, out_dir / f"fig{num:02d}_{name}.png"))
    oax[0][0].legend(fontsize=7, ncol=2)
    paths.append(save_figure(overview, out_dir / "sweep.png"))
    return paths


def run(
    out_dir: Path,
    opts: RunOptions,
    *,
    speeds: Sequence[float] = SWEEP_SPEEDS_KMH,
    bands: Sequence[Band] = SWEEP_BANDS,
) -> dict[str, object]:
    """Run the sweep and write ``sweep.md``, ``sweep.png`` and one PNG per figure into ``out_dir``."""
    out_dir = Path(out_dir)
    results = run_grid(speeds, bands, opts, desc="sweep")
    md = to_markdown(results, speeds, bands)
    md += (
        f"\nModel: {opts.model or 'paper'}; dt = {opts.dt if opts.dt is not None else 'default'}; "
        f"spectrum {opts.spectrum}; seed {opts.seed}; contact loss {'on' if opts.contact_loss else 'off'}.\n"
    )
    return {
        "markdown": write_text(out_dir / "sweep.md", md),
        "figures": plot(results, speeds, bands, out_dir),
    }
