"""swdelay's base layer: what ``fmus``, ``controllers`` and ``orchestrator`` all share.

It imports nothing from the other three packages, so each of them may import it:

- :mod:`swdelay.errors`: the exception types every layer raises;
- :mod:`swdelay.validation`: the :class:`~swdelay.validation.Problems` collector and
  :func:`~swdelay.validation.check_modes`;
- :mod:`swdelay.linalg`: the zero-order-hold exponential used by plant, controllers and
  results;
- :mod:`swdelay.constants`: the option names and limits that several layers check.

The user-facing API lives in ``orchestrator`` (runs), ``controllers`` (control laws) and
``fmus`` (the plant FMU).
"""

from __future__ import annotations

from importlib import metadata as _metadata

try:
    __version__ = _metadata.version("swdelay")
except _metadata.PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0+unknown"

__all__ = ["__version__"]
