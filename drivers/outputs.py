"""Outputs with a connection to open, and `FanOut`: one receiver driving several outputs."""

from __future__ import annotations

from abc import abstractmethod
from collections.abc import Sequence

from drivers.closing import Closing
from drivers.receiver import ActuatorOutput, Setpoint


class ManagedOutput(ActuatorOutput, Closing):
    """An output holding a connection: `open` it before the receiver starts and `close` it
    after the receiver has closed (its final stop goes through the output)."""

    @abstractmethod
    def open(self) -> None:
        """Connect; a failed open holds nothing."""


class FanOut(ManagedOutput):
    """Applies each setpoint to every output in order. One that fails never keeps the
    setpoint from the others: all are tried, then the first error is raised (so the
    receiver retries its stop on every output)."""

    def __init__(self, outputs: Sequence[ActuatorOutput]) -> None:
        self.outputs = list(outputs)

    def open(self) -> None:
        """Open every managed output; when one fails, close those opened and raise."""
        try:
            for output in self.outputs:
                if isinstance(output, ManagedOutput):
                    output.open()
        except BaseException:
            self.close()
            raise

    def apply(self, setpoint: Setpoint) -> None:
        """Apply `setpoint` to every output; raise the first failure after trying all."""
        failure: Exception | None = None
        for output in self.outputs:
            try:
                output.apply(setpoint)
            except Exception as exc:
                failure = failure or exc
        if failure is not None:
            raise failure

    def close(self) -> None:
        """Close every managed output, last first (each close is idempotent)."""
        for output in reversed(self.outputs):
            if isinstance(output, ManagedOutput):
                output.close()
