"""Fuzzing the map readers (DESIGN.md section 11: "Parsers are fuzzed").

The one property, for any bytes on disk: :func:`mapbench.read_map` returns an
:class:`~mapbench.OccupancyGrid` whose cells are finite probabilities in [0, 1] of the spec's
shape, or raises :class:`~mapbench.FileFormatError` naming the file at fault, in a message of
bounded length. Nothing else may escape: no ``ValueError``, ``struct.error``, Pillow or NumPy
error, ``MemoryError``. With a ``max_bytes`` cap, what a read allocates (as tracemalloc sees
NumPy's arrays) stays within it, whatever size the file's header claims.

The kernels and :class:`~mapbench.GridSpec` have the same property for hostile numbers (huge
integers, subnormals, overflowing quotients, ragged lists): a result, or one
:class:`~mapbench.errors.MapbenchError`. The coverage-guided fuzzing of the same readers is
``fuzz/run.sh`` (atheris).

Each example writes its files into a fresh folder under ``tmp_path``, so no example sees another's
files.
"""

from __future__ import annotations

import contextlib
import gc
import io
import math
import tempfile
import tracemalloc
import warnings
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays, scalar_dtypes
from PIL import Image

from mapbench import FileFormatError, GridSpec, OccupancyGrid, kernels, read_map
from mapbench.errors import MapbenchError
from mapbench.mapfiles import read_pgm

