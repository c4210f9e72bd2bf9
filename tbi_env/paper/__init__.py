"""Reproduction of the numerical example of the paper (Int. J. Engineering 28(4), 2015, §4).

One function per result, each writing a PNG and a markdown table into an output folder:

- :func:`tbi_env.paper.table1.run` — Table 1 (250 and 300 km/h; WIs 0.1–150, 0.1–30, 30–60, 60–90,
  90–150 m and Smooth), printed beside the paper's values.
- :func:`tbi_env.paper.sweep.run` — Figs. 9–12 (maximum bridge, rail, car-body acceleration and contact
  force over 200–400 km/h for WIs 0.1–30, 0.1–1, 1–5, 5–12, 12–20, 20–30 m and Smooth).
- :func:`tbi_env.paper.resonance.run` — Figs. 7–8 (mid-span displacement and rail-minus-bridge
  displacement near the resonance speed).
- :func:`tbi_env.paper.jump.run` — Fig. 13 (contact force at 325 km/h with and without loss of contact).

The command line is ``tbi paper table1|sweep|resonance|jump`` (:mod:`tbi_env.commands.paper`).
"""

from __future__ import annotations

__all__ = ["jump", "resonance", "sweep", "table1"]
