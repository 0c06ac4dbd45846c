"""The predictor controllers in C: the core shared by the controller FMU and compiled loops.

``predictor.h`` is the C API; :func:`library_path` compiles it (cached by content) and
:class:`CompiledController` drives it through ctypes with the controller protocol of
:mod:`controllers.base`. See ``readme.md`` here for the numerics and the API.
"""

from fmus.controller.build import library_path
from fmus.controller.compiled import KINDS, CompiledController, zoh

__all__ = ["KINDS", "CompiledController", "library_path", "zoh"]
