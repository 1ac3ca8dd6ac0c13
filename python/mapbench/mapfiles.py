"""Map files: ROS map_server YAML + image (PGM or PNG), and mapbench ``.npz`` arrays.

A map_server map is a YAML file of metadata beside an image whose pixels are turned into
occupancy the way ROS 2's ``nav2_map_server`` (``map_io.cpp``, ``loadMapFromFile``) does it;
the differences from ROS 1's ``map_server`` are noted in :func:`read_map`. A ``.npz`` file
holds the float32 probabilities exactly, with their geometry.

Image row 0 is the top of the map; :class:`~mapbench.grid.OccupancyGrid` row 0 is the bottom
(the origin), so images are flipped on read and on write.
"""

from __future__ import annotations

import json
import math
import os
import re
import tokenize
import warnings
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

import numpy as np
import yaml
from PIL import Image, UnidentifiedImageError

from mapbench import checks
from mapbench.errors import FileFormatError, InvalidInputError
from mapbench.grid import (
    MAX_COORDINATE_M,
    MAX_RESOLUTION_M,
    MAX_SIDE,
    MAX_YAW_RAD,
    MIN_RESOLUTION_M,
    UNKNOWN,
    GridSpec,
    OccupancyGrid,
)

if TYPE_CHECKING:
    from numpy.typing import NDArray

__all__ = [
    "DEFAULT_MAX_BYTES",
    "DEFAULT_MAX_CELLS",
    "MAX_YAML_BYTES",
    "MODES",
    "NPZ_FORMAT",
    "read_map",
    "read_pgm",
    "write_map",
]

#: Largest map, in cells (pixels), that :func:`read_map` and :func:`read_pgm` read unless told
#: otherwise: 2**28 = 268 M cells, e.g. 16384 x 16384, 1 GiB as float32. The size is taken
#: from the file's header and checked before any pixel is decoded or any array allocated, so a
#: small file claiming a huge size is refused cheaply. Images decoded by Pillow (everything
#: but PGM) also stop at Pillow's own hard limit, 2 * ``PIL.Image.MAX_IMAGE_PIXELS``
#: (179 M pixels by default).
DEFAULT_MAX_CELLS = 1 << 28

#: Largest memory, in bytes, that :func:`read_map` and :func:`read_pgm` may use to decode a map
#: unless told otherwise: 1 GiB. It is estimated from the header, before anything is decoded,
#: as the decoded samples plus the arrays the reader makes of them (see :func:`read_map`), so
#: a small file that decompresses into a huge image (a decompression bomb) is refused cheaply.
DEFAULT_MAX_BYTES = 1 << 30

#: Largest map_server YAML file read [bytes]: 64 KiB, for a format whose files hold about 150
#: bytes. It bounds the parse too: PyYAML builds its objects in Python, about 5 s per MiB with
#: libyaml on a loaded machine, four times that without.
MAX_YAML_BYTES = 1 << 16

# libyaml's parser when PyYAML was built with it (about 50 times faster; same results, and a
# nesting limit of its own), else the pure-Python one.
_YAML_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)

# Bytes a cell costs the reader beyond the decoded samples: the occupancy lookup (float32), the
# grid's own copy (float32), and the masks and sums made on the way (up to 8 bytes).
_WORK_BYTES_PER_CELL = 16

#: The map_server YAML modes, in the order of the ROS documentation.
MODES = ("trinary", "scale", "raw")

#: The ``format`` entry of a mapbench ``.npz`` map.
NPZ_FORMAT = "mapbench-grid-1"

# The thresholds ROS's map_saver writes for trinary maps; 0.196 is just below 50/255 = 0.19608,
# so that its unknown grey 205 (occ = 50/255) reads back as unknown.
_SAVER_OCCUPIED_THRESH = 0.65
_SAVER_FREE_THRESH = 0.196

_YAML_FIELDS = ("image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh")
_NPZ_KEYS = ("format", "occupancy", "resolution_m", "origin")
_WHITESPACE = b" \t\n\r\v\f"
# A number as yaml-cpp (which ROS uses) reads it; PyYAML's YAML 1.1 rules read "5e-2" as text.
_NUMBER = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?")


