"""The log readers' core: files read within limits, numbers checked against documented ranges,
values shown short in messages, and the 2D pose algebra every reader shares.

Every reader of :mod:`mapbench.logs` (CARMEN, Radish, Udacity, ROS bags, maps in bags) reads
through these functions, so a limit holds for all of them:

- a file must be a regular file (a device such as ``/dev/zero``, a FIFO, a socket or a folder
  is refused by ``stat`` before anything is read);
- its text is at most ``max_bytes`` bytes (:data:`MAX_LOG_BYTES` by default) and
  :data:`MAX_LOG_LINES` lines, counted while reading: a gzipped log is decompressed in
  chunks and refused as soon as its decompressed size passes the limit, so a decompression
  bomb costs at most the limit;
- a number on a line is ASCII (``float`` and numpy also read other scripts' digits and
  ``1_000``), and a count is 1 to 9 ASCII digits;
- poses, times and ranges lie in the ranges below, wide enough for any robot and narrow
  enough that the arithmetic done on them (differences, grid extents, rotations) stays
  finite.

The ranges (the validation layer of the logs, one place):

=====================  ====================  ===================================================
quantity               limit                 why
=====================  ====================  ===================================================
pose ``x``, ``y``      ``|v| <= 1e9`` m      UTM northings are below 1e7 m
pose ``theta``         ``|v| <= 1e9`` rad    unwrapped headings of long runs
timestamp              ``|t| <= 1e12`` s     Unix time is about 1.8e9 s; differences stay finite
range reading          ``0 <= r <= 1e6`` m   no-return values are 50 to 82 m in real logs
sensor mounting        ``|v| <= 1e3``        a sensor on the robot [m, rad]
beam width             ``0 <= w <= 2 pi``
=====================  ====================  ===================================================
"""

from __future__ import annotations

import bz2
import gzip
import math
import os
import re
import stat
import zlib
from collections.abc import Iterator
from typing import Any

import numpy as np

from mapbench.errors import FileFormatError, InvalidInputError

__all__ = [
    "BEAM_WIDTH_LIMIT_RAD",
    "MAX_LOG_BYTES",
    "MAX_LOG_LINES",
    "MOUNT_LIMIT",
    "POSE_LIMIT",
    "RANGE_LIMIT_M",
    "TIME_LIMIT_S",
    "between",
    "check_limit",
    "compose",
    "count_token",
    "cut",
    "decompress_within",
    "finite_in",
    "interpolate",
    "is_number",
    "lines_of",
    "numbers",
    "plain_text",
    "poses_ok",
    "read_bytes",
    "read_text",
    "remove_mount",
    "shown",
    "wrap",
]

#: Most bytes :func:`decompress_within` asks its decoder for at a time.
_PIECE = 16 << 20
#: Default limit of a log's text [bytes], decompressed (``max_bytes=`` raises it).
MAX_LOG_BYTES = 256 * 2**20
#: Limit of a log's lines (each costs about 150 bytes of bookkeeping besides its text).
MAX_LOG_LINES = 2_000_000
#: Limit of a pose coordinate: ``|x|, |y|`` [m] and ``|theta|`` [rad].
POSE_LIMIT = 1e9
#: Limit of a timestamp's magnitude [s].
TIME_LIMIT_S = 1e12
#: Limit of a range reading (and of a sensor's maximum range) [m].
RANGE_LIMIT_M = 1e6
#: Limit of a sensor's mounting on the robot: ``|x|, |y|`` [m], ``|yaw|`` [rad].
MOUNT_LIMIT = 1e3
#: Limit of a beam's full opening angle [rad].
BEAM_WIDTH_LIMIT_RAD = 2 * math.pi

_SHOWN_CHARS = 40
_CHUNK = 1 << 20
_COUNT = re.compile(r"[0-9]{1,9}")


# --------------------------------------------------------------------------------------------
# Messages