FUZZ = settings(
    max_examples=150,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
# The property tests of issue 16's classes, each example dearer (tracemalloc, big headers).
FUZZ_FEW = settings(FUZZ, max_examples=60)

# A map_server YAML that reads, with a 3 x 2 PGM beside it (values chosen by the tests).
VALID_FIELDS: dict[str, object] = {
    "image": "map.pgm",
    "mode": "trinary",
    "resolution": 0.05,
    "origin": [1.0, -2.0, 0.5],
    "negate": 0,
    "occupied_thresh": 0.65,
    "free_thresh": 0.196,
}
VALID_PGM = b"P5\n3 2\n255\n" + bytes([0, 255, 205, 254, 100, 50])


def fresh_folder(tmp_path: Path) -> Path:
    return Path(tempfile.mkdtemp(dir=tmp_path))


def image_path(yaml_path: Path) -> Path | None:
    """Where the reader looks for the image of ``yaml_path``, if its YAML names one."""
    try:
        doc = yaml.load(
            yaml_path.read_bytes(),
            Loader=yaml.CSafeLoader if yaml.__with_libyaml__ else yaml.SafeLoader,
        )
    except (yaml.YAMLError, ValueError, OverflowError):
        return None
    image = doc.get("image") if isinstance(doc, dict) else None
    if not isinstance(image, str) or not image:
        return None
    return Path(image) if Path(image).is_absolute() else yaml_path.parent / image


def check_read(path: Path) -> OccupancyGrid | None:
    """The property: a valid grid, or a FileFormatError naming ``path`` or its image. Every
    warning stays an error, and a file left open is collected as a ResourceWarning error."""
    message = None
    try:
        grid = read_map(path)
    except FileFormatError as e:
        message = str(e)
    finally:
        gc.collect()
    if message is not None:
        # Messages are bounded whatever the file holds (never the repr of an unbounded value).
        assert len(message) < 1000, f"a message of {len(message)} characters"
        named = [str(path)]
        if path.suffix == ".yaml":
            image = image_path(path)
            named += [str(image)] if image is not None else []
        assert any(name in message for name in named), f"{message} names none of {named}"
        return None
    assert isinstance(grid, OccupancyGrid)
    data = grid.data
    assert data.dtype == np.float32
    assert data.shape == grid.spec.shape
    assert np.isfinite(data).all()
    assert ((data >= 0.0) & (data <= 1.0)).all()
    return grid


def write_yaml(folder: Path, fields: dict[str, object]) -> Path:
    path = folder / "map.yaml"
    path.write_text(yaml.safe_dump(fields), encoding="utf-8")
    return path


# --- byte mutations --------------------------------------------------------------------------

mutations = st.lists(
    st.tuples(
        st.sampled_from(["insert", "delete", "replace"]),
        st.integers(0, 1 << 16),
        st.binary(min_size=1, max_size=4),
    ),
    max_size=6,
)


def mutate(data: bytes, edits: list[tuple[str, int, bytes]]) -> bytes:
    buf = bytearray(data)
    for op, where, chunk in edits:
        i = where % (len(buf) + 1)
        if op == "insert":
            buf[i:i] = chunk
        elif op == "delete":
            del buf[i : i + len(chunk)]
        else:
            buf[i : i + len(chunk)] = chunk
    return bytes(buf)


# --- PGM -------------------------------------------------------------------------------------

separators = st.sampled_from(
    [b" ", b"\n", b"\t", b"\r\n", b"   ", b"\n# a comment\n", b"#x\n", b" #y\r", b"", b"\x00"]
)
dimension = st.one_of(
    st.integers(0, 12).map(lambda n: str(n).encode()),
    st.integers(-3, 10**25).map(lambda n: str(n).encode()),
    st.binary(max_size=4),
)
maxval = st.one_of(
    st.sampled_from([1, 15, 255, 256, 1023, 65535]),
    st.integers(-2, 70000),
).map(lambda n: str(n).encode())


@st.composite
def pgm_files(draw: st.DrawFn) -> bytes:
    """A PGM with a valid or mutated header and a random body."""
    magic = draw(
        st.sampled_from([b"P5", b"P2", b"P5", b"P2", b"P6", b"P1"]) | st.binary(max_size=3)
    )
    header = magic
    for field in (dimension, dimension, maxval):
        header += draw(separators) + draw(field)
    header += draw(st.sampled_from([b"\n", b" ", b"\r", b""]))
    if draw(st.booleans()):
        body = draw(st.binary(max_size=400))
    else:
        tokens = st.integers(0, 70000).map(lambda n: str(n).encode()) | st.binary(max_size=3)
        body = b" ".join(draw(st.lists(tokens, max_size=150)))
    return mutate(header + body, draw(mutations))


@st.composite
def valid_pgms(draw: st.DrawFn) -> tuple[bytes, bool]:
    """A well-formed PGM, possibly mutated; True if it was left intact."""
    rows, cols = draw(st.integers(1, 8)), draw(st.integers(1, 8))
    top = draw(st.sampled_from([1, 100, 255, 256, 65535]))
    samples = draw(arrays(np.int64, (rows, cols), elements=st.integers(0, top)))
    if draw(st.booleans()):
        dtype = ">u2" if top > 255 else "u1"
        data = f"P5\n{cols} {rows}\n{top}\n".encode() + samples.astype(dtype).tobytes()
    else:
        lines = "\n".join(" ".join(str(v) for v in row) for row in samples)
        data = f"P2\n# fuzz\n{cols} {rows}\n{top}\n{lines}\n".encode()
    edits = draw(mutations)
    return mutate(data, edits), not edits


@FUZZ
@given(pgm=pgm_files())
def test_random_pgm_beside_a_valid_yaml(tmp_path: Path, pgm: bytes) -> None:
    folder = fresh_folder(tmp_path)
    (folder / "map.pgm").write_bytes(pgm)
    check_read(write_yaml(folder, VALID_FIELDS))


@FUZZ
@given(pgm=valid_pgms(), mode=st.sampled_from(["trinary", "scale", "raw"]))
def test_mutated_valid_pgm(tmp_path: Path, pgm: tuple[bytes, bool], mode: str) -> None:
    data, intact = pgm
    folder = fresh_folder(tmp_path)
    (folder / "map.pgm").write_bytes(data)
    grid = check_read(write_yaml(folder, {**VALID_FIELDS, "mode": mode}))
    if intact:
        assert grid is not None


# --- YAML ------------------------------------------------------------------------------------

MISSING = object()

weird_values = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**6), 10**6),
    st.integers(min_value=2**63, max_value=10**400),
    st.integers(min_value=-(10**400), max_value=-(2**63)),
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(max_value=-1e-300),
    st.just(float("nan")),
    st.text(max_size=12),
    st.from_regex(r"[-+]?(\d{0,3}\.?\d{0,3})([eE][-+]?\d{1,4})?", fullmatch=True),
    st.sampled_from(["map.pgm", "trinary", "scale", "raw", "", ".", "..", "/", "map.png"]),
    st.lists(st.floats() | st.integers() | st.text(max_size=3) | st.none(), max_size=4),
    st.dictionaries(st.text(max_size=3), st.integers(), max_size=2),
)


