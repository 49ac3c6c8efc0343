"""A compiled numba kernel as a first-class function value: passed to another kernel as an argument.

numba compiles a kernel's callees into it: each callee's code is linked into
the caller and optimized again there, at every level of calls. For the batch's
compiled step (:mod:`afcontrol.simulation.fused`) that meant compiling the
lanes ABA and RNEA and every registered law a second time inside the step
(about 100 s of CPU from an empty cache). A :class:`FunctionValue` passed as an
argument is typed by numba as a ``FunctionType`` of its signature: the caller
holds only an indirect call through the address it receives at each call, so
the callee is compiled once, on its own (and cached on its own, ``cache=True``),
and the caller is compiled without it. Only the callees a run passes are
compiled: a batch of one law compiles that law alone.

The cost is one indirect call per use (no inlining across it): negligible for
kernels that loop over a tile of members.

Uses numba's wrapper-address protocol (``numba.core.types.WrapperAddressProtocol``,
tested in ``tests/test_function_value.py`` on the pinned numba range): the address
is that of the C wrapper numba builds for every compiled signature.
"""

from __future__ import annotations

import warnings

import numba
from numba.core.errors import NumbaExperimentalFeatureWarning
from numba.core.types import WrapperAddressProtocol

# numba warns at each compile of a kernel that takes a function value ("experimental" since numba 0.49; the
# pinned range is tested): the warning says nothing to a user of afcontrol
warnings.filterwarnings("ignore", message=".*First-class function type feature is experimental",
                        category=NumbaExperimentalFeatureWarning)


class FunctionValue(WrapperAddressProtocol):
    """``dispatcher`` compiled for the types of ``args`` (example arguments), as a first-class function value.

    Args:
        dispatcher: A numba ``njit`` function.
        *args: Arguments of the types the caller will pass (their values are not used).

    Raises:
        TypeError: ``dispatcher`` is not a numba-compiled function.
    """

    def __init__(self, dispatcher, *args):
        if not isinstance(dispatcher, numba.core.dispatcher.Dispatcher):
            raise TypeError(f"a function value needs a numba-compiled function, got {type(dispatcher).__name__}")
        argtypes = tuple(numba.typeof(a) for a in args)
        dispatcher.compile(argtypes)
        cres = dispatcher.overloads[argtypes]
        self.dispatcher = dispatcher
        self._signature = cres.signature
        self._address = cres.library.get_pointer_to_function(cres.fndesc.llvm_cfunc_wrapper_name)

    def __wrapper_address__(self) -> int:
        return self._address

    def signature(self):
        return self._signature

    def __repr__(self) -> str:
        return f"FunctionValue({self.dispatcher.py_func.__qualname__}, {self._signature})"
