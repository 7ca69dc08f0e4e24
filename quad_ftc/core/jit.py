"""Optional numba compilation of the few hot numeric kernels, on first use.

The plant's RK4 step is the one place plain Python is too slow (about 40x real time at
1 kHz). ``jit`` compiles it with numba when available; ``QUAD_FTC_NO_JIT=1`` runs the same
source as plain Python (slower, same equations) for debugging.

numba itself is imported only when a kernel is first called: importing it costs about
0.2-0.3 s, which commands that never simulate (``score``, ``compare``, ``report``,
``replay``) would otherwise pay for nothing.

numba's disk cache checks only the timestamp of the file a kernel is defined in, not those
of the kernels it calls or inlines (numba issue #6845): after an edit or a ``git pull`` that
changes ``smc_step`` in attitude.py, the flight kernel in flight_kernel.py would load its
old machine code and fly the old law. So the cache lives in a folder named by a hash of
every core source (``cache_dir``): any change there compiles afresh.
"""

from contextlib import contextmanager
import functools
import hashlib
import importlib.util
import os
from pathlib import Path
import sys
import time

JIT_ENABLED = (os.environ.get('QUAD_FTC_NO_JIT') != '1'
               and importlib.util.find_spec('numba') is not None)


CORE_DIR = Path(__file__).resolve().parent


def source_hash():
    """Return the first 16 hex digits of the SHA-256 of the core's sources (path and text)."""
    digest = hashlib.sha256()
    for path in sorted(CORE_DIR.rglob('*.py')):
        digest.update(path.relative_to(CORE_DIR).as_posix().encode() + b'\0')
        digest.update(path.read_bytes() + b'\0')
    return digest.hexdigest()[:16]


def cache_dir():
    """Return the folder of numba's cache: NUMBA_CACHE_DIR if set, else one per core version.

    ``$XDG_CACHE_HOME/quad_ftc/numba/<source_hash>`` (default ``~/.cache``); numba mirrors
    each source's full path below it, so two checkouts of one version do not collide.
    """
    if os.environ.get('NUMBA_CACHE_DIR'):
        return Path(os.environ['NUMBA_CACHE_DIR'])
    base = Path(os.environ.get('XDG_CACHE_HOME') or Path.home() / '.cache')
    return base / 'quad_ftc' / 'numba' / source_hash()


def _use_cache_dir():
    """Point numba's cache at ``cache_dir()`` (before its first ``njit(cache=True)``)."""
    import numba
    if not numba.config.CACHE_DIR:
        numba.config.CACHE_DIR = str(cache_dir())


class Kernel:
    """A function compiled by numba on its first call; ``py_func`` is the plain source."""

    def __init__(self, function, inline=False):
        """Wrap ``function``; nothing is imported or compiled yet."""
        functools.update_wrapper(self, function)
        self.py_func = function
        self.inline = inline
        self._dispatcher = None

    def dispatcher(self):
        """Return the numba dispatcher, compiling (or loading from the cache) on first use."""
        if self._dispatcher is None:
            import numba
            _use_cache_dir()
            # numba compiles a call to another kernel only if that global is a numba
            # dispatcher when it types this function: the kernels this function names get
            # theirs first (each puts it in place of itself, below).
            for name in self.py_func.__code__.co_names:
                callee = self.py_func.__globals__.get(name)
                if isinstance(callee, Kernel) and callee is not self:
                    # This module's own name for it too: a callee already dispatched
                    # rebinds nothing more (an outside law's ``command``, flown tick by
                    # tick before flight_kernel.law_kernel's module named it, stayed a
                    # Kernel there, which numba cannot type).
                    self.py_func.__globals__[name] = callee.dispatcher()
            # A kernel made by a factory (``integrate.rk4_step``) names its callee in a
            # closure cell: numba reads the cell, so the cell gets the dispatcher.
            for cell in self.py_func.__closure__ or ():
                if isinstance(cell.cell_contents, Kernel):
                    cell.cell_contents = cell.cell_contents.dispatcher()
            # fastmath stays off: IEEE semantics keep runs bit-identical across processes.
            self._dispatcher = numba.njit(cache=True, fastmath=False,
                                          inline='always' if self.inline else 'never')(
                                              self.py_func)
            # Hot loops call kernels by module global (``advance`` once a tick): every
            # quad_ftc module's name for this kernel now means the dispatcher itself, so a
            # call costs what an eager @njit's does, not an extra Python frame.
            for module in list(sys.modules.values()):
                names = getattr(module, '__dict__', None)
                if names is None or not getattr(module, '__name__', '').startswith('quad_ftc'):
                    continue
                for name, value in list(names.items()):
                    if value is self:
                        names[name] = self._dispatcher
        return self._dispatcher

    def __call__(self, *args, **kwargs):
        """Call the compiled kernel."""
        return self.dispatcher()(*args, **kwargs)


