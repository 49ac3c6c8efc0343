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
import numba.experimental.function_type  # registers numba.typeof of a WrapperAddressProtocol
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
        restype: None: compile now (the signature is numba's). A numba type: the value is *declared* with
            signature ``restype(*types of args)`` and compiled (or loaded from numba's cache) only when its
            address is first needed, at the first call of a kernel that takes it; a caller can so be
            compiled before its callee (:mod:`afcontrol.simulation.precompile` compiles the callees on another
            core meanwhile).

    Raises:
        TypeError: ``dispatcher`` is not a numba-compiled function, or a declared signature is not the one
            numba compiles.
    """

    def __init__(self, dispatcher, *args, restype=None):
        if not isinstance(dispatcher, numba.core.dispatcher.Dispatcher):
            raise TypeError(f"a function value needs a numba-compiled function, got {type(dispatcher).__name__}")
        self.dispatcher = dispatcher
        self._argtypes = tuple(numba.typeof(a) for a in args)
        self._address = None
        self._signature = None if restype is None else restype(*self._argtypes)
        if restype is None:
            self._compile()

    def _compile(self) -> None:
        self.dispatcher.compile(self._argtypes)
        cres = self.dispatcher.overloads[self._argtypes]
        if self._signature is not None and cres.signature != self._signature:
            raise TypeError(f"{self.dispatcher.py_func.__qualname__} was declared {self._signature} "
                            f"but compiles to {cres.signature}")
        self._signature = cres.signature
        self._address = cres.library.get_pointer_to_function(cres.fndesc.llvm_cfunc_wrapper_name)

    def __wrapper_address__(self) -> int:
        if self._address is None:
            self._compile()
        return self._address

    def signature(self):
        return self._signature

    def __repr__(self) -> str:
        return f"FunctionValue({self.dispatcher.py_func.__qualname__}, {self._signature})"