def read_map(
    path: str | os.PathLike[str],
    *,
    max_cells: int = DEFAULT_MAX_CELLS,
    max_bytes: int = DEFAULT_MAX_BYTES,
) -> OccupancyGrid:
    """Read an occupancy grid from a map_server YAML file (and its image) or a ``.npz`` file.

    Parameters
    ----------
    path : str or path-like
        ``*.yaml`` / ``*.yml``: a ROS map_server map; ``*.npz``: a mapbench array file (as
        written by :func:`write_map`). The suffix decides.
    max_cells : int, optional
        Refuse maps with more cells than this, checked from the file header before decoding;
        default :data:`DEFAULT_MAX_CELLS`.
    max_bytes : int, optional
        Refuse maps whose decoding would take more memory than this [bytes], estimated from
        the file header before decoding; default :data:`DEFAULT_MAX_BYTES`.

    Returns
    -------
    OccupancyGrid
        Row 0 at the origin (the bottom of the image).

    Raises
    ------
    FileFormatError
        For any problem with the files, naming the file and the field, key or line.

    Notes
    -----
    **YAML fields.** ``image`` (relative to the YAML file's folder unless absolute),
    ``resolution`` [m per cell] (> 0), ``origin`` ``[x_m, y_m, yaw_rad]`` of the lower-left
    pixel, ``negate`` (0/1 or a bool), ``occupied_thresh`` and ``free_thresh`` with
    0 <= free_thresh < occupied_thresh <= 1, and an optional ``mode`` (``trinary``, the
    default, ``scale`` or ``raw``). All but ``mode`` are required, as in both ROS map servers.
    Other keys are ignored. Numbers written as text that yaml-cpp reads as numbers
    (``5e-2``) are accepted. The resolution must lie in the range
    :class:`~mapbench.grid.GridSpec` accepts (0.1 mm to 10 km), the origin's x and y within
    :data:`~mapbench.grid.MAX_COORDINATE_M` and its yaw within
    :data:`~mapbench.grid.MAX_YAW_RAD`. The YAML file may hold at most
    :data:`MAX_YAML_BYTES`.

    **Limits.** Every file is checked by ``stat`` to be a regular file before it is opened
    (devices and FIFOs are refused). The memory a read needs is estimated from the header
    before decoding, as ``cells * (decoded bytes per pixel + bytes per pixel of any
    conversion, twice + 16)`` for images, ``cells * (2 * bytes per sample + 16)`` for PGM
    (plus 24 bytes per byte of a plain P2 file, whose text is split into tokens), and
    ``cells * (2 * item size + 16)`` for ``.npz``; above ``max_bytes`` the file is refused.
    YAML is parsed by libyaml where PyYAML has it (it refuses more than 1000 levels of
    nesting), else by PyYAML's own parser (stopped by Python's recursion limit).

    **Pixels** (nav2 ``loadMapFromFile``). ``shade`` in [0, 1] is the mean of R, G and B (a
    grey pixel's value; 16-bit samples are scaled by their maxval); in trinary mode only, an
    alpha channel is averaged in as a fourth channel (opaque counts as 1). ``occ = shade`` if
    ``negate`` else ``1 - shade``. Then:

    - trinary: ``occ > occupied_thresh`` -> 1, ``occ < free_thresh`` -> 0, else 0.5 (unknown);
    - scale: a pixel not fully opaque -> 0.5; else as trinary, but between the thresholds
      ``p = (occ - free_thresh) / (occupied_thresh - free_thresh)``, kept as a float32
      probability where nav2 rounds it to a whole percent;
    - raw: ``v = round(255 * shade)`` (``negate`` is ignored, as in nav2); ``0 <= v <= 100``
      gives ``p = v / 100``, anything else is unknown.

    ROS 1 ``map_server`` (``image_loader.cpp``, SDL) differs: it averages the raw bytes of the
    decoded surface (palette images give palette indices), and 16-bit images are not
    supported; in scale mode only a fully transparent pixel is unknown and only between the
    thresholds, and the value there is ``1 + 98 * ratio`` percent; in raw mode ``negate`` is
    applied and the value is used without the 0..100 check.

    **Images.** PGM (P2 or P5, 8 or 16 bit) is read by :func:`read_pgm`; everything else
    (PNG grey, 1-bit, palette, grey+alpha, RGB, RGBA, 16-bit grey; BMP, ...) by Pillow.

    **.npz keys.** ``occupancy``, a (rows, cols) float array of probabilities in [0, 1]
    (stored as float32 by :func:`write_map`; float64 is rounded to float32);
    ``resolution_m``, a scalar; ``origin``, 3 floats ``(x_m, y_m, yaw_rad)``; ``format``, the
    string :data:`NPZ_FORMAT`. Loaded with ``allow_pickle=False``.

    References
    ----------
    .. [1] ROS ``map_server``, http://wiki.ros.org/map_server (YAML format, value semantics).
    .. [2] Nav2 Map Server, https://docs.nav2.org/configuration/packages/configuring-map-server.html
       and ``nav2_map_server/src/map_io.cpp`` in https://github.com/ros-navigation/navigation2
    .. [3] Netpbm PGM format, https://netpbm.sourceforge.net/doc/pgm.html

    Examples
    --------
    ``grid = read_map("maps/willow-full.yaml")`` gives a 526 x 584 grid of 0 (free),
    1 (occupied) and 0.5 (unknown) cells of 0.1 m.
    """
    _check_max_cells(max_cells)
    _check_max_bytes(max_bytes)
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix in (".yaml", ".yml"):
        return _read_yaml_map(path, max_cells, max_bytes)
    if suffix == ".npz":
        return _read_npz(path, max_cells, max_bytes)
    raise FileFormatError(
        path,
        f"unknown map file type {path.suffix!r}: expected a map_server .yaml/.yml file or a "
        "mapbench .npz file",
    )


def read_pgm(
    path: str | os.PathLike[str],
    *,
    max_cells: int = DEFAULT_MAX_CELLS,
    max_bytes: int = DEFAULT_MAX_BYTES,
) -> tuple[NDArray[np.uint8] | NDArray[np.uint16], int]:
    """Read a greyscale PGM image, plain (P2) or raw (P5), 8 or 16 bit.

    The header (magic, width, height, maxval, with ``#`` comments anywhere between them) is
    validated and the size checked against ``max_cells`` before the samples are read. P5
    samples of a maxval above 255 are two bytes, big-endian. Data beyond the first image of a
    P5 file is ignored (Netpbm allows several images in one file); a P2 file must hold
    exactly width x height values.

    Parameters
    ----------
    path : str or path-like
        The image file.
    max_cells : int, optional
        Refuse images of more pixels than this; default :data:`DEFAULT_MAX_CELLS`.
    max_bytes : int, optional
        Refuse images whose reading would take more memory than this (see :func:`read_map`);
        default :data:`DEFAULT_MAX_BYTES`.

    Returns
    -------
    samples : (height, width) ndarray of uint8 (maxval < 256) or uint16
        Image row 0 is the top row, as in the file.
    maxval : int
        The header's maximum sample value, 1..65535 (white).

    Raises
    ------
    FileFormatError
        Bad magic, a non-numeric, zero or negative width or height, maxval outside 1..65535,
        too many pixels, less data than the header announces, or a sample above maxval.

    References
    ----------
    .. [1] Netpbm PGM format, https://netpbm.sourceforge.net/doc/pgm.html
    """
    _check_max_cells(max_cells)
    _check_max_bytes(max_bytes)
    path = Path(path)
    size = checks.regular_file(path)
    try:
        with open(path, "rb") as f:
            magic, width, height, maxval = _read_pgm_header(f, path)
            _check_size(path, "image", height, width, max_cells)
            sample_bytes = 1 if maxval < 256 else 2
            if magic == b"P5":
                _check_p5_length(f, path, width, height, sample_bytes)
            cost = height * width * (2 * sample_bytes + _WORK_BYTES_PER_CELL)
            if magic == b"P2":
                cost += 24 * size  # bytes objects of the split text, a few bytes of text each
            _check_bytes(path, "image", cost, max_bytes)
            if magic == b"P5":
                samples = _read_p5_samples(f, path, width, height, maxval)
            else:
                samples = _read_p2_samples(f.read(), path, width, height, maxval)
    except OSError as e:
        raise FileFormatError(path, f"cannot read: {checks.clip(e.strerror or e)}") from e
    too_big = samples > maxval
    if too_big.any():
        row, col = np.argwhere(too_big)[0]
        raise FileFormatError(
            path,
            f"sample {samples[row, col]} at image row {row}, column {col} is above maxval {maxval}",
        )
    return samples.astype(np.uint8 if maxval < 256 else np.uint16, copy=False), maxval