@st.composite
def yaml_fields(draw: st.DrawFn) -> tuple[dict[str, object], bool]:
    """map_server fields, each valid, replaced by a random value, or left out; True if all
    are the valid ones."""
    fields: dict[str, object] = {}
    intact = True
    for key, good in VALID_FIELDS.items():
        choice = draw(st.sampled_from(["keep", "keep", "weird", "missing"]))
        if choice == "keep":
            fields[key] = good
            continue
        intact = False
        if choice == "weird":
            fields[key] = draw(weird_values)
    extra = draw(st.dictionaries(st.text(max_size=8), weird_values, max_size=2))
    for key, value in extra.items():
        if key not in fields and key not in VALID_FIELDS:
            fields[key] = value
    return fields, intact


@FUZZ
@given(fields=yaml_fields())
def test_random_yaml_fields(tmp_path: Path, fields: tuple[dict[str, object], bool]) -> None:
    doc, intact = fields
    folder = fresh_folder(tmp_path)
    (folder / "map.pgm").write_bytes(VALID_PGM)
    grid = check_read(write_yaml(folder, doc))
    if intact:
        assert grid is not None


@FUZZ
@given(
    edits=st.lists(
        st.tuples(
            st.sampled_from(["insert", "delete", "replace"]),
            st.integers(0, 1000),
            st.text(min_size=1, max_size=4),
        ),
        min_size=1,
        max_size=6,
    )
)
def test_mutated_yaml_text(tmp_path: Path, edits: list[tuple[str, int, str]]) -> None:
    folder = fresh_folder(tmp_path)
    (folder / "map.pgm").write_bytes(VALID_PGM)
    text = yaml.safe_dump(VALID_FIELDS)
    for op, where, chunk in edits:
        i = where % (len(text) + 1)
        if op == "insert":
            text = text[:i] + chunk + text[i:]
        elif op == "delete":
            text = text[:i] + text[i + len(chunk) :]
        else:
            text = text[:i] + chunk + text[i + len(chunk) :]
    path = folder / "map.yaml"
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    check_read(path)


# --- PNG and other images decoded by Pillow --------------------------------------------------

MAGIC = [
    b"",
    b"\x89PNG\r\n\x1a\n",
    b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR",
    b"GIF89a",
    b"GIF87a",
    b"BM",
    b"II*\x00",
    b"MM\x00*",
    b"\xff\xd8\xff",
    b"P5\n",
    b"P6\n",
    b"RIFF\x00\x00\x00\x00WEBP",
    b"\x00\x00\x01\x00",
    b"8BPS",
    b"qoif",
    b"DDS ",
    b"\x0a\x05\x01\x08",
]


@FUZZ
@given(magic=st.sampled_from(MAGIC), body=st.binary(max_size=300))
def test_random_bytes_as_png(tmp_path: Path, magic: bytes, body: bytes) -> None:
    folder = fresh_folder(tmp_path)
    (folder / "map.png").write_bytes(magic + body)
    check_read(write_yaml(folder, {**VALID_FIELDS, "image": "map.png"}))


@st.composite
def encoded_images(draw: st.DrawFn) -> tuple[bytes, bool]:
    """A small image in a random mode and format, possibly mutated; True if left intact in a
    mode the reader takes (all but 32-bit float)."""
    mode = draw(st.sampled_from(["1", "L", "LA", "P", "RGB", "RGBA", "I;16", "I", "F"]))
    fmt = draw(st.sampled_from(["PNG", "BMP", "TIFF", "GIF"]))
    rows, cols = draw(st.integers(1, 6)), draw(st.integers(1, 6))
    pixels = draw(arrays(np.uint8, (rows, cols, 4)))
    im = Image.fromarray(pixels, "RGBA").convert(mode if mode not in ("I;16", "I", "F") else "L")
    if mode in ("I;16", "I", "F"):
        im = im.convert("I" if mode != "F" else "F")
        if mode == "I;16":
            im = Image.fromarray(np.asarray(im).astype(np.uint16))
    buf = io.BytesIO()
    try:
        im.save(buf, format=fmt)
    except (OSError, ValueError, KeyError):
        buf = io.BytesIO()
        im.convert("L").save(buf, format=fmt)
    edits = draw(mutations)
    return mutate(buf.getvalue(), edits), not edits and mode != "F"


@FUZZ
@given(image=encoded_images(), mode=st.sampled_from(["trinary", "scale", "raw"]))
def test_mutated_images(tmp_path: Path, image: tuple[bytes, bool], mode: str) -> None:
    data, readable = image
    folder = fresh_folder(tmp_path)
    (folder / "map.png").write_bytes(data)
    grid = check_read(write_yaml(folder, {**VALID_FIELDS, "image": "map.png", "mode": mode}))
    if readable:
        assert grid is not None


