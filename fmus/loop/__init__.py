"""The compiled closed loop: plant FMU + controller core stepped by one C call per run."""

from fmus.loop.build import library_path

__all__ = ["library_path"]