def write_map(
    grid: OccupancyGrid,
    path: str | os.PathLike[str],
    *,
    mode: str | None = None,
    image: str | os.PathLike[str] | None = None,
    occupied_thresh: float | None = None,
    free_thresh: float | None = None,
    negate: bool = False,
) -> None:
    """Write an occupancy grid as a map_server YAML file plus image, or as a ``.npz`` file.

    Parameters
    ----------
    grid : OccupancyGrid
        The map; it is not modified.
    path : str or path-like
        ``*.npz``: the probabilities exactly, with the geometry (no other option applies).
        ``*.yaml`` / ``*.yml``: map_server metadata, with the image written beside it.
    mode : {"trinary", "scale", "raw"}, optional
        Default ``"trinary"`` if every cell is 0, 0.5 or 1, else ``"scale"``.

        - trinary: 8-bit grey; p > 0.5 is occupied (pixel 0), p < 0.5 free (254),
          0.5 unknown (205), as map_saver writes them. Other probabilities are thresholded.
        - scale: 8-bit grey + alpha PNG; unknown cells (p == 0.5) fully transparent, others
          opaque with the pixel that reads back nearest to p. With the default thresholds
          that is ``round(255 * (1 - p))``, read back as ``1 - v / 255``: probabilities are
          quantised to 1/255 (within 1/510), where ``.npz`` is exact.
        - raw: 8-bit grey; pixel ``round(100 * p)`` for known cells, 255 for unknown ones.
    image : str or path-like, optional
        The image file, ``.pgm`` or ``.png`` (scale needs ``.png`` for its transparency),
        written into the YAML as given and relative to the YAML file's folder unless
        absolute. Default: the YAML file's stem + ``.png`` for scale, ``.pgm`` otherwise.
    occupied_thresh, free_thresh : float, optional
        Written into the YAML, 0 <= free_thresh < occupied_thresh <= 1. Default
        0.65 / 0.196 (map_saver's) for trinary and raw, 1.0 / 0.0 for scale (so that
        ``p = occ``). The pixels are chosen so that they read back, under these thresholds,
        as the values written; thresholds that leave no such pixel are refused.
    negate : bool, optional
        Write ``negate: 1`` and inverted pixels (white occupied). Not allowed with raw,
        whose ``negate`` ROS 1 applies and nav2 ignores.

    Raises
    ------
    InvalidInputError
        For a bad option or file name suffix.
    FileFormatError
        When a file cannot be written.

    Notes
    -----
    Reading a map and writing it back in the same mode with the same thresholds and
    ``negate`` gives a file that reads back to bit-identical cells. For scale maps this
    assumes 8-bit grey pixels: a scale map read from a 16-bit or colour image has levels the
    8-bit output cannot hold, and is quantised.

    References
    ----------
    .. [1] ROS ``map_server`` / ``map_saver``, http://wiki.ros.org/map_server
    .. [2] Nav2 Map Server, https://docs.nav2.org/configuration/packages/configuring-map-server.html

    Examples
    --------
    ``write_map(grid, "out/map.yaml")`` writes ``out/map.yaml`` and ``out/map.pgm`` for a
    trinary grid; ``write_map(grid, "out/map.npz")`` keeps every probability exactly.
    """
    if not isinstance(grid, OccupancyGrid):
        raise InvalidInputError(
            f"write_map: grid must be an OccupancyGrid, got {type(grid).__name__}"
        )
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".npz":
        given = [
            name
            for name, value in (
                ("mode", mode),
                ("image", image),
                ("occupied_thresh", occupied_thresh),
                ("free_thresh", free_thresh),
            )
            if value is not None
        ] + (["negate"] if negate else [])
        if given:
            raise InvalidInputError(
                f"write_map: {', '.join(given)} apply to map_server YAML maps, not .npz files"
            )
        _write_npz(grid, path)
    elif suffix in (".yaml", ".yml"):
        _write_yaml_map(grid, path, mode, image, occupied_thresh, free_thresh, negate)
    else:
        raise InvalidInputError(
            f"write_map: unknown map file type {path.suffix!r} in {path}: expected a "
            "map_server .yaml/.yml file or a mapbench .npz file"
        )


# --- shared checks ---------------------------------------------------------------------------


