"""The switching-signal source FMU: a table of instants and modes, Int32 output sigma."""

from fmus.signal.build import signal_fmu, signal_variables

__all__ = ["signal_fmu", "signal_variables"]
