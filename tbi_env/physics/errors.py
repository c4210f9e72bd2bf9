"""Errors and warnings of the TRBI solver."""

from __future__ import annotations


class DivergenceError(RuntimeError):
    """The time integration produced a non-finite or absurdly large state.

    Attributes
    ----------
    step : int
        Time step at which the divergence was detected.
    time : float
        Time of that step [s].
    """

    def __init__(self, message: str, *, step: int = -1, time: float = float("nan")) -> None:
        super().__init__(f"{message} (step {step}, t = {time:.6g} s)")
        self.message = message
        self.step = step
        self.time = time

    def __reduce__(self):  # picklable across process pools
        return (_rebuild_divergence, (self.message, self.step, self.time))


def _rebuild_divergence(message: str, step: int, time: float) -> DivergenceError:
    return DivergenceError(message, step=step, time=time)


class UnderResolvedWarning(UserWarning):
    """The time step does not resolve the shortest irregularity wavelength at the train's speed."""