# --- .npz ------------------------------------------------------------------------------------

npz_arrays = st.one_of(
    arrays(
        scalar_dtypes(),
        st.sampled_from([(), (0,), (3,), (2, 3), (1, 0), (0, 0), (2, 2, 2), (4,)]),
    ),
    arrays(np.float32, (3, 4), elements=st.floats(0, 1, width=32)),
    arrays(np.float64, (2, 5)),
    st.sampled_from(
        [
            np.array("mapbench-grid-1"),
            np.array(["mapbench-grid-1"]),
            np.array(b"mapbench-grid-1"),
            np.array(0.05),
            np.array(-0.05),
            np.array(np.nan),
            np.array([0.0, 0.0, 0.0]),
            np.array([0.0, np.inf, 0.0]),
            np.zeros((2, 3), np.float16),
            np.full((2, 3), 0.5, np.float32),
            np.array([1 << 62], np.int64),
        ]
    ),
)
VALID_NPZ: dict[str, Any] = {
    "format": np.array("mapbench-grid-1"),
    "occupancy": np.full((2, 3), 0.5, np.float32),
    "resolution_m": np.float64(0.05),
    "origin": np.zeros(3),
}


@st.composite
def npz_contents(draw: st.DrawFn) -> tuple[dict[str, Any], bool]:
    content: dict[str, Any] = {}
    intact = True
    for key, good in VALID_NPZ.items():
        choice = draw(st.sampled_from(["keep", "keep", "random", "missing"]))
        if choice == "keep":
            content[key] = good
            continue
        intact = False
        if choice == "random":
            content[key] = draw(npz_arrays)
    names = st.sampled_from(["format", "occupancy", "x", "origin.npy", "a/b"]) | st.text(
        st.characters(codec="ascii", exclude_characters="\x00"), min_size=1, max_size=6
    )
    for key, value in draw(st.dictionaries(names, npz_arrays, max_size=3)).items():
        if key not in content and key not in VALID_NPZ:
            content[key] = value
            intact = False
    return content, intact


@FUZZ
@given(
    npz=npz_contents(),
    compressed=st.booleans(),
    edits=st.lists(
        st.tuples(
            st.sampled_from(["insert", "delete", "replace"]),
            st.integers(0, 1 << 16),
            st.binary(min_size=1, max_size=4),
        ),
        max_size=3,
    ),
)
def test_random_npz(
    tmp_path: Path,
    npz: tuple[dict[str, Any], bool],
    compressed: bool,
    edits: list[tuple[str, int, bytes]],
) -> None:
    content, intact = npz
    folder = fresh_folder(tmp_path)
    buf = io.BytesIO()
    (np.savez_compressed if compressed else np.savez)(buf, **content)
    path = folder / "map.npz"
    path.write_bytes(mutate(buf.getvalue(), edits))
    grid = check_read(path)
    if intact and not edits:
        assert grid is not None


@FUZZ
@given(body=st.binary(max_size=300), as_zip=st.booleans())
def test_random_bytes_as_npz(tmp_path: Path, body: bytes, as_zip: bool) -> None:
    path = fresh_folder(tmp_path) / "map.npz"
    if as_zip:
        with zipfile.ZipFile(path, "w") as z:
            z.writestr("occupancy.npy", body)
            z.writestr("format.npy", body[::-1])
    else:
        path.write_bytes(body)
    check_read(path)


# --- targeted cases --------------------------------------------------------------------------


def test_huge_pgm_header_with_tiny_body_is_refused_fast(tmp_path: Path) -> None:
    (tmp_path / "map.pgm").write_bytes(b"P5\n60000 60000\n255\n" + bytes(10))
    path = write_yaml(tmp_path, VALID_FIELDS)
    tracemalloc.start()
    try:
        with pytest.raises(FileFormatError, match="60000") as info:
            read_map(path)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    # "Fast" is shown by memory, not by a wall-clock bound (the machine is shared).
    assert peak < 1 << 20  # 1 MiB: nothing of the 3.6 G cells was allocated
    assert str(tmp_path / "map.pgm") in str(info.value)