def jit(function=None, *, inline=False):
    """Compile ``function`` in nopython mode on first call, cached on disk; identity if off.

    ``@jit(inline=True)``: a kernel that calls it gets its body in place of the call
    (numba's ``inline='always'``, same arithmetic). For a per-tick function the flight
    kernel calls once a tick, whose tuple results a call boundary would pass through
    memory (about 5 % of the kernel's tick for ``smc_command``).
    """
    if function is None:
        return functools.partial(jit, inline=inline)
    return Kernel(function, inline) if JIT_ENABLED else function


class _Intrinsic(Kernel):
    """A numba intrinsic built by ``build()`` on first use: a kernel that names it gets it."""

    def __init__(self, function, build):
        super().__init__(function)
        self._build = build

    def dispatcher(self):
        """Return the intrinsic, building it on first use (numba is imported only then)."""
        if self._dispatcher is None:
            self._dispatcher = self._build()
        return self._dispatcher


def _holds_array(numba_type):
    """Tell whether a numba type is an array or a tuple holding one (at any depth)."""
    from numba import types
    if isinstance(numba_type, types.Array):
        return True
    if isinstance(numba_type, types.UniTuple):
        return _holds_array(numba_type.dtype)
    if isinstance(numba_type, types.BaseTuple):
        return any(_holds_array(t) for t in numba_type.types)
    return False


def _borrow(context, builder, numba_type, value):
    """Return ``value`` with every array in it (at any depth) without its memory owner."""
    from numba import types
    from numba.core import cgutils
    if isinstance(numba_type, types.Array):
        array = context.make_array(numba_type)(context, builder, value=value)
        array.meminfo = cgutils.get_null_value(array.meminfo.type)
        array.parent = cgutils.get_null_value(array.parent.type)
        return array._getvalue()
    if isinstance(numba_type, types.BaseTuple):
        members = ([numba_type.dtype] * numba_type.count
                   if isinstance(numba_type, types.UniTuple) else numba_type.types)
        for i, member in enumerate(members):
            if _holds_array(member):
                part = _borrow(context, builder, member, builder.extract_value(value, i))
                value = builder.insert_value(value, part, i)
    return value


def _build_borrowed():
    """Build ``borrowed``'s intrinsic."""
    from numba.extending import intrinsic

    @intrinsic
    def borrowed_intrinsic(typing_context, value):
        def codegen(context, builder, signature, args):
            return _borrow(context, builder, signature.args[0], args[0])
        return value(value), codegen
    return borrowed_intrinsic


def borrowed(value):
    """Return ``value`` (an array, or a tuple or bundle holding arrays) for use within a call.

    In a kernel, its arrays come back without their memory's owner: the same data, shape
    and strides, so every read and write is the same, but passing one to a call or taking a
    view of it no longer counts references. numba counts them with an atomic instruction,
    two a call for each array it passes, 15 % of a realistic-world tick and 10 % of an
    ideal one (perf, measured). Only for arrays that outlive the kernel's call (its
    arguments' own) and never leave it (never returned, never stored): nothing keeps their
    memory alive. In plain Python (the jit off) it is ``value`` itself.
    """
    return value


