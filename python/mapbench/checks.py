"""The one validation layer for numbers, arrays, allocations and files.

Every reader, setting and public function checks what it is given with these, so that bad
input ends in one :class:`~mapbench.errors.MapbenchError` and never in a ``ValueError``,
``OverflowError`` or ``MemoryError`` from deep inside NumPy, PyYAML or a kernel:

- :func:`real` and :func:`integer`: a number, finite, in a documented range; integers of any
  size (``10**400``) are compared exactly, never converted first.
- :func:`finite_result`: the result of arithmetic on checked numbers (a quotient, a product)
  is still finite, e.g. a range divided by a tiny resolution.
- :func:`as_array`: ``np.asarray`` whose failures (ragged lists, integers beyond int64) are
  :class:`~mapbench.errors.InvalidInputError`.
- :func:`check_allocation`: an allocation is refused, before it is made, when it exceeds what
  this process may use (:func:`memory_limit_bytes`).
- :func:`regular_file`: a file is a regular file of bounded size, by ``stat``, before it is
  opened (devices such as ``/dev/zero`` and FIFOs are refused without reading).
- :func:`short`: a bounded text for any value in an error message (never ``!r`` of an
  unbounded object: a YAML alias bomb, a 5000-digit integer); :func:`clip` for text already
  made, such as a library's exception message quoting the bytes of a file.

A failed :func:`real` or :func:`integer` raises :class:`NumberError`, which carries the
argument's ``name`` and the ``reason`` alone, so a file reader can re-raise it as a
:class:`~mapbench.errors.FileFormatError` naming the file and field::

    try:
        resolution = checks.real(doc["resolution"], "resolution", low=MIN_RESOLUTION_M)
    except checks.NumberError as e:
        raise FileFormatError(path, e.reason, field="resolution") from None
"""

from __future__ import annotations

import contextlib
import importlib
import inspect
import math
import os
import reprlib
import stat
from typing import Any

import numpy as np

from mapbench.errors import (
    FileFormatError,
    InvalidInputError,
    MapbenchError,
    ResourceLimitError,
)

__all__ = [
    "MAX_MESSAGE_CHARS",
    "NumberError",
    "as_array",
    "check_allocation",
    "clip",
    "finite_result",
    "import_class",
    "integer",
    "memory_limit_bytes",
    "real",
    "regular_file",
    "short",
]

#: Longest text :func:`short` gives for a value [characters].
MAX_MESSAGE_CHARS = 80


class NumberError(InvalidInputError):
    """A number outside what is accepted; ``str()`` is ``"{name} {reason}"``.

    Attributes
    ----------
    name : str
        The argument, setting or field checked.
    reason : str
        What is wrong, without the name (``"must be > 0, got -1"``).
    """

    def __init__(self, name: str, reason: str) -> None:
        self.name = name
        self.reason = reason
        super().__init__(f"{name} {reason}")


class _Repr(reprlib.Repr):
    """``reprlib`` with integers too large to print shown by their size, not printed (Python
    refuses to convert integers of more than 4300 digits to text)."""

    def repr_int(self, x: int, level: int) -> str:
        if x.bit_length() > 128:
            return f"<an integer of about {int(x.bit_length() * math.log10(2)) + 1} digits>"
        return super().repr_int(x, level)

    def repr_instance(self, x: Any, level: int) -> str:
        if isinstance(x, np.ndarray):
            return f"<array of shape {x.shape}, dtype {x.dtype}>"
        try:
            return super().repr_instance(x, level)
        except Exception:  # a broken __repr__ must not hide the error being reported
            return f"<{type(x).__name__}>"


_REPR = _Repr()
_REPR.maxlevel = 3
_REPR.maxlist = _REPR.maxtuple = _REPR.maxdict = _REPR.maxset = _REPR.maxfrozenset = 4
_REPR.maxstring = _REPR.maxother = MAX_MESSAGE_CHARS
_REPR.maxlong = 40


def short(value: object, limit: int = MAX_MESSAGE_CHARS) -> str:
    """A ``repr`` of ``value`` of at most ``limit`` characters, in time and memory bounded
    whatever the value: at most 4 items of a list, tuple, dict or set and 3 levels of nesting
    are shown (so a YAML alias bomb is never expanded), long strings and numbers are cut
    with ``...``.

    Examples
    --------
    >>> short([list(range(10))] * 1000, limit=100)
    '[[0, 1, 2, 3, ...], [0, 1, 2, 3, ...], [0, 1, 2, 3, ...], [0, 1, 2, 3, ...], ...]'
    >>> short(10**5000)
    '<an integer of about 5001 digits>'
    >>> short("x" * 1000, limit=12)
    "'xxxxxxxx..."
    """
    text = _REPR.repr(value)
    return text if len(text) <= limit else text[: max(limit - 3, 0)] + "..."


