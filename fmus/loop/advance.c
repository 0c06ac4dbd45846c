/* swd_loop_advance of loop.c as a CPython function: the Python loop's one call per step.
 *
 * orchestrator.cosim.CoSimulation._steps calls advance(handle, k) between two controller
 * calls: the finiteness check of row k, fmi2SetReal of u_k, fmi2DoStep(t_k, h), the
 * wall-clock check and fmi2GetReal of row k + 1 (loop.c has the details).  Called through
 * cffi, the same C function costs about 2,600 instructions per call in the interpreter
 * and its argument conversions; as a METH_FASTCALL function of an extension module,
 * about 300 (benchmarks/README.md).  Everything else is loop.c, compiled into this module
 * as it is (orchestrator.fmi_glue.loop_advance falls back to the cffi call where this
 * module cannot be built, e.g. without Python's headers).
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include "loop.c"

/* advance(handle, k) -> status: handle is the address of a swd_advance (an
 * fmus.loop.abi.AdvanceState the caller keeps alive), k the grid index; the status is
 * that of swd_loop_advance (0: the step went through).  Only the types, a null handle
 * and a negative k are checked: like the cffi call it replaces, it trusts the caller
 * (orchestrator.fmi_glue.loop_advance) with the address and with k < rows. */
static PyObject *advance(PyObject *module, PyObject *const *args, Py_ssize_t nargs)
{
    const swd_advance *state;
    long long k;
    int status;

    (void)module;
    if (nargs != 2) {
        PyErr_Format(PyExc_TypeError, "advance(handle, k) takes 2 arguments (%zd given)",
                     nargs);
        return NULL;
    }
    state = (const swd_advance *)PyLong_AsVoidPtr(args[0]);
    if (state == NULL) {
        if (!PyErr_Occurred())
            PyErr_SetString(PyExc_ValueError, "advance: the handle is a null address");
        return NULL;
    }
    k = PyLong_AsLongLong(args[1]);
    if (k == -1 && PyErr_Occurred()) return NULL;
    if (k < 0) {
        PyErr_Format(PyExc_ValueError, "advance: grid index %lld is negative", k);
        return NULL;
    }
    /* the FMI calls run without the GIL, as through cffi: other Python threads (a Dask
     * worker's) go on meanwhile; the FMU's logger callback takes the GIL itself */
    Py_BEGIN_ALLOW_THREADS
    status = swd_loop_advance(state, (int64_t)k);
    Py_END_ALLOW_THREADS
    return PyLong_FromLong(status);
}

static PyMethodDef methods[] = {
    {"advance", (PyCFunction)(void (*)(void))advance, METH_FASTCALL,
     "advance(handle, k) -> status: swd_loop_advance of fmus/loop/loop.c."},
    {NULL, NULL, 0, NULL}
};

static struct PyModuleDef module_def = {
    PyModuleDef_HEAD_INIT, "swdelay_advance",
    "The Python loop's per-step FMI traffic (fmus/loop/loop.c) as one CPython call.", -1,
    methods, NULL, NULL, NULL, NULL
};

PyMODINIT_FUNC PyInit_swdelay_advance(void)
{
    return PyModule_Create(&module_def);
}