def _check_max_cells(max_cells: int) -> None:
    if isinstance(max_cells, bool) or not isinstance(max_cells, (int, np.integer)) or max_cells < 1:
        raise InvalidInputError(f"max_cells must be an integer >= 1, got {checks.short(max_cells)}")


def _check_max_bytes(max_bytes: int) -> None:
    if isinstance(max_bytes, bool) or not isinstance(max_bytes, (int, np.integer)) or max_bytes < 1:
        raise InvalidInputError(f"max_bytes must be an integer >= 1, got {checks.short(max_bytes)}")


def _check_bytes(path: Path, what: str, cost: int, max_bytes: int) -> None:
    if cost > max_bytes:
        raise FileFormatError(
            path,
            f"{what} would take about {cost} bytes to decode, over the limit of "
            f"max_bytes={max_bytes} (pass a larger max_bytes to read it)",
        )


def _check_size(path: Path, what: str, rows: int, cols: int, max_cells: int) -> None:
    if max(rows, cols) > MAX_SIDE:
        raise FileFormatError(
            path,
            f"{what} has {rows} rows x {cols} columns, more than a grid's {MAX_SIDE} on a side",
        )
    cells = rows * cols
    if cells > max_cells:
        raise FileFormatError(
            path,
            f"{what} has {rows} rows x {cols} columns = {cells} cells, over the limit of "
            f"max_cells={max_cells} (pass a larger max_cells to read it)",
        )


# --- images ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Pixels:
    """Decoded image samples, image row 0 at the top."""

    colour: NDArray[Any]  # (h, w) sum of the colour samples: grey once, or R + G + B
    channels: int  # how many samples `colour` sums: 1 (grey) or 3 (RGB)
    alpha: NDArray[Any] | None  # (h, w), maxval = opaque; None without an alpha channel
    maxval: int  # white / opaque

    @property
    def shape(self) -> tuple[int, int]:
        rows, cols = self.colour.shape
        return rows, cols


# Bytes per pixel Pillow holds for an image of each mode, and for the mode _pillow_pixels converts
# it to (unlisted modes: 4, Pillow's widest).
_MODE_BYTES = {"1": 1, "L": 1, "P": 1, "LA": 2, "La": 2, "PA": 2, "I;16": 2, "I;16B": 2}
_MODE_BYTES.update({"I;16L": 2, "I;16N": 2, "RGB": 4, "RGBA": 4, "I": 4, "F": 4})
_CONVERTED_BYTES = {"1": 1, "P": 4, "PA": 4, "RGBa": 4, "La": 2, "CMYK": 4, "YCbCr": 4}


def _image_cost(im: Image.Image) -> int:
    """Bytes the decoding of ``im`` and :func:`_pillow_pixels` take, from its header."""
    decoded = _MODE_BYTES.get(im.mode, 4)
    converted = _CONVERTED_BYTES.get(im.mode, decoded)
    return im.width * im.height * (decoded + 2 * converted + _WORK_BYTES_PER_CELL)


def _read_image(path: Path, max_cells: int, max_bytes: int) -> _Pixels:
    if path.suffix.lower() == ".pgm":
        samples, maxval = read_pgm(path, max_cells=max_cells, max_bytes=max_bytes)
        return _Pixels(samples, 1, None, maxval)
    checks.regular_file(path)
    try:
        with warnings.catch_warnings():
            # max_cells, checked below from the header, is the limit that matters here; Pillow's
            # bomb warning would only repeat it, as noise (or as an error where warnings are).
            # Any other warning of Pillow's (corrupt EXIF, truncated data) means a damaged file.
            warnings.simplefilter("error")
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            with Image.open(path) as im:
                _check_size(path, "image", im.height, im.width, max_cells)
                _check_bytes(path, "image", _image_cost(im), max_bytes)
                im.load()
                return _pillow_pixels(im, path)
    except Image.DecompressionBombError as e:
        raise FileFormatError(
            path, f"{checks.clip(e)} (Pillow's own limit, set by PIL.Image.MAX_IMAGE_PIXELS)"
        ) from e
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError, Warning) as e:
        raise FileFormatError(path, f"cannot decode the image: {checks.clip(e)}") from e


def _pillow_pixels(im: Image.Image, path: Path) -> _Pixels:
    if im.mode == "1":
        im = im.convert("L")
    elif im.mode == "P":
        im = im.convert("RGBA" if "transparency" in im.info else "RGB")
    elif im.mode in ("PA", "RGBa"):
        im = im.convert("RGBA")
    elif im.mode == "La":
        im = im.convert("LA")
    elif im.mode in ("CMYK", "YCbCr", "LAB", "HSV"):
        im = im.convert("RGB")
    a = np.asarray(im)
    if im.mode == "L":
        return _Pixels(a, 1, None, 255)
    if im.mode == "LA":
        return _Pixels(a[..., 0], 1, a[..., 1], 255)
    if im.mode == "RGB":
        return _Pixels(a.sum(axis=2, dtype=np.uint16), 3, None, 255)
    if im.mode == "RGBA":
        return _Pixels(a[..., :3].sum(axis=2, dtype=np.uint16), 3, a[..., 3], 255)
    if im.mode.startswith("I;16") or (im.mode == "I" and a.min() >= 0 and a.max() <= 65535):
        return _Pixels(a.astype(np.uint16), 1, None, 65535)
    raise FileFormatError(
        path,
        f"unsupported image mode {im.mode!r}: expected grey, 1-bit, palette, grey + alpha, "
        "RGB, RGBA or 16-bit grey",
    )


