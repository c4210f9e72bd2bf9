"""Table 1 of the paper: maximum responses at 250 and 300 km/h for the wavelength intervals
0.1–150, 0.1–30, 30–60, 60–90, 90–150 m and the smooth rail, beside the paper's values.

All intervals of one seed share one random phase series (the sub-interval principle). The paper shows
one sample; with ``n_seeds > 1`` the table gives the mean over seeds and the min–max range, which shows
how much of a difference to the paper is sample scatter.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np

from tbi_env.paper._common import (
    PAPER_TABLE1,
    TABLE1_BANDS,
    TABLE1_COLUMNS,
    TABLE1_SPEEDS_KMH,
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


def compute(
    opts: RunOptions,
    *,
    speeds: Sequence[float] = TABLE1_SPEEDS_KMH,
    bands: Sequence[Band] = TABLE1_BANDS,
    n_seeds: int = 1,
) -> dict[tuple[float, Band], list[dict]]:
    """Summaries ``{(speed_kmh, band): [summary per seed]}`` for seeds opts.seed … opts.seed + n_seeds − 1."""
    if n_seeds < 1:
        raise ValueError(f"n_seeds must be >= 1, got {n_seeds}")
    seeds = range(opts.seed, opts.seed + n_seeds)
    profiles = {s: shared_profiles(bands, replace(opts, seed=s), speeds) for s in seeds}
    cases = [(s, v, b) for s in seeds for b in bands for v in speeds]
    # independent passages (one model and time step): through simulate_batch, same summaries
    summaries = simulate_cases(
        [case_kwargs(v, b, replace(opts, seed=s), profiles[s][b]) for s, v, b in cases],
        summaries=True,
        desc="table1",
        show_progress=opts.show_progress,
    )
    out: dict[tuple[float, Band], list[dict]] = {}
    for (_, v, b), summary in zip(cases, summaries, strict=True):
        out.setdefault((v, b), []).append(summary)
    return out


def _cell(key: str, factor: float, summaries: list[dict]) -> tuple[float, float, float]:
    vals = np.array([s[key] * factor for s in summaries], dtype=float)
    return float(vals.mean()), float(vals.min()), float(vals.max())


def _num(x: float, key: str) -> str:
    if key == "contact_force_max":
        return f"{x:,.0f}"
    if key == "bridge_displacement_max":
        return f"{x:.2f}"
    return f"{x:.3f}"


def to_markdown(
    results: dict[tuple[float, Band], list[dict]], speeds: Sequence[float], bands: Sequence[Band]
) -> str:
    """Markdown: one table per quantity, rows = WI, columns = ours / paper per speed."""
    n_seeds = len(next(iter(results.values())))
    parts = []
    for key, factor, label in TABLE1_COLUMNS:
        headers = ["WI"]
        for v in speeds:
            headers += [f"{v:g} km/h ours", f"{v:g} km/h paper", "ratio"]
            if n_seeds > 1:
                headers.insert(-2, f"{v:g} km/h range")
        rows = []
        col = [c[0] for c in TABLE1_COLUMNS].index(key)
        for b in bands:
            row = [band_label(b)]
            for v in speeds:
                mean, lo, hi = _cell(key, factor, results[(v, b)])
                paper = PAPER_TABLE1.get(b, {}).get(v)
                pv = paper[col] if paper else float("nan")
                row.append(_num(mean, key))
                if n_seeds > 1:
                    row.append(f"{_num(lo, key)}–{_num(hi, key)}")
                row.append(_num(pv, key) if paper else "—")
                row.append(f"{mean / pv:.2f}" if paper else "—")
            rows.append(row)
        parts.append(f"### {label}\n\n" + markdown_table(headers, rows))
    head = "## Table 1 — maximum dynamic responses (ours beside the paper)\n\n"
    if n_seeds > 1:
        head += f"Ours: mean over {n_seeds} irregularity seeds (range = min–max over seeds).\n\n"
    return head + "\n".join(parts)


def plot(
    results: dict[tuple[float, Band], list[dict]], speeds: Sequence[float], bands: Sequence[Band], path: Path
) -> Path:
    """Grouped bars: ours (filled) and paper (hatched outline) per WI, one panel per quantity and speed."""
    fig, axes = new_figure(
        len(TABLE1_COLUMNS), len(speeds), width=4.2 * len(speeds), height=2.3 * len(TABLE1_COLUMNS)
    )
    x = np.arange(len(bands))
    for j, v in enumerate(speeds):
        for i, (key, factor, label) in enumerate(TABLE1_COLUMNS):
            ax = axes[i][j]
            ours = [_cell(key, factor, results[(v, b)]) for b in bands]
            mean = np.array([o[0] for o in ours])
            err = np.clip(np.array([[o[0] - o[1] for o in ours], [o[2] - o[0] for o in ours]]), 0.0, None)
            paper = np.array(
                [
                    PAPER_TABLE1[b][v][i] if b in PAPER_TABLE1 and v in PAPER_TABLE1[b] else np.nan
                    for b in bands
                ]
            )
            ax.bar(x - 0.2, mean, 0.4, yerr=err if err.any() else None, color="C0", label="tbi-env")
            ax.bar(x + 0.2, paper, 0.4, color="none", edgecolor="C3", hatch="//", label="paper")
            ax.set_xticks(x, [band_label(b).replace(" m", "") for b in bands], fontsize=7)
            ax.set_title(f"{label} — {v:g} km/h", fontsize=8)
            ax.tick_params(labelsize=7)
            ax.grid(axis="y", alpha=0.3)
            if key == "contact_force_max":
                ax.set_ylim(0.0, None)
            if i == 2 and j == len(speeds) - 1:  # the car body panel has room at the upper right
                ax.legend(fontsize=7, loc="upper right")
    axes[-1][0].set_xlabel("wavelength interval [m]", fontsize=8)
    return save_figure(fig, path)


def run(
    out_dir: Path,
    opts: RunOptions,
    *,
    speeds: Sequence[float] = TABLE1_SPEEDS_KMH,
    bands: Sequence[Band] = TABLE1_BANDS,
    n_seeds: int = 1,
) -> dict[str, Path]:
    """Compute Table 1 and write ``table1.md`` and ``table1.png`` into ``out_dir``."""
    out_dir = Path(out_dir)
    results = compute(opts, speeds=speeds, bands=bands, n_seeds=n_seeds)
    md = to_markdown(results, speeds, bands)
    md += (
        f"\nModel: {opts.model or 'paper'}; dt = {opts.dt if opts.dt is not None else 'default'}; "
        f"spectrum {opts.spectrum}; first seed {opts.seed}; "
        f"contact loss {'on' if opts.contact_loss else 'off'}.\n"
    )
    return {
        "markdown": write_text(out_dir / "table1.md", md),
        "figure": plot(results, speeds, bands, out_dir / "table1.png"),
    }