def test_huge_pgm_under_the_cell_limit_with_tiny_body_is_refused_fast(tmp_path: Path) -> None:
    # 16000 x 16000 = 256 M cells passes max_cells; the data length check must come first.
    (tmp_path / "map.pgm").write_bytes(b"P5\n16000 16000\n255\n" + bytes(10))
    path = write_yaml(tmp_path, VALID_FIELDS)
    tracemalloc.start()
    try:
        with pytest.raises(FileFormatError, match="shorter than the header"):
            read_map(path)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 1 << 20


def test_16_bit_pgm_with_an_odd_number_of_data_bytes(tmp_path: Path) -> None:
    # 3 x 2 samples of 2 bytes need 12 bytes; 11 is one short.
    (tmp_path / "map.pgm").write_bytes(b"P5\n3 2\n65535\n" + bytes(11))
    path = write_yaml(tmp_path, VALID_FIELDS)
    with pytest.raises(FileFormatError, match="expected 12 bytes") as info:
        read_map(path)
    assert str(tmp_path / "map.pgm") in str(info.value)


def test_16_bit_pgm_with_one_trailing_byte_reads(tmp_path: Path) -> None:
    # 13 bytes: the image's 12, then one byte beyond it, which Netpbm allows and the reader
    # ignores. Samples: 0 (occupied), 65535 (free), 32768 (occ 0.49999: unknown).
    samples = np.array([[0, 65535, 32768], [65535, 0, 0]], ">u2")
    (tmp_path / "map.pgm").write_bytes(b"P5\n3 2\n65535\n" + samples.tobytes() + b"\x07")
    grid = read_map(write_yaml(tmp_path, VALID_FIELDS))
    np.testing.assert_array_equal(grid.data, [[0.0, 1.0, 1.0], [1.0, 0.0, 0.5]])


def test_yaml_whose_image_is_a_directory(tmp_path: Path) -> None:
    (tmp_path / "map.pgm").mkdir()
    path = write_yaml(tmp_path, VALID_FIELDS)
    with pytest.raises(FileFormatError, match="image") as info:
        read_map(path)
    assert str(path) in str(info.value)


# --- known bugs ------------------------------------------------------------------------------


def central_directory_patched(data: bytes, offset: int, value: bytes) -> bytes:
    """``data`` (a zip file) with ``value`` written at ``offset`` into every central directory
    entry, the record zipfile reads a member's compression method and flags from."""
    buf = bytearray(data)
    start = buf.find(b"PK\x01\x02")
    while start != -1:
        buf[start + offset : start + offset + len(value)] = value
        start = buf.find(b"PK\x01\x02", start + 4)
    return bytes(buf)


def write_npz(path: Path, **content: Any) -> Path:
    buf = io.BytesIO()
    np.savez(buf, **{**VALID_NPZ, **content})
    path.write_bytes(buf.getvalue())
    return path


def test_pillow_warning_on_a_corrupt_image_is_a_file_format_error(tmp_path: Path) -> None:
    (tmp_path / "map.png").write_bytes(b"II*\x00\x00\x00\x00\x01")  # TIFF, IFD cut short
    path = write_yaml(tmp_path, {**VALID_FIELDS, "image": "map.png"})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(FileFormatError, match=r"map\.png"):
            read_map(path)


def test_float64_occupancy_beyond_float32_range(tmp_path: Path) -> None:
    path = write_npz(tmp_path / "map.npz", occupancy=np.array([[0.0, 1e300]]))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(FileFormatError, match="occupancy") as info:
            read_map(path)
    assert "non-finite" not in str(info.value)


def test_corrupt_zip_leaves_no_file_open(tmp_path: Path) -> None:
    path = tmp_path / "map.npz"
    path.write_bytes(b"PK\x03\x04" + bytes(26))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with pytest.raises(FileFormatError, match=r"not a \.npz archive"):
            read_map(path)
        gc.collect()
    assert not [w for w in caught if issubclass(w.category, ResourceWarning)]


@pytest.mark.parametrize(
    ("offset", "value"),
    [
        pytest.param(10, (99).to_bytes(2, "little"), id="compression-method-99"),
        pytest.param(8, (1).to_bytes(2, "little"), id="encrypted"),
        pytest.param(6, (64).to_bytes(2, "little"), id="zip-version-6.4"),
    ],
)
def test_npz_with_an_unsupported_zip_feature(tmp_path: Path, offset: int, value: bytes) -> None:
    path = write_npz(tmp_path / "map.npz")
    path.write_bytes(central_directory_patched(path.read_bytes(), offset, value))
    with warnings.catch_warnings():
        # np.load may leak the file here too (test_corrupt_zip_leaves_no_file_open); keep
        # only the error's type and text, and collect the file now rather than in a later test.
        warnings.filterwarnings("ignore", category=ResourceWarning)
        try:
            read_map(path)
        except Exception as e:
            error = (type(e), str(e))
        else:
            error = (type(None), "")
        gc.collect()
    assert error[0] is FileFormatError
    assert str(path) in error[1]