def clip(text: object, limit: int = 200) -> str:
    """``str(text)`` cut to at most ``limit`` characters, ending in ``...`` when cut.

    Examples
    --------
    >>> clip("File name in directory 'a' and header " + "x" * 1000, 40)
    "File name in directory 'a' and heade..."
    """
    text = str(text)
    return text if len(text) <= limit else text[: max(limit - 3, 0)] + "..."


def _is_real(value: object) -> bool:
    return not isinstance(value, (bool, np.bool_)) and isinstance(
        value, (int, float, np.integer, np.floating)
    )


def _text(x: float) -> str:
    return str(x) if isinstance(x, int) else f"{x:g}"


def _bound(value: int | float, low: float | None, high: float | None, low_open: bool) -> str | None:
    """What is wrong with ``value`` against the bounds, or None. Integers of any size compare
    exactly with floats in Python, so nothing is converted first."""
    below = low is not None and (value <= low if low_open else value < low)
    above = high is not None and value > high
    if not (below or above):
        return None
    if low is not None and high is not None:
        return f"must be in {'(' if low_open else '['}{_text(low)}, {_text(high)}]"
    if below:
        return f"must be {'>' if low_open else '>='} {_text(low)}"  # type: ignore[arg-type]
    return f"must be <= {_text(high)}"  # type: ignore[arg-type]


def real(
    value: object,
    name: str,
    *,
    low: float | None = None,
    high: float | None = None,
    low_open: bool = False,
) -> float:
    """``value`` as a finite float in ``[low, high]`` (``(low, high]`` with ``low_open``).

    Parameters
    ----------
    value : object
        An ``int``, ``float`` or NumPy real scalar; ``bool`` is refused.
    name : str
        The argument's name, for the message.
    low, high : float, optional
        Bounds; none by default (any finite number).
    low_open : bool, optional
        Exclude ``low`` itself (for "> 0").

    Raises
    ------
    NumberError
        Not a real number, not finite, or out of range.

    Examples
    --------
    >>> real(5, "resolution_m", low=0.0, low_open=True)
    5.0
    >>> real(10**400, "x_m")
    Traceback (most recent call last):
    ...
    mapbench.checks.NumberError: x_m must be finite, got <an integer of about 401 digits>
    """
    if not _is_real(value):
        raise NumberError(name, f"must be a number, got {short(value)}")
    if isinstance(value, (int, np.integer)):
        problem = _bound(int(value), low, high, low_open)
        if problem is None:
            try:
                return float(value)
            except OverflowError:
                problem = "must be finite"
    else:
        number = float(value)  # type: ignore[arg-type]
        problem = (
            "must be finite" if not math.isfinite(number) else _bound(number, low, high, low_open)
        )
        if problem is None:
            return number
    raise NumberError(name, f"{problem}, got {short(value)}")


def integer(value: object, name: str, *, low: int | None = None, high: int | None = None) -> int:
    """``value`` as an ``int`` in ``[low, high]``; ``bool`` and floats are refused.

    Raises
    ------
    NumberError
        Not an integer, or out of range.

    Examples
    --------
    >>> integer(2**70, "rows", low=0, high=2**31 - 1)
    Traceback (most recent call last):
    ...
    mapbench.checks.NumberError: rows must be an integer <= 2147483647, got 1180591620717411303424
    """
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise NumberError(name, f"must be an integer, got {short(value)}")
    number = int(value)
    if low is not None and number < low:
        raise NumberError(name, f"must be an integer >= {low}, got {short(number)}")
    if high is not None and number > high:
        raise NumberError(name, f"must be an integer <= {high}, got {short(number)}")
    return number


def finite_result(value: Any, what: str) -> Any:
    """``value`` (a float or an array), once checked finite: the guard after arithmetic on
    checked inputs that can still overflow (``range_m / resolution_m``).

    Raises
    ------
    InvalidInputError
        Naming ``what`` when any element is infinite or NaN.

    Examples
    --------
    >>> finite_result(1e308 / 1e-10, "range / cell")
    Traceback (most recent call last):
    ...
    mapbench.errors.InvalidInputError: range / cell is not finite (inf): the numbers are too ...
    """
    arr = np.asarray(value)
    if arr.dtype.kind in "fc" and not np.isfinite(arr).all():
        shown = arr if arr.ndim == 0 else arr[~np.isfinite(arr)].ravel()[0]
        raise InvalidInputError(
            f"{what} is not finite ({shown}): the numbers are too large or too small for each other"
        )
    return value