def shown(value: Any, limit: int = _SHOWN_CHARS) -> str:
    """``repr(value)`` cut to about ``limit`` characters: a value in a message is never
    unbounded.

    Only strings and numbers are formatted; anything else is named by its type, since the
    ``repr`` of a container can be as large as the file it came from (or, with YAML aliases,
    far larger), and a huge integer by its size.

    Examples
    --------
    >>> shown("x" * 100, 10)
    "'xxxxxxxxx...(100 chars)"
    >>> shown(10**5000), shown([1, 2]), shown(0.5)
    ('an integer of 16610 bits', 'a list', '0.5')
    """
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, bool) or value is None:
        return repr(value)
    if isinstance(value, (str, bytes)):
        text = repr(value[:limit])
        return f"{text[:limit]}...({len(value)} chars)" if len(value) > limit else text
    if isinstance(value, int):
        if value.bit_length() > 128:
            return f"an integer of {value.bit_length()} bits"
        text = repr(value)
    elif isinstance(value, float):
        text = repr(value)
    else:
        return f"a {type(value).__name__}"
    return text if len(text) <= limit else text[:limit] + "..."


def cut(text: str, limit: int = 300) -> str:
    """``text`` on one line (each run of whitespace one space) and cut to ``limit``
    characters, saying how long it was: for another library's error message in one of ours
    (rosbags quotes, over many lines, a whole message definition it cannot parse).

    Examples
    --------
    >>> cut("abc\\ndef", 3)
    'abc...(7 chars)'
    """
    text = " ".join(text.split())
    return text if len(text) <= limit else f"{text[:limit]}...({len(text)} chars)"


# --------------------------------------------------------------------------------------------
# Files


def _kind(mode: int) -> str:
    for test, name in (
        (stat.S_ISDIR, "a folder"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISFIFO, "a FIFO"),
        (stat.S_ISSOCK, "a socket"),
    ):
        if test(mode):
            return name
    return "not a regular file"