def test_npz_member_header_that_is_not_a_literal(tmp_path: Path) -> None:
    # Found by fuzz/fuzz_npz.py: NumPy's header filter runs tokenize, which raised TokenError.
    path = write_npz(tmp_path / "map.npz")
    head = b"{'descr': '<f4', 'shape': (2,\n"
    head += b" " * (63 - len(head) % 64) + b"\n"
    member = b"\x93NUMPY\x01\x00" + len(head).to_bytes(2, "little") + head
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        for key in ("format", "resolution_m", "origin"):
            with z.open(f"{key}.npy", "w") as f:
                np.lib.format.write_array(f, VALID_NPZ[key])
        z.writestr("occupancy.npy", member)
    path.write_bytes(buf.getvalue())
    with pytest.raises(FileFormatError, match="field 'occupancy': cannot load"):
        read_map(path)


def test_zip_error_quoting_a_long_member_name_is_cut(tmp_path: Path) -> None:
    # Found by fuzz/fuzz_npz.py: zipfile's "File name in directory 'format.npy' and header
    # b'...' differ" quotes the local header's name, which a file can make 64 KB long.
    import struct

    long_name = "x" * 5000
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        z.writestr(long_name, b"data")
        info = z.getinfo(long_name)
    local = buf.getvalue()[: info.header_offset + 30 + len(long_name) + 4]
    entries = b""
    for name, offset in ((b"format.npy", 0),):
        entries += (
            struct.pack(
                "<IHHHHHHIIIHHHHHII",
                0x02014B50,
                20,
                20,
                0,
                0,
                0,
                0,
                info.CRC,
                info.compress_size,
                info.file_size,
                len(name),
                0,
                0,
                0,
                0,
                0,
                offset,
            )
            + name
        )
    end = struct.pack("<IHHHHIIH", 0x06054B50, 0, 0, 1, 1, len(entries), len(local), 0)
    path = tmp_path / "map.npz"
    path.write_bytes(local + entries + end)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", category=ResourceWarning)
        with pytest.raises(FileFormatError) as err:
            read_map(path)
        gc.collect()
    assert len(str(err.value)) < 400


def test_deeply_nested_yaml(tmp_path: Path) -> None:
    (tmp_path / "map.pgm").write_bytes(VALID_PGM)
    path = write_yaml(tmp_path, VALID_FIELDS)
    path.write_text(path.read_text() + "extra: " + "[" * 50_000 + "]" * 50_000 + "\n")
    with pytest.raises(FileFormatError, match=r"map\.yaml"):
        read_map(path)


def test_yaml_whose_image_name_is_too_long(tmp_path: Path) -> None:
    path = write_yaml(tmp_path, {**VALID_FIELDS, "image": "a" * 5000 + ".pgm"})
    with pytest.raises(FileFormatError, match="image"):
        read_map(path)


def test_npz_with_a_huge_format_entry_is_refused_before_allocating(tmp_path: Path) -> None:
    path = tmp_path / "map.npz"
    with open(path, "wb") as f:
        np.savez_compressed(f, **{**VALID_NPZ, "format": np.zeros(16 << 20, np.uint8)})
    tracemalloc.start()
    try:
        with pytest.raises(FileFormatError, match="format"):
            read_map(path)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 4 << 20


# --- issue 16: hostile classes as strategies --------------------------------------------------

YAML_FIELDS = ["image", "resolution", "origin", "negate", "mode", "occupied_thresh", "free_thresh"]


@st.composite
def alias_bombs(draw: st.DrawFn) -> tuple[str, str]:
    """YAML anchors of ``width`` aliases of the one before, ``levels`` deep, and the alias to
    put in a field: up to 12^12 items once expanded, a few hundred bytes as text."""
    levels, width = draw(st.integers(2, 12)), draw(st.integers(2, 12))
    lines = [
        "a0: &a0 [" + ", ".join([draw(st.sampled_from(['"lol"', "1", "0.5", "[]"]))] * width) + "]"
    ]
    for i in range(1, levels):
        lines.append(f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * width) + "]")
    return "\n".join(lines) + "\n", f"*a{draw(st.integers(0, levels - 1))}"