def _occupancy_table(
    denominator: int, mode: str, negate: bool, occupied_thresh: float, free_thresh: float
) -> NDArray[np.float32]:
    """Occupancy (float32) of each channel sum 0..denominator, ``shade = sum / denominator``,
    by the rules of nav2's ``loadMapFromFile``, computed in float64 as there."""
    shade = np.arange(denominator + 1) / denominator
    if mode == "raw":
        value = np.floor(shade * 255 + 0.5)  # std::round: halves away from zero
        p = np.where(value <= 100, value / 100, UNKNOWN)
    else:
        occ = shade if negate else 1.0 - shade
        if mode == "trinary":
            between: Any = UNKNOWN
        else:
            between = (occ - free_thresh) / (occupied_thresh - free_thresh)
        p = np.where(occ > occupied_thresh, 1.0, np.where(occ < free_thresh, 0.0, between))
    return p.astype(np.float32)


def _decode(
    pixels: _Pixels, mode: str, negate: bool, occupied_thresh: float, free_thresh: float
) -> NDArray[np.float32]:
    """(h, w) occupancy of the pixels, image row 0 at the top."""
    total, denominator = pixels.colour, pixels.channels * pixels.maxval
    if mode == "trinary" and pixels.alpha is not None:
        # nav2 averages alpha in with R, G and B in trinary mode only, "to preserve existing
        # behavior"; a grey sample stands for three equal colour samples.
        total = pixels.colour.astype(np.uint32) * (3 // pixels.channels) + pixels.alpha
        denominator = 4 * pixels.maxval
    table = _occupancy_table(denominator, mode, negate, occupied_thresh, free_thresh)
    p = table[total]
    if mode == "scale" and pixels.alpha is not None:
        p[pixels.alpha < pixels.maxval] = UNKNOWN
    return p


def _read_pgm_header(f: IO[bytes], path: Path) -> tuple[bytes, int, int, int]:
    magic = _next_token(f)
    if magic is None:
        raise FileFormatError(path, "the file is empty; expected a PGM image", field="magic")
    if magic not in (b"P2", b"P5"):
        raise FileFormatError(
            path,
            f"not a greyscale PGM image: starts with {magic!r}, expected b'P2' (plain) or "
            "b'P5' (raw)",
            field="magic",
        )
    values = []
    for name in ("width", "height", "maxval"):
        token = _next_token(f)
        if token is None:
            raise FileFormatError(path, "the header ends before it", field=name)
        if not token.isdigit() or (name != "maxval" and int(token) == 0):
            raise FileFormatError(
                path, f"must be a whole number > 0, got {token.decode('latin-1')!r}", field=name
            )
        values.append(int(token))
    width, height, maxval = values
    if not 1 <= maxval <= 65535:
        raise FileFormatError(path, f"must be in 1..65535, got {maxval}", field="maxval")
    return magic, width, height, maxval


def _next_token(f: IO[bytes]) -> bytes | None:
    """The next header token, skipping whitespace and ``#`` comments; consumes the one
    whitespace byte (or comment) after it. None at the end of the file."""
    c = f.read(1)
    while c:
        if c == b"#":
            while c and c not in b"\n\r":
                c = f.read(1)
        elif c not in _WHITESPACE:
            break
        c = f.read(1)
    if not c:
        return None
    token = b""
    while c and c not in _WHITESPACE and c != b"#" and len(token) < 20:
        token += c
        c = f.read(1)
    if c == b"#":
        while c and c not in b"\n\r":
            c = f.read(1)
    return token


def _check_p5_length(f: IO[bytes], path: Path, width: int, height: int, sample_bytes: int) -> None:
    """Compares the data the header announces with what is left of the file, before reading:
    ``read(n)`` allocates n bytes up front."""
    expected = width * height * sample_bytes
    found = os.fstat(f.fileno()).st_size - f.tell()
    if found < expected:
        raise FileFormatError(
            path,
            f"the data is shorter than the header says: expected {expected} bytes "
            f"({width} x {height} samples of {sample_bytes} byte), found {found}",
        )


def _read_p5_samples(
    f: IO[bytes], path: Path, width: int, height: int, maxval: int
) -> NDArray[np.uint8] | NDArray[np.uint16]:
    sample_bytes = 1 if maxval < 256 else 2
    data = f.read(width * height * sample_bytes)
    if sample_bytes == 1:
        return np.frombuffer(data, np.uint8).reshape(height, width).copy()
    return np.frombuffer(data, ">u2").astype(np.uint16).reshape(height, width)


def _read_p2_samples(
    body: bytes, path: Path, width: int, height: int, maxval: int
) -> NDArray[np.uint32]:
    tokens = re.sub(rb"#[^\r\n]*", b"", body).split()
    expected = width * height
    if len(tokens) != expected:
        raise FileFormatError(
            path,
            f"the header says {width} x {height}: expected {expected} sample values, "
            f"found {len(tokens)}",
        )
    text = np.array(tokens, dtype=bytes)
    numeric = np.char.isdigit(text) & (np.char.str_len(text) <= 5)
    if not numeric.all():
        bad = int(np.flatnonzero(~numeric)[0])
        raise FileFormatError(
            path,
            f"sample {bad} (image row {bad // width}, column {bad % width}) is "
            f"{checks.short(tokens[bad].decode('latin-1'))}, expected a whole number 0..{maxval}",
        )
    return text.astype(np.uint32).reshape(height, width)


# --- YAML ------------------------------------------------------------------------------------


def _read_yaml_map(path: Path, max_cells: int, max_bytes: int) -> OccupancyGrid:
    size = checks.regular_file(path, max_bytes=MAX_YAML_BYTES)
    try:
        with open(path, "rb") as f:
            # One byte more than stat said, to see whether the file has grown since.
            text = f.read(size + 1)
    except OSError as e:
        raise FileFormatError(path, f"cannot read: {checks.clip(e.strerror or e)}") from e
    if len(text) > size:
        raise FileFormatError(path, "changed while being read")
    try:
        doc = yaml.load(text, Loader=_YAML_LOADER)
    except RecursionError as e:
        raise FileFormatError(path, "not valid YAML: nested too deeply") from e
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        problem = getattr(e, "problem", None) or str(e)
        line = mark.line + 1 if mark is not None else None
        raise FileFormatError(path, f"not valid YAML: {checks.clip(problem)}", line=line) from e
    except (ValueError, TypeError, OverflowError) as e:
        # PyYAML's constructors raise these for scalars it cannot build: an integer of more
        # digits than Python converts (4300), a date out of range.
        raise FileFormatError(path, f"not valid YAML: {checks.clip(e)}") from e
    if not isinstance(doc, dict):
        raise FileFormatError(
            path,
            "must be a YAML mapping of the map_server fields (image, resolution, origin, "
            f"negate, occupied_thresh, free_thresh), got {type(doc).__name__}",
        )
    for key in _YAML_FIELDS:
        if key not in doc:
            raise FileFormatError(
                path, f"missing; a map_server YAML needs {', '.join(_YAML_FIELDS)}", field=key
            )

    image = doc["image"]
    if not isinstance(image, str):
        raise FileFormatError(
            path, f"must be a file name, got {checks.short(image)}", field="image"
        )
    if not image:
        raise FileFormatError(path, "must not be empty", field="image")
    resolution = _yaml_number(
        path, "resolution", doc["resolution"], low=MIN_RESOLUTION_M, high=MAX_RESOLUTION_M
    )
    origin = doc["origin"]
    if not isinstance(origin, list) or len(origin) != 3:
        raise FileFormatError(
            path,
            f"must be a list of 3 numbers [x_m, y_m, yaw_rad], got {checks.short(origin)}",
            field="origin",
        )
    x_m, y_m, yaw_rad = (
        _yaml_number(path, "origin", value, low=-limit, high=limit)
        for value, limit in zip(
            origin, (MAX_COORDINATE_M, MAX_COORDINATE_M, MAX_YAW_RAD), strict=True
        )
    )
    negate = doc["negate"]
    if isinstance(negate, int) and negate in (0, 1):
        negate = bool(negate)
    else:
        raise FileFormatError(
            path, f"must be 0, 1, true or false, got {checks.short(negate)}", field="negate"
        )
    occupied = _yaml_number(path, "occupied_thresh", doc["occupied_thresh"], low=0.0, high=1.0)
    free = _yaml_number(path, "free_thresh", doc["free_thresh"], low=0.0, high=1.0)
    if not free < occupied:
        raise FileFormatError(
            path,
            f"must be below occupied_thresh ({occupied}), got {free}",
            field="free_thresh",
        )
    mode = doc.get("mode", "trinary")
    if not isinstance(mode, str) or mode not in MODES:
        raise FileFormatError(
            path, f"must be one of {', '.join(MODES)}, got {checks.short(mode)}", field="mode"
        )

    image_path = Path(image)
    if not image_path.is_absolute():
        image_path = path.parent / image_path
    try:
        checks.regular_file(image_path)
    except FileFormatError as e:
        raise FileFormatError(path, f"image file {image_path}: {e.reason}", field="image") from e
    pixels = _read_image(image_path, max_cells, max_bytes)
    p = _decode(pixels, mode, negate, occupied, free)
    rows, cols = pixels.shape
    spec = GridSpec(resolution, x_m, y_m, yaw_rad, rows=rows, cols=cols)
    return OccupancyGrid(np.flipud(p), spec)


def _yaml_number(
    path: Path, field: str, value: Any, *, low: float | None = None, high: float | None = None
) -> float:
    if isinstance(value, str) and len(value) < 400 and _NUMBER.fullmatch(value.strip()):
        value = float(value)
    if not isinstance(value, (int, float)):
        raise FileFormatError(path, f"must be a number, got {checks.short(value)}", field=field)
    try:
        return checks.real(value, field, low=low, high=high)
    except checks.NumberError as e:
        raise FileFormatError(path, e.reason, field=field) from None


def _write_yaml_map(
    grid: OccupancyGrid,
    path: Path,
    mode: str | None,
    image: str | os.PathLike[str] | None,
    occupied_thresh: float | None,
    free_thresh: float | None,
    negate: Any,
) -> None:
    if grid.spec.cells == 0:
        raise InvalidInputError("write_map: a map_server image needs at least one cell")
    if mode is None:
        mode = "trinary" if grid.is_trinary else "scale"
    if mode not in MODES:
        raise InvalidInputError(
            f"write_map: mode must be one of {', '.join(MODES)}, got {checks.short(mode)}"
        )
    if not (isinstance(negate, (bool, np.bool_)) or (isinstance(negate, int) and negate in (0, 1))):
        raise InvalidInputError(f"write_map: negate must be a bool, got {checks.short(negate)}")
    negate = bool(negate)
    if mode == "raw" and negate:
        raise InvalidInputError(
            "write_map: negate is not allowed in raw mode (ROS 1 applies it, nav2 ignores it)"
        )
    default_occupied, default_free = (
        (1.0, 0.0) if mode == "scale" else (_SAVER_OCCUPIED_THRESH, _SAVER_FREE_THRESH)
    )
    occupied = _option_threshold("occupied_thresh", occupied_thresh, default_occupied)
    free = _option_threshold("free_thresh", free_thresh, default_free)
    if not free < occupied:
        raise InvalidInputError(
            f"write_map: free_thresh ({free}) must be below occupied_thresh ({occupied})"
        )
    image_name = (
        Path(image)
        if image is not None
        else Path(path.stem + (".png" if mode == "scale" else ".pgm"))
    )
    image_suffix = image_name.suffix.lower()
    if image_suffix not in (".pgm", ".png"):
        raise InvalidInputError(f"write_map: image must be a .pgm or .png file, got {image_name}")
    if mode == "scale" and image_suffix != ".png":
        raise InvalidInputError(
            "write_map: scale mode marks unknown cells transparent, which needs a .png image, "
            f"got {image_name}"
        )
    image_path = image_name if image_name.is_absolute() else path.parent / image_name

    p = np.flipud(grid.data)
    alpha = None
    if mode == "trinary":
        grey = _trinary_pixels(p, negate, occupied, free)
    elif mode == "scale":
        grey, alpha = _scale_pixels(p, negate, occupied, free)
    else:
        grey = _raw_pixels(p)

    spec = grid.spec
    text = "".join(
        f"{key}: {value}\n"
        for key, value in (
            ("image", _yaml_string(image_name.as_posix())),
            ("mode", mode),
            ("resolution", _yaml_float(spec.resolution_m)),
            ("origin", f"[{', '.join(_yaml_float(v) for v in spec.origin)}]"),
            ("negate", int(negate)),
            ("occupied_thresh", _yaml_float(occupied)),
            ("free_thresh", _yaml_float(free)),
        )
    )
    try:
        if image_suffix == ".pgm":
            header = f"P5\n# CREATOR: mapbench\n{grey.shape[1]} {grey.shape[0]}\n255\n"
            image_path.write_bytes(header.encode("ascii") + grey.tobytes())
        else:
            pixels = grey if alpha is None else np.dstack((grey, alpha))
            Image.fromarray(pixels).save(image_path, format="PNG")
        path.write_text(text, encoding="utf-8")
    except OSError as e:
        raise FileFormatError(
            e.filename or path, f"cannot write: {checks.clip(e.strerror or e)}"
        ) from e


def _option_threshold(name: str, value: float | None, default: float) -> float:
    if value is None:
        return default
    if isinstance(value, bool) or not isinstance(value, (int, float, np.number)):
        raise InvalidInputError(f"write_map: {name} must be a number, got {checks.short(value)}")
    if not 0.0 <= value <= 1.0:
        raise InvalidInputError(f"write_map: {name} must be in [0, 1], got {checks.short(value)}")
    return float(value)


def _trinary_pixels(
    p: NDArray[np.float32], negate: bool, occupied: float, free: float
) -> NDArray[np.uint8]:
    """Pixels for cells thresholded at 0.5: map_saver's 0 / 254 / 205 when they read back
    right under these thresholds, else the nearest pixel value that does."""
    table = _occupancy_table(255, "trinary", negate, occupied, free)
    out = np.empty(p.shape, np.uint8)
    for value, preferred, name, cells in (
        (1.0, 0, "occupied", p > UNKNOWN),
        (0.0, 254, "free", p < UNKNOWN),
        (UNKNOWN, 205, "unknown", p == UNKNOWN),
    ):
        if not cells.any():
            continue
        candidates = np.flatnonzero(table == value)
        if candidates.size == 0:
            raise InvalidInputError(
                f"write_map: with occupied_thresh={occupied} and free_thresh={free}, no 8-bit "
                f"pixel reads back as {name} in trinary mode"
            )
        if negate:
            preferred = 255 - preferred
        out[cells] = candidates[np.argmin(np.abs(candidates - preferred))]
    return out


def _scale_pixels(
    p: NDArray[np.float32], negate: bool, occupied: float, free: float
) -> tuple[NDArray[np.uint8], NDArray[np.uint8]]:
    unknown = p == UNKNOWN
    grey = _nearest_level(_occupancy_table(255, "scale", negate, occupied, free), p)
    # 0 and 1 as black and white (any pixel past a threshold would read back the same).
    black, white = (255, 0) if negate else (0, 255)
    grey[p == 1.0] = black
    grey[p == 0.0] = white
    grey[unknown] = 50 if negate else 205
    alpha = np.where(unknown, 0, 255).astype(np.uint8)
    return grey, alpha


def _raw_pixels(p: NDArray[np.float32]) -> NDArray[np.uint8]:
    table = _occupancy_table(255, "raw", False, _SAVER_OCCUPIED_THRESH, _SAVER_FREE_THRESH)
    grey = _nearest_level(table[:101], p)
    grey[p == UNKNOWN] = 255
    return grey


def _nearest_level(table: NDArray[np.float32], p: NDArray[np.float32]) -> NDArray[np.uint8]:
    """For each p, the pixel value whose table entry is nearest (equal, where one is)."""
    order = np.argsort(table, kind="stable")
    levels = table[order]
    i = np.clip(np.searchsorted(levels, p), 1, levels.size - 1)
    below, above = levels[i - 1], levels[i]
    pick = np.where(p - below <= above - p, i - 1, i)
    return order[pick].astype(np.uint8)


def _yaml_float(value: float) -> str:
    """Shortest text that reads back as exactly ``value``, with the dot PyYAML needs to read
    ``1e-05`` as a float."""
    text = repr(float(value))
    if "e" in text and "." not in text:
        mantissa, exponent = text.split("e")
        text = f"{mantissa}.0e{exponent}"
    return text


def _yaml_string(text: str) -> str:
    if re.fullmatch(r"[\w][\w./-]*", text) and yaml.safe_load(text) == text:
        return text
    return json.dumps(text)  # a JSON string is a double-quoted YAML scalar


# --- .npz ------------------------------------------------------------------------------------


# zipfile raises NotImplementedError for unsupported compression or versions and RuntimeError
# for encrypted members; NumPy's .npy header parser tokenize.TokenError and SyntaxError for a
# header that is not a Python literal.
_NPZ_ERRORS = (
    tokenize.TokenError,
    SyntaxError,
    OSError,
    ValueError,
    EOFError,
    zipfile.BadZipFile,
    zlib.error,
    NotImplementedError,
    RuntimeError,
)


def _read_npz(path: Path, max_cells: int, max_bytes: int) -> OccupancyGrid:
    checks.regular_file(path)
    try:
        handle = open(path, "rb")  # noqa: SIM115 - closed below on every path
    except OSError as e:
        raise FileFormatError(path, f"cannot read: {checks.clip(e.strerror or e)}") from e
    # np.load is given the open file, not the path, so that the file is closed even when numpy
    # fails half-way through a corrupt archive.
    with handle:
        try:
            npz = np.load(handle, allow_pickle=False)
        except _NPZ_ERRORS as e:
            raise FileFormatError(path, "not a .npz archive (a zip file of .npy arrays)") from e
        if not isinstance(npz, np.lib.npyio.NpzFile):
            raise FileFormatError(path, "not a .npz archive (it holds a single .npy array)")
        return _read_npz_archive(npz, path, max_cells, max_bytes)


def _read_npz_archive(npz: Any, path: Path, max_cells: int, max_bytes: int) -> OccupancyGrid:
    with npz:
        missing = [key for key in _NPZ_KEYS if key not in npz.files]
        if missing:
            raise FileFormatError(
                path,
                f"missing; a mapbench .npz map holds the keys {', '.join(_NPZ_KEYS)}",
                field=missing[0],
            )
        _check_small(npz, path, "format")
        fmt = _npz_array(npz, path, "format")
        if fmt.shape != () or fmt.dtype.kind != "U" or str(fmt[()]) != NPZ_FORMAT:
            raise FileFormatError(
                path, f"must be the string {NPZ_FORMAT!r}, got {checks.short(fmt)}", field="format"
            )

        shape, dtype = _npz_header(npz, path, "occupancy")
        if len(shape) != 2:
            raise FileFormatError(
                path, f"must be a 2-D (rows, cols) array, got shape {shape}", field="occupancy"
            )
        if dtype.kind != "f":
            raise FileFormatError(
                path, f"must hold float32 probabilities, got dtype {dtype}", field="occupancy"
            )
        _check_size(path, "occupancy", shape[0], shape[1], max_cells)
        cost = shape[0] * shape[1] * (2 * dtype.itemsize + _WORK_BYTES_PER_CELL)
        _check_bytes(path, "occupancy", cost, max_bytes)
        occupancy = _npz_array(npz, path, "occupancy")

        _check_small(npz, path, "resolution_m")
        resolution = _npz_array(npz, path, "resolution_m")
        if resolution.shape != () or resolution.dtype.kind not in "fiu":
            raise FileFormatError(
                path, f"must be a number, got {checks.short(resolution)}", field="resolution_m"
            )
        resolution_m = _npz_number(
            path, "resolution_m", resolution[()], MIN_RESOLUTION_M, MAX_RESOLUTION_M
        )
        _check_small(npz, path, "origin")
        origin = _npz_array(npz, path, "origin")
        if origin.shape != (3,) or origin.dtype.kind not in "fiu":
            raise FileFormatError(
                path,
                f"must be 3 numbers (x_m, y_m, yaw_rad), got {checks.short(origin)}",
                field="origin",
            )
        xyt = [
            _npz_number(path, "origin", v, -limit, limit)
            for v, limit in zip(
                origin.tolist(), (MAX_COORDINATE_M, MAX_COORDINATE_M, MAX_YAW_RAD), strict=True
            )
        ]

    spec = GridSpec(resolution_m, *xyt, rows=shape[0], cols=shape[1])
    try:
        return OccupancyGrid(occupancy, spec)
    except InvalidInputError as e:
        raise FileFormatError(path, checks.clip(e), field="occupancy") from e


def _npz_number(path: Path, field: str, value: Any, low: float, high: float) -> float:
    try:
        return checks.real(value, field, low=low, high=high)
    except checks.NumberError as e:
        raise FileFormatError(path, e.reason, field=field) from None


def _npz_array(npz: Any, path: Path, key: str) -> NDArray[Any]:
    try:
        return np.asarray(npz[key])
    except _NPZ_ERRORS as e:
        raise FileFormatError(path, f"cannot load: {checks.clip(e)}", field=key) from e


def _check_small(npz: Any, path: Path, key: str) -> None:
    """Refuses, from its header and before loading it, a metadata entry far larger than any
    valid one (a few numbers or a short string); the exact checks follow once it is loaded."""
    shape, dtype = _npz_header(npz, path, key)
    if math.prod(shape) * dtype.itemsize > 4096:
        raise FileFormatError(path, f"too large: shape {shape}, dtype {dtype}", field=key)


def _npz_header(npz: Any, path: Path, key: str) -> tuple[tuple[int, ...], np.dtype[Any]]:
    """Shape and dtype of an array in the archive, read from its .npy header only."""
    name = f"{key}.npy" if f"{key}.npy" in npz.zip.namelist() else key
    try:
        with npz.zip.open(name) as f:
            version = np.lib.format.read_magic(f)
            if version == (1, 0):
                shape, _, dtype = np.lib.format.read_array_header_1_0(f)
            else:
                shape, _, dtype = np.lib.format.read_array_header_2_0(f)
    except _NPZ_ERRORS as e:
        raise FileFormatError(path, f"cannot load: {checks.clip(e)}", field=key) from e
    return shape, dtype


def _write_npz(grid: OccupancyGrid, path: Path) -> None:
    spec = grid.spec
    try:
        with open(path, "wb") as f:
            np.savez_compressed(
                f,
                format=np.array(NPZ_FORMAT),
                occupancy=grid.data,
                resolution_m=np.float64(spec.resolution_m),
                origin=np.array(spec.origin, np.float64),
            )
    except OSError as e:
        raise FileFormatError(path, f"cannot write: {checks.clip(e.strerror or e)}") from e
