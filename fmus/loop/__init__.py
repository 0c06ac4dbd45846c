"""The compiled closed loop: plant FMU + controller core stepped by one C call per run,
and the Python loop's one call per step (``loop.c``, its structs in :mod:`fmus.loop.abi`)."""

from fmus.loop.abi import AdvanceState, Loop
from fmus.loop.build import extension_module, library_path

__all__ = ["AdvanceState", "Loop", "extension_module", "library_path"]
