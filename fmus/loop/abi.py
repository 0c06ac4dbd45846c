"""The structs of ``fmus/loop/loop.c`` as ctypes Structures (same field order).

:class:`Loop` (``swd_loop``) names the plant FMU's FMI functions, its port groups and the
controller core's functions; the compiled engine (:mod:`orchestrator.engine`) passes it
to ``swd_loop_run``. :class:`AdvanceState` (``swd_advance``) adds the Python loop's
recording and clock for ``swd_loop_advance`` (:func:`orchestrator.fmi_glue.loop_advance`).
"""

from __future__ import annotations

import ctypes

_vp, _i64, _double = ctypes.c_void_p, ctypes.c_int64, ctypes.c_double


class Loop(ctypes.Structure):
    """``swd_loop`` of loop.c."""

    _fields_ = [("component", _vp), ("get_real", _vp), ("set_real", _vp), ("set_int", _vp),
                ("do_step", _vp), ("out_vr", _vp), ("n_x", _i64), ("n_ud", _i64),
                ("u_vr", _vp), ("m", _i64), ("sigma_vr", ctypes.c_uint),
                ("has_sigma", ctypes.c_int32), ("sigma_is_real", ctypes.c_int32),
                ("ctrl", _vp), ("ctrl_step", _vp), ("ctrl_tau", _vp),
                ("ctrl_prediction", _vp)]


class AdvanceState(ctypes.Structure):
    """``swd_advance`` of loop.c: a :class:`Loop`'s address, the recording (one row of
    ``width`` doubles per grid point, u from column ``u_col``), t0, h and the deadline."""

    _fields_ = [("loop", _vp), ("block", _vp), ("width", _i64), ("u_col", _i64),
                ("t0", _double), ("h", _double), ("deadline", _double)]