if JIT_ENABLED:
    borrowed = _Intrinsic(borrowed, _build_borrowed)


def _build_high_product():
    """Build ``high_product_u64``'s intrinsic: one 128-bit multiply, as C's would be."""
    from llvmlite import ir
    from numba import types
    from numba.extending import intrinsic

    @intrinsic
    def high_product_intrinsic(typing_context, a, b):
        def codegen(context, builder, signature, args):
            wide = ir.IntType(128)
            product = builder.mul(builder.zext(args[0], wide), builder.zext(args[1], wide))
            return builder.trunc(builder.lshr(product, ir.Constant(wide, 64)), ir.IntType(64))
        return types.uint64(types.uint64, types.uint64), codegen
    return high_product_intrinsic


def high_product_u64(a, b):
    """Return the high 64 bits of the 128-bit product of the uint64s ``a`` and ``b``.

    What NumPy's PCG64 step takes from its 128-bit multiply. numba has no 128-bit integer,
    and the product split into 32-bit halves (four multiplies and the carries) took 4.7 ns a
    step where one widening multiply takes 2.4 (measured): in a kernel, this is that one
    multiply. Exact either way (integers); in plain Python, Python's integers.
    """
    return type(a)((int(a) * int(b)) >> 64)


if JIT_ENABLED:
    high_product_u64 = _Intrinsic(high_product_u64, _build_high_product)


def specialised(kernel, *examples):
    """``kernel`` for a Python call site, compiled for the types of ``examples``.

    numba's dispatcher types every argument on every call, and a namedtuple (a named
    bundle) misses its fast path: about 4 us a bundle, against 0.5 for a float or an array.
    The first call compiles (or loads) ``kernel`` for the examples' types; every call then
    goes to that specialisation directly, unboxing only: the per-tick calls of ClosedLoop
    and the nodes. An argument of another kind than its example is converted (an int where
    a float was: exactly) or refused (TypeError), except an array, which must have its
    example's dtype, dimensions and layout (C-contiguous float64 here): arrays passed this
    way are an object's own, allocated once. The examples are types, never run. Identity
    without numba.
    """
    if not JIT_ENABLED:
        return kernel
    entry = None

    def call(*args):
        nonlocal entry
        if entry is None:
            import numba
            dispatcher = kernel.dispatcher() if isinstance(kernel, Kernel) else kernel
            entry = dispatcher.compile(tuple(numba.typeof(a) for a in examples))
        return entry(*args)

    functools.update_wrapper(call, getattr(kernel, 'py_func', kernel))
    return call


def compiled_in_process():
    """Tell whether this process already runs compiled kernels (jit on, numba imported).

    Where a NumPy expression and a kernel give the same bits (tested), a process that flies
    takes the kernel, and one that does not (the bag scorer) the NumPy expression: it would
    pay numba's import and cache loads, 0.3-0.5 s, for one scorecard.
    """
    return JIT_ENABLED and 'numba' in sys.modules


def source(function):
    """Return the plain Python source of a kernel (``function`` itself when the jit is off).

    For numpy arrays: the same operations element-wise, without importing numba.
    """
    return getattr(function, 'py_func', function)


@contextmanager
def compile_timer():
    """Yield a function that returns the seconds numba spent in the block so far [s].

    What a first flight pays once and a later one not: importing numba, and compiling a
    kernel or loading it from numba's disk cache (numba holds its compiler lock for both,
    and reports the lock's hold time as the ``numba:compiler_lock`` event). A flight's
    wall time leaves it out, so the first law flown does not look slow (issue 24:
    8.8 s against 0.13 s); 0 without numba.
    """
    if not JIT_ENABLED:
        yield lambda: 0.0
        return
    start = time.perf_counter()
    from numba.core import event
    imported_s = time.perf_counter() - start
    listener = event.TimingListener()
    with event.install_listener('numba:compiler_lock', listener):
        yield lambda: imported_s + (listener.duration if listener.done else 0.0)
