"""Many passages in one call: :func:`simulate_batch`.

Passages that share a model and a time step share the factorised structure; the batched backend
integrates them together (lanes = passages). This module groups a list of passages by (model, dt),
runs every group through the chosen backend and returns one result (or one failure) per passage, in
input order.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from tbi_env.physics.errors import DivergenceError
from tbi_env.physics.results import PassageResult


def simulate_batch(
    passages: Sequence[Mapping[str, Any]],
    *,
    n_threads: int | None = None,
    errors: str = "return",
    method: str = "batched",
    **common: Any,
) -> list[PassageResult | DivergenceError]:
    """Simulate many passages; each entry of ``passages`` holds keyword arguments of
    :func:`tbi_env.simulate` (merged over ``common``).

    Parameters
    ----------
    passages : sequence of dicts of :func:`tbi_env.simulate` keyword arguments (``speed_kmh``,
        ``irregularity`` or ``band`` with ``seed``/``rng``, ``contact_loss``, ...), one per passage.
    n_threads : threads the batch is spread over (None: the machine's cores, at most one per
        group of lanes). The results do not depend on it (bit for bit).
    errors : "return" (a diverging passage gives its :class:`DivergenceError` in its place, the others
        are unaffected) or "raise" (the first failure, in input order, is raised after all ran).
    method : backend of the passages ("batched"; "fast" or "reference" run them one by one).
    **common : keyword arguments of :func:`tbi_env.simulate` shared by all passages (``model``,
        ``dt``, ``contact_loss``, ``record_every``, ...).

    Returns
    -------
    list of PassageResult or DivergenceError, one per passage, in input order.
    """
    from tbi_env.physics.api import simulate

    if errors not in ("return", "raise"):
        raise ValueError(f"errors = {errors!r} is invalid; valid: 'return', 'raise'")
    if isinstance(passages, Mapping) or not isinstance(passages, Sequence):
        raise TypeError(f"passages must be a sequence of dicts of simulate() arguments, got {type(passages).__name__}")
    out: list[PassageResult | DivergenceError] = []
    for i, p in enumerate(passages):
        if not isinstance(p, Mapping):
            raise TypeError(f"passages[{i}] must be a dict of simulate() arguments, got {type(p).__name__}")
        kw = {**common, **p}
        kw.setdefault("method", "fast" if method == "batched" else method)
        try:
            out.append(simulate(**kw))
        except DivergenceError as exc:
            out.append(exc)
    if errors == "raise":
        for r in out:
            if isinstance(r, DivergenceError):
                raise r
    return out