def read_bytes(
    path: str | os.PathLike[str],
    *,
    max_bytes: int = MAX_LOG_BYTES,
    max_lines: int = MAX_LOG_LINES,
) -> bytearray:
    """The contents of a regular file, gunzipped when its name ends in ``.gz``, within limits
    (a bytearray: no second copy is made).

    Parameters
    ----------
    path : str or path-like
    max_bytes : int
        Most bytes of content (after decompression) [bytes].
    max_lines : int
        Most newline characters.

    Raises
    ------
    FileFormatError
        For a file that is not a regular file (refused before reading), cannot be read, is
        not gzip although named ``.gz``, or passes a limit (refused while reading: a bomb is
        never decompressed beyond the limit).
    """
    name = os.fspath(path)
    gz = name.endswith(".gz")
    try:
        # O_NONBLOCK: opening a FIFO must not wait for a writer before fstat refuses it.
        fd = os.open(name, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except OSError as e:
        raise FileFormatError(name, f"cannot read: {e.strerror or e}") from e
    mode = os.fstat(fd)
    if not stat.S_ISREG(mode.st_mode) or (not gz and mode.st_size > max_bytes):
        os.close(fd)
        if not stat.S_ISREG(mode.st_mode):
            raise FileFormatError(name, f"is {_kind(mode.st_mode)}, not a regular file")
        raise FileFormatError(name, _too_large(mode.st_size, max_bytes, "is"))
    with open(fd, "rb", closefd=True) as f:
        data = bytearray()
        lines = 0
        try:
            stream = gzip.GzipFile(fileobj=f, mode="rb") if gz else f
            while chunk := stream.read(_CHUNK):
                if len(data) + len(chunk) > max_bytes:
                    what = "decompresses to" if gz else "is"
                    raise FileFormatError(name, _too_large(None, max_bytes, what))
                lines += chunk.count(b"\n")
                if lines > max_lines:
                    raise FileFormatError(
                        name, f"has more than {max_lines} lines, the limit; pass max_lines="
                    )
                data += chunk
        except (gzip.BadGzipFile, EOFError, zlib.error) as e:
            raise FileFormatError(name, f"not a readable gzip file: {e}") from e
        except OSError as e:
            raise FileFormatError(name, f"cannot read: {e.strerror or e}") from e
    return data


def decompress_within(data: bytes, codec: str, limit: int) -> bytes | None:
    """``data`` decompressed, or None when it decompresses to more than ``limit`` bytes.

    The decoder is asked for at most ``limit + 1`` bytes, so a decompression bomb costs at most
    the limit in memory and time, whatever its ratio. Concatenated streams (frames) are
    decoded one after the other, as ``bz2.decompress`` and ``lz4.frame.decompress`` do.

    Parameters
    ----------
    data : bytes
    codec : {"bz2", "lz4"}
        A bzip2 stream, or an LZ4 frame (the LZ4 frame format, as ROS 1 bags store chunks).
    limit : int
        Most bytes of output [bytes].

    Raises
    ------
    ValueError
        For data that is not a complete stream of the codec (the message says why).
    """
    if codec == "bz2":
        make: Any = bz2.BZ2Decompressor
    elif codec == "lz4":
        import lz4.frame  # a dependency of rosbags, which alone writes such data

        make = lz4.frame.LZ4FrameDecompressor
    else:
        raise ValueError(f"unknown codec {shown(codec)}")
    parts: list[bytes] = []
    size = 0
    rest = bytes(data)
    while rest:
        decoder = make()
        pending = rest
        # A piece at a time, so that the decoder's own buffer never holds more than a piece
        # beyond what is kept: a bomb costs the limit, not twice it.
        while True:
            try:
                part = decoder.decompress(pending, max_length=min(_PIECE, limit + 1 - size))
            except (OSError, RuntimeError, EOFError) as e:  # how bz2 and lz4 report bad data
                raise ValueError(f"not {codec} data: {e}") from e
            pending = b""
            parts.append(part)
            size += len(part)
            if size > limit:
                return None
            if decoder.eof:
                break
            if decoder.needs_input:
                raise ValueError(f"the {codec} data ends before its end-of-stream marker")
        rest = decoder.unused_data
    return parts[0] if len(parts) == 1 else b"".join(parts)


def _too_large(size: int | None, limit: int, what: str) -> str:
    amount = f"{size} bytes" if size is not None else f"more than {limit} bytes"
    return f"{what} {amount}, above the limit of {limit} bytes; pass max_bytes= to read it"


def read_text(
    path: str | os.PathLike[str],
    *,
    max_bytes: int = MAX_LOG_BYTES,
    max_lines: int = MAX_LOG_LINES,
) -> str:
    """:func:`read_bytes` decoded as UTF-8 (undecodable bytes replaced, so a line holding
    them is malformed where a number is expected)."""
    return read_bytes(path, max_bytes=max_bytes, max_lines=max_lines).decode(
        "utf-8", errors="replace"
    )


def lines_of(text: str) -> Iterator[str]:
    """The lines of ``text``, ending at ``"\\n"`` only, as awk and sed count them
    (``str.splitlines`` also splits at form feeds and Unicode separators, which would shift
    the line numbers), one at a time (no list of them all, no copy of the text)."""
    start = 0
    while (end := text.find("\n", start)) >= 0:
        yield text[start:end]
        start = end + 1
    if start < len(text):
        yield text[start:]


def check_limit(value: int, name: str) -> int:
    """A positive integer limit argument."""
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise InvalidInputError(f"{name} must be an integer >= 1, got {shown(value)}")
    return value


# --------------------------------------------------------------------------------------------
# Numbers


def count_token(token: str) -> int | None:
    """``token`` as a count (1 to 9 ASCII digits), or None.

    Examples
    --------
    >>> count_token("180"), count_token("²"), count_token("1" * 10), count_token("-1")
    (180, None, None, None)
    """
    return int(token) if _COUNT.fullmatch(token) else None


def _plain(text: str) -> bool:
    return text.isascii() and "_" not in text


def is_number(token: str) -> bool:
    """Whether ``token`` is a number as a log writes one: ASCII, no digit separators."""
    if not _plain(token):
        return False
    try:
        float(token)
    except ValueError:
        return False
    return True


def numbers(rows: list[list[str]], width: int) -> np.ndarray:
    """``(len(rows), width)`` float64 of ASCII number tokens.

    Raises
    ------
    ValueError
        When a token is not a number (:func:`is_number`) or a row has another width.
    """
    if not rows:
        return np.empty((0, width))
    if not all(_plain(" ".join(row)) for row in rows):
        raise ValueError("not an ASCII number")
    values = np.array(rows, dtype=np.float64)
    if values.shape != (len(rows), width):
        raise ValueError("ragged rows")
    return values


def plain_text(text: str) -> bool:
    """Whether joined number tokens are ASCII without digit separators (one check for many)."""
    return _plain(text)


def finite_in(values: np.ndarray, low: float, high: float) -> np.ndarray:
    """Per row of ``values`` (2-D, or 1-D as one value per row): every value finite and in
    ``[low, high]``."""
    v = np.asarray(values, np.float64)
    v = v.reshape(len(v), -1) if v.size else v.reshape(len(v), 0)
    with np.errstate(invalid="ignore"):
        return (np.isfinite(v) & (v >= low) & (v <= high)).all(axis=1)


def poses_ok(poses: np.ndarray) -> np.ndarray:
    """Rows ``(x, y, theta)`` that are finite and within :data:`POSE_LIMIT`."""
    return finite_in(poses, -POSE_LIMIT, POSE_LIMIT)


# --------------------------------------------------------------------------------------------
# Poses: rows of (x_m, y_m, theta_rad)


def wrap(theta: np.ndarray) -> np.ndarray:
    """Angles into [-pi, pi); those already there are kept bit for bit."""
    theta = np.asarray(theta, np.float64)
    inside = (theta >= -math.pi) & (theta < math.pi)
    return np.where(inside, theta, (theta + math.pi) % (2 * math.pi) - math.pi)


def compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a * b`` for rows of 2D poses ``(x, y, theta)``: pose ``b`` given in frame ``a``."""
    c, s = np.cos(a[:, 2]), np.sin(a[:, 2])
    return np.stack(
        [
            a[:, 0] + c * b[:, 0] - s * b[:, 1],
            a[:, 1] + s * b[:, 0] + c * b[:, 1],
            a[:, 2] + b[:, 2],
        ],
        axis=1,
    )


def between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``inverse(a) * b``: pose ``b`` in frame ``a``, row by row."""
    c, s = np.cos(a[:, 2]), np.sin(a[:, 2])
    dx, dy = b[:, 0] - a[:, 0], b[:, 1] - a[:, 1]
    return np.stack([c * dx + s * dy, -s * dx + c * dy, wrap(b[:, 2] - a[:, 2])], axis=1)


def remove_mount(sensor_poses: np.ndarray, mount: np.ndarray) -> np.ndarray:
    """Robot poses from the world poses of a sensor mounted at ``mount`` on the robot."""
    if not mount.any():
        return sensor_poses.copy()
    theta = sensor_poses[:, 2] - mount[2]
    c, s = np.cos(theta), np.sin(theta)
    x = sensor_poses[:, 0] - (c * mount[0] - s * mount[1])
    y = sensor_poses[:, 1] - (s * mount[0] + c * mount[1])
    return np.stack([x, y, theta], axis=1)


def interpolate(t: np.ndarray, times: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """Poses at times ``t``, linear between the samples ``(times, poses)`` (sorted here by
    time, stably), the heading along the shorter way round; held beyond the ends."""
    order = np.argsort(times, kind="stable")
    times, poses = times[order], poses[order]
    heading = np.unwrap(poses[:, 2])
    return np.stack(
        [
            np.interp(t, times, poses[:, 0]),
            np.interp(t, times, poses[:, 1]),
            wrap(np.interp(t, times, heading)),
        ],
        axis=1,
    )