scalars_text = st.one_of(
    st.integers(4300, 6000).map(lambda n: "9" * n),  # beyond Python's int() digit limit
    st.integers(4300, 6000).map(lambda n: "-0x" + "f" * n),
    st.integers(1, 400).map(lambda n: f"1.0e{n * 3}"),
    st.integers(1, 400).map(lambda n: f"1.0e-{n * 3}"),
    st.sampled_from([".inf", "-.inf", ".nan", "5e-324", "'1e999'", "2.0e308", "1.7e308", "0"]),
    st.sampled_from(["2026-99-99", "2001-12-14t21:59:43.10-05:00", "!!binary AAAA", "~"]),
    st.floats().map(repr),
)


@st.composite
def hostile_yaml(draw: st.DrawFn) -> str:
    """The valid map YAML with one field, or an extra key, replaced by an alias bomb, a number
    of thousands of digits or an extreme float; numbers also inside the origin list."""
    fields = {
        "image": "map.pgm",
        "resolution": "0.05",
        "origin": "[1.0, -2.0, 0.5]",
        "negate": "0",
        "occupied_thresh": "0.65",
        "free_thresh": "0.196",
    }
    prelude = ""
    target = draw(st.sampled_from([*YAML_FIELDS, "extra"]))
    if draw(st.booleans()):
        prelude, value = draw(alias_bombs())
    else:
        value = draw(scalars_text)
        if target == "origin" and draw(st.booleans()):
            slot = draw(st.integers(0, 2))
            parts = ["0.0", "0.0", "0.0"]
            parts[slot] = value
            value = "[" + ", ".join(parts) + "]"
    fields[target] = value
    return prelude + "".join(f"{k}: {v}\n" for k, v in fields.items())


@FUZZ_FEW
@given(text=hostile_yaml())
def test_hostile_yaml_values(tmp_path: Path, text: str) -> None:
    folder = fresh_folder(tmp_path)
    (folder / "map.pgm").write_bytes(VALID_PGM)
    path = folder / "map.yaml"
    path.write_text(text)
    tracemalloc.start()
    try:
        check_read(path)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 32 << 20  # an alias bomb is never expanded


def png_header_only(width: int, height: int, depth: int, colour: int, body: bytes) -> bytes:
    """A PNG whose IHDR claims ``width`` x ``height`` over a short zlib stream of ``body``."""
    import struct
    import zlib

    def chunk(kind: bytes, data: bytes) -> bytes:
        return (
            struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
        )

    ihdr = struct.pack(">IIBBBBB", width, height, depth, colour, 0, 0, 0)
    return (
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", ihdr)
        + chunk(b"IDAT", zlib.compress(body))
        + chunk(b"IEND", b"")
    )


MAX_BYTES = 1 << 20
# What a read may allocate beyond max_bytes whatever the image's size: the file's own bytes and
# the occupancy lookup table, one entry per possible channel sum (4 x 65535 + 1 for 16-bit
# RGBA, a few float64 temporaries of it).
SLACK = 8 << 20


@FUZZ_FEW
@given(
    width=st.integers(1, 1 << 16) | st.integers(1, (1 << 31) - 1),
    height=st.integers(1, 1 << 16) | st.integers(1, (1 << 31) - 1),
    depth_colour=st.sampled_from(
        [(1, 0), (8, 0), (16, 0), (8, 2), (8, 3), (8, 4), (8, 6), (16, 6)]
    ),
    body=st.binary(max_size=2000) | st.integers(0, 50_000).map(bytes),
)
def test_image_headers_of_any_size_stay_within_max_bytes(
    tmp_path: Path, width: int, height: int, depth_colour: tuple[int, int], body: bytes
) -> None:
    folder = fresh_folder(tmp_path)
    (folder / "map.png").write_bytes(png_header_only(width, height, *depth_colour, body))
    path = write_yaml(folder, {**VALID_FIELDS, "image": "map.png"})
    tracemalloc.start()
    try:
        with contextlib.suppress(FileFormatError):
            read_map(path, max_bytes=MAX_BYTES)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < MAX_BYTES + SLACK