def as_array(value: Any, name: str, dtype: Any = None) -> np.ndarray:
    """``np.asarray(value, dtype)``, with the errors of a malformed value (a ragged list, an
    integer beyond the dtype, text where numbers belong) as one InvalidInputError naming
    ``name``. Conversion of a Python integer to an integer dtype is exact or refused, never
    wrapped around.

    Examples
    --------
    >>> as_array([[1, 0], [1]], "mask")
    Traceback (most recent call last):
    ...
    mapbench.errors.InvalidInputError: mask must be a rectangular array of numbers, got [[1, ...
    """
    try:
        return np.asarray(value, dtype=dtype)
    except (ValueError, TypeError, OverflowError) as e:
        kind = "numbers" if dtype is None else f"{np.dtype(dtype)} values"
        raise InvalidInputError(
            f"{name} must be a rectangular array of {kind}, got {short(value)}"
        ) from e


def memory_limit_bytes() -> int:
    """What one allocation may take at most [bytes]: the smaller of the memory available now
    (Linux's ``MemAvailable``, else the machine's physical memory) and the process's
    address-space limit (``RLIMIT_AS``), where known."""
    limit = 1 << 62
    try:
        with open("/proc/meminfo", "rb") as f:
            for line in f:
                if line.startswith(b"MemAvailable:"):
                    limit = int(line.split()[1]) * 1024
                    break
    except (OSError, ValueError, IndexError):
        with contextlib.suppress(ValueError, OSError, AttributeError):
            limit = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    try:
        import resource

        soft, _ = resource.getrlimit(resource.RLIMIT_AS)
        if soft != resource.RLIM_INFINITY:
            limit = min(limit, soft)
    except (ImportError, OSError, ValueError):
        pass
    return int(limit)


def check_allocation(n_bytes: int, what: str) -> None:
    """Refuses, before it is made, an allocation of ``n_bytes`` above
    :func:`memory_limit_bytes`.

    Raises
    ------
    ResourceLimitError
        Naming ``what`` and both sizes.
    """
    limit = memory_limit_bytes()
    if n_bytes > limit:
        raise ResourceLimitError(
            f"{what} needs {_bytes(n_bytes)}, more than the {_bytes(limit)} this process may use"
        )


def _bytes(n: int) -> str:
    for unit, size in (("TiB", 1 << 40), ("GiB", 1 << 30), ("MiB", 1 << 20), ("KiB", 1 << 10)):
        if n >= size:
            return f"{n / size:.1f} {unit}"
    return f"{n} bytes"


def regular_file(path: str | os.PathLike[str], *, max_bytes: int | None = None) -> int:
    """The size of ``path`` [bytes], once ``stat`` (following symbolic links) shows a regular
    file of at most ``max_bytes``; nothing is opened, so a FIFO cannot block and a device
    such as ``/dev/zero`` is never read.

    Raises
    ------
    FileFormatError
        Naming the file: missing or unreadable, not a regular file, or too large.
    """
    try:
        st = os.stat(path)
    except FileNotFoundError as e:
        raise FileFormatError(path, "not found") from e
    except (OSError, ValueError) as e:
        reason = getattr(e, "strerror", None) or str(e)
        raise FileFormatError(path, f"cannot read: {reason}") from e
    if not stat.S_ISREG(st.st_mode):
        kind = (
            "a directory"
            if stat.S_ISDIR(st.st_mode)
            else "a FIFO"
            if stat.S_ISFIFO(st.st_mode)
            else "a device"
            if stat.S_ISCHR(st.st_mode) or stat.S_ISBLK(st.st_mode)
            else "a socket"
            if stat.S_ISSOCK(st.st_mode)
            else "not a regular file"
        )
        raise FileFormatError(path, f"cannot read: {kind}, expected a regular file")
    if max_bytes is not None and st.st_size > max_bytes:
        raise FileFormatError(
            path, f"too large: {_bytes(st.st_size)}, over the limit of {_bytes(max_bytes)}"
        )
    return int(st.st_size)


def import_class(spec: str, kind: str) -> type:
    """The class named by ``"module:Class"`` (``module`` importable from ``sys.path``,
    ``Class`` possibly dotted), for the user classes a suite or the CLI names: map builders
    (:func:`mapbench.builders.load_class`) and pursuit policies
    (:func:`mapbench.pursuit.policy`); ``kind`` names what is loaded in the messages. Checks
    that it is a class; what it must provide is the caller's check.

    Raises
    ------
    InvalidInputError
        When the text is not ``module:Class``.
    MapbenchError
        When the module cannot be imported, it has no such attribute, or that is no class.
    """
    module_name, sep, attr = spec.partition(":")
    if not sep or not module_name or not attr:
        raise InvalidInputError(f"a user {kind} is named 'module:Class', got {spec!r}")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise MapbenchError(f"cannot import module {module_name!r} for {spec!r}: {exc}") from exc
    obj: Any = module
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise MapbenchError(f"module {module_name!r} has no attribute {attr!r}")
        obj = getattr(obj, part)
    if not inspect.isclass(obj):
        raise MapbenchError(f"{spec!r} is not a class (it is a {type(obj).__name__})")
    return obj
