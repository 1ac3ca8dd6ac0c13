"""Fuzzing the map readers (DESIGN.md section 11: "Parsers are fuzzed").

The one property, for any bytes on disk: :func:`mapbench.read_map` returns an
:class:`~mapbench.OccupancyGrid` whose cells are finite probabilities in [0, 1] of the spec's
shape, or raises :class:`~mapbench.FileFormatError` naming the file at fault. Nothing else may
escape: no ``ValueError``, ``struct.error``, Pillow or NumPy error, ``MemoryError``.

Each example writes its files into a fresh folder under ``tmp_path``, so no example sees another's
files.
"""

from __future__ import annotations

import gc
import io
import tempfile
import time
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

from mapbench import FileFormatError, OccupancyGrid, read_map

FUZZ = settings(
    max_examples=150,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)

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
        doc = yaml.safe_load(yaml_path.read_bytes())
    except yaml.YAMLError:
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
    start = time.perf_counter()
    try:
        with pytest.raises(FileFormatError, match="60000") as info:
            read_map(path)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert time.perf_counter() - start < 1.0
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
