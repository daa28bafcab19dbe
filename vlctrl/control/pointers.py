"""Arrays and calls at raw addresses, for compiled code that crosses a C signature.

The compiled laws (`vlctrl.control.law`) are ``cfunc``s that take addresses,
and the loops call them through an address; numba has no cast from an integer
to a pointer or to a function, so these intrinsics emit LLVM's ``inttoptr``.
A `floats` view, or a `borrowed` array, holds no reference count: the memory
must outlive it (the loops' arrays outlive the loops' calls).
"""

from __future__ import annotations

from typing import Any

import numba
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

__all__ = [
    "LAW_SIGNATURE",
    "bool_pointer",
    "borrowed",
    "call_law",
    "float_pointer",
    "floats",
    "int_pointer",
    "stack_floats",
]

LAW_SIGNATURE = types.void(*[types.intp] * 11)  # `vlctrl.control.law.LAW_ARGUMENTS`


def _pointer_cast(kind: Any) -> Any:
    """An intrinsic turning an integer address into a ``kind*`` (numba has no cast for it)."""

    def cast(typingctx: Any, address: Any) -> Any:  # pragma: no cover - compiled
        pointer = types.CPointer(kind)
        sig = pointer(types.intp)

        def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
            return builder.inttoptr(args[0], context.get_value_type(pointer))

        return sig, codegen

    cast.__name__ = f"to_{kind}_pointer"
    return intrinsic(cast)


float_pointer: Any = _pointer_cast(types.float64)  # (typed Any: called in compiled code)
bool_pointer: Any = _pointer_cast(types.boolean)
int_pointer: Any = _pointer_cast(types.int64)


def _stack_floats_typing(typingctx: Any, size: Any) -> Any:  # pragma: no cover - compiled
    """Room for ``size`` (a literal int) float64 on the calling function's stack, as a pointer.

    For scratch that a compiled function needs on every call: ``np.empty`` would allocate
    from the heap, with an atomic reference count, each time (in the control callback, at
    every RK4 stage).
    """
    if not isinstance(size, types.IntegerLiteral):
        return None
    sig = types.CPointer(types.float64)(size)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        element = context.get_value_type(types.float64)
        return cgutils.alloca_once(builder, element, size=size.literal_value)

    return sig, codegen


stack_floats: Any = intrinsic(_stack_floats_typing)


def _borrowed_typing(typingctx: Any, array: Any) -> Any:  # pragma: no cover - compiled
    """The array ``array`` (any dimensions and strides) as a view without a reference count.

    numba takes and drops a reference, an atomic operation each, on every
    array a compiled function passes on or binds to a new name, and an inlined
    stage binds each of its arguments; in a loop over arms and rows those
    operations cost as much as the law. The view here is the same data,
    shape and strides with no memory-info pointer, so every reference count
    numba emits for it is on a null pointer, which LLVM removes.
    """
    if not isinstance(array, types.Array):
        return None
    sig = array(array)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        kind = context.make_array(array)
        source = kind(context, builder, value=args[0])
        view = kind(context, builder)
        for field in ("data", "shape", "strides", "itemsize", "nitems"):
            setattr(view, field, getattr(source, field))
        view.meminfo = cgutils.get_null_value(view.meminfo.type)
        view.parent = cgutils.get_null_value(view.parent.type)
        return view._getvalue()

    return sig, codegen


borrowed: Any = intrinsic(_borrowed_typing)


def _call_law_typing(typingctx: Any, address: Any, arguments: Any) -> Any:  # pragma: no cover
    """Call the law kernel at ``address`` with ``arguments``, a tuple of 11 intp (LAW_SIGNATURE)."""
    if not isinstance(arguments, types.BaseTuple) or len(arguments) != len(LAW_SIGNATURE.args):
        return None
    sig = types.void(types.intp, arguments)

    def codegen(context: Any, builder: Any, signature: Any, llargs: Any) -> Any:
        intp = context.get_value_type(types.intp)
        function = ir.FunctionType(ir.VoidType(), [intp] * len(arguments))
        pointer = builder.inttoptr(llargs[0], function.as_pointer())
        values = cgutils.unpack_tuple(builder, llargs[1], len(arguments))
        kinds: Any = arguments  # a numba tuple type: its items are the argument types
        casted = [context.cast(builder, values[i], kinds[i], types.intp) for i in range(len(kinds))]
        builder.call(pointer, casted)
        return context.get_dummy_value()

    return sig, codegen


call_law: Any = intrinsic(_call_law_typing)


@numba.njit(cache=True, inline="always")
def floats(address, size):  # pragma: no cover - compiled
    """``size`` float64 at ``address``, as an array view without a reference count."""
    return numba.carray(float_pointer(address), (size,))