@FUZZ_FEW
@given(
    rows=st.integers(0, 1 << 40),
    cols=st.integers(0, 1 << 40),
    dtype=st.sampled_from(["<f4", "<f8", "<f2", ">f8", "|u1", "<c16"]),
    body=st.integers(0, 20_000),
    magic=st.sampled_from(["P5", "P2"]),
)
def test_npz_and_pgm_headers_of_any_size_stay_within_max_bytes(
    tmp_path: Path, rows: int, cols: int, dtype: str, body: int, magic: str
) -> None:
    folder = fresh_folder(tmp_path)
    npz = folder / "map.npz"
    with zipfile.ZipFile(npz, "w", compression=zipfile.ZIP_DEFLATED) as z:
        for key in ("format", "resolution_m", "origin"):
            with z.open(f"{key}.npy", "w") as f:
                np.lib.format.write_array(f, VALID_NPZ[key])
        with z.open("occupancy.npy", "w") as f:
            header = {"descr": dtype, "fortran_order": False, "shape": (rows, cols)}
            np.lib.format.write_array_header_2_0(f, header)
            f.write(bytes(body))
    pgm = folder / "map.pgm"
    pgm.write_bytes(f"{magic}\n{cols} {rows}\n255\n".encode() + b"0 " * (body // 2))
    for read in (
        lambda: read_map(npz, max_bytes=MAX_BYTES),
        lambda: read_pgm(pgm, max_bytes=MAX_BYTES),
    ):
        tracemalloc.start()
        try:
            with contextlib.suppress(FileFormatError):
                read()
            _, peak = tracemalloc.get_traced_memory()
        finally:
            tracemalloc.stop()
        assert peak < MAX_BYTES + SLACK


# Numbers a caller can pass anywhere: huge integers, subnormals, overflowing floats, NaN,
# booleans, text, nested and ragged lists.
hostile_numbers = st.one_of(
    st.integers(),
    st.integers(min_value=2**63 - 2, max_value=2**64 + 2),
    st.integers(4000, 5000).map(lambda n: 10**n),
    st.floats(),
    st.floats(0, 1e-300),
    st.sampled_from([1e308, -1.7e308, 5e-324, True, "1", None, [1.0], [[1, 0], [1]], 2**70]),
)


def expect_result_or_mapbench_error(call: Any) -> Any:
    try:
        return call()
    except MapbenchError:
        return None


@settings(max_examples=300, deadline=None)
@given(
    resolution=hostile_numbers,
    x=hostile_numbers,
    yaw=hostile_numbers,
    rows=hostile_numbers,
    cols=st.integers(0, 4),
)
def test_gridspec_from_hostile_numbers(
    resolution: Any, x: Any, yaw: Any, rows: Any, cols: int
) -> None:
    spec = expect_result_or_mapbench_error(
        lambda: GridSpec(resolution, x, 0.0, yaw, rows=rows, cols=cols)
    )
    if spec is not None:
        # Whatever was accepted keeps the arithmetic of a grid finite.
        assert math.isfinite(spec.width_m * spec.height_m)
        assert math.isfinite(spec.resolution_m**2)
        u, v = spec.world_to_local(spec.origin_x_m + spec.width_m, spec.origin_y_m)
        assert math.isfinite(u) and math.isfinite(v)


ROOM = np.pad(np.ones((6, 6), bool), 1)


@settings(max_examples=300, deadline=None)
@given(value=hostile_numbers, which=st.integers(0, 9))
def test_kernels_take_hostile_numbers(value: Any, which: int) -> None:
    grid = OccupancyGrid(np.where(ROOM, 0.0, 1.0), GridSpec(0.1))
    calls = [
        lambda: kernels.distance_transform(ROOM, resolution_m=value),
        lambda: kernels.grid_distances(ROOM, [value]),
        lambda: kernels.grid_distances(ROOM, [9], resolution_m=value),
        lambda: kernels.grid_distances_to(ROOM, [9], [value]),
        lambda: kernels.seen_from(ROOM, ~ROOM, range_m=value),
        lambda: kernels.seen_from(ROOM, ~ROOM, range_m=1.0, resolution_m=value),
        lambda: kernels.cast_rays(grid, [(value, 0.3)], [0.0], max_range_m=1.0),
        lambda: kernels.cast_rays(grid, [(0.3, 0.3)], [0.0], max_range_m=value),
        lambda: kernels.voronoi_graph(ROOM, robot_radius_m=value),
        lambda: kernels.label(value),
    ]
    expect_result_or_mapbench_error(calls[which])
