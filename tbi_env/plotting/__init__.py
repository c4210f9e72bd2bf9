"""Figures of tbi-env (matplotlib, headless).

Figures are built on :class:`matplotlib.figure.Figure` objects with the Agg canvas, so nothing here
selects or needs a GUI backend and importing it never changes ``matplotlib.pyplot``'s state.
"""
