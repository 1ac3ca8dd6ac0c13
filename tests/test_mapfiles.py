"""Map files: map_server YAML + PGM/PNG images, and .npz grids.

Fixtures are tiny files written by each test; pixel values in comments are worked out with
nav2's rules: shade = mean of the channels in [0, 1], occ = 1 - shade (shade if negate), and
with the thresholds 0.65 / 0.196 occ > 0.65 is occupied, occ < 0.196 free, else unknown.
"""

from __future__ import annotations

import os
import tempfile
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from PIL import Image

from conftest import real_map_yamls
from mapbench import mapfiles
from mapbench.errors import FileFormatError, InvalidInputError
from mapbench.grid import (
    MAX_COORDINATE_M,
    MAX_RESOLUTION_M,
    MAX_YAW_RAD,
    MIN_RESOLUTION_M,
    GridSpec,
    OccupancyGrid,
)
from mapbench.mapfiles import DEFAULT_MAX_CELLS, MAX_YAML_BYTES, read_map, read_pgm, write_map

DROP = object()  # a YAML field to leave out

# 3 columns x 2 rows. Top image row = top of the map = grid row 1.
P2_3X2 = """P2
# a comment in the header
3 2
255
0   255 205
254 100  50
"""


def write_yaml(folder: Path, image: str = "map.pgm", **fields: object) -> Path:
    doc = {
        "image": image,
        "mode": "trinary",
        "resolution": 0.05,
        "origin": [1.0, -2.0, 0.5],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
    }
    doc.update(fields)
    path = folder / "map.yaml"
    path.write_text(yaml.safe_dump({k: v for k, v in doc.items() if v is not DROP}))
    return path


def write_png(path: Path, pixels: np.ndarray | list[object]) -> Path:
    Image.fromarray(np.asarray(pixels, dtype=np.uint8)).save(path)
    return path


def p5(width: int, height: int, maxval: int, samples: list[int]) -> bytes:
    dtype = np.uint8 if maxval < 256 else ">u2"
    header = f"P5\n{width} {height}\n{maxval}\n".encode()
    return header + np.array(samples, dtype).tobytes()


def cells(path: Path) -> np.ndarray:
    return read_map(path).data


# --- reading pixels --------------------------------------------------------------------------


def test_trinary_p2_values_and_vertical_flip(tmp_path: Path) -> None:
    (tmp_path / "map.pgm").write_text(P2_3X2)
    grid = read_map(write_yaml(tmp_path))
    # top row    0 -> occ 1.0 occupied | 255 -> occ 0.0 free | 205 -> occ 0.196 unknown
    # bottom row 254 -> occ 0.004 free | 100 -> occ 0.608 unknown | 50 -> occ 0.804 occupied
    np.testing.assert_array_equal(grid.data, [[0.0, 0.5, 1.0], [1.0, 0.0, 0.5]])
    assert grid.spec == GridSpec(0.05, 1.0, -2.0, 0.5, rows=2, cols=3)
    assert grid.data.dtype == np.float32


def test_trinary_negate(tmp_path: Path) -> None:
    (tmp_path / "map.pgm").write_text(P2_3X2)
    # occ = v / 255: 0 -> free, 255 -> occupied, 205 -> 0.804 occupied,
    # 254 -> occupied, 100 -> 0.392 unknown, 50 -> 0.19608 >= 0.196 unknown
    np.testing.assert_array_equal(
        cells(write_yaml(tmp_path, negate=1)), [[1.0, 0.5, 0.5], [0.0, 1.0, 1.0]]
    )
    assert cells(write_yaml(tmp_path, negate=True)).tolist() == [[1, 0.5, 0.5], [0, 1, 1]]


def test_mode_defaults_to_trinary(tmp_path: Path) -> None:
    (tmp_path / "map.pgm").write_text(P2_3X2)
    np.testing.assert_array_equal(
        cells(write_yaml(tmp_path, mode=DROP)), [[0.0, 0.5, 1.0], [1.0, 0.0, 0.5]]
    )


def test_scale_keeps_the_probability_between_the_thresholds(tmp_path: Path) -> None:
    (tmp_path / "map.pgm").write_text("P2\n4 1\n255\n0 102 153 255\n")
    grid = read_map(write_yaml(tmp_path, mode="scale", occupied_thresh=0.8, free_thresh=0.2))
    # 0 -> occ 1 > 0.8: 1 | 102 -> occ 0.6: (0.6 - 0.2) / 0.6 = 2/3 | 153 -> occ 0.4: 1/3 | 0
    np.testing.assert_allclose(grid.data, [[1.0, 2 / 3, 1 / 3, 0.0]], rtol=1e-6)


def test_scale_not_fully_opaque_is_unknown(tmp_path: Path) -> None:
    # grey + alpha: (black, opaque), (black, alpha 254), (black, transparent), (white, opaque)
    write_png(tmp_path / "map.png", [[[0, 255], [0, 254], [0, 0], [255, 255]]])
    grid = read_map(
        write_yaml(tmp_path, image="map.png", mode="scale", occupied_thresh=1.0, free_thresh=0.0)
    )
    np.testing.assert_array_equal(grid.data, [[1.0, 0.5, 0.5, 0.0]])


@pytest.mark.parametrize("negate", [0, 1])
def test_raw_values_are_percent_and_ignore_negate(tmp_path: Path, negate: int) -> None:
    (tmp_path / "map.pgm").write_text("P2\n6 1\n255\n0 37 50 100 101 255\n")
    grid = read_map(write_yaml(tmp_path, mode="raw", negate=negate))
    # 0..100 are percentages; 101 and 255 are unknown
    np.testing.assert_allclose(grid.data, [[0.0, 0.37, 0.5, 1.0, 0.5, 0.5]], rtol=1e-7)


def test_16_bit_pgm(tmp_path: Path) -> None:
    (tmp_path / "map.pgm").write_bytes(p5(4, 1, 65535, [0, 9509, 32768, 65535]))
    # shade = v / 65535. Trinary: 0 occupied, 9509 -> occ 0.855 occupied,
    # 32768 -> occ 0.49999 unknown, 65535 free
    np.testing.assert_array_equal(cells(write_yaml(tmp_path)), [[1.0, 1.0, 0.5, 0.0]])
    # raw: round(255 * shade): 0, 37 (9509 = 37 * 257), 128 (unknown), 255 (unknown)
    np.testing.assert_allclose(
        cells(write_yaml(tmp_path, mode="raw")), [[0.0, 0.37, 0.5, 0.5]], rtol=1e-7
    )
    Image.fromarray(np.array([[0, 9509, 32768, 65535]], np.uint16)).save(tmp_path / "deep.png")
    np.testing.assert_array_equal(
        cells(write_yaml(tmp_path, image="deep.png")), [[1.0, 1.0, 0.5, 0.0]]
    )


def test_rgb_png_uses_the_mean_of_the_channels(tmp_path: Path) -> None:
    # black | red: shade 1/3, occ 0.667 | cyan: shade 2/3, occ 0.333 | white
    write_png(tmp_path / "map.png", [[[0, 0, 0], [255, 0, 0], [0, 255, 255], [255, 255, 255]]])
    np.testing.assert_array_equal(
        cells(write_yaml(tmp_path, image="map.png")), [[1.0, 1.0, 0.5, 0.0]]
    )
    scale = cells(
        write_yaml(tmp_path, image="map.png", mode="scale", occupied_thresh=1.0, free_thresh=0.0)
    )
    np.testing.assert_allclose(scale, [[1.0, 2 / 3, 1 / 3, 0.0]], rtol=1e-6)


def test_rgba_png_alpha_is_averaged_in_trinary_and_a_mask_in_scale(tmp_path: Path) -> None:
    # opaque white | transparent white | opaque black | transparent black
    white, clear_white, black, clear_black = [255] * 4, [255, 255, 255, 0], [0, 0, 0, 255], [0] * 4
    write_png(tmp_path / "map.png", [[white, clear_white, black, clear_black]])
    # trinary averages alpha in as a 4th channel: shades 1, 0.75, 0.25, 0 -> occ 0, 0.25, 0.75, 1
    np.testing.assert_array_equal(
        cells(write_yaml(tmp_path, image="map.png")), [[0.0, 0.5, 1.0, 1.0]]
    )
    scale = write_yaml(tmp_path, image="map.png", mode="scale", occupied_thresh=1.0, free_thresh=0)
    np.testing.assert_array_equal(cells(scale), [[0.0, 0.5, 1.0, 0.5]])


def test_one_bit_and_palette_png(tmp_path: Path) -> None:
    Image.fromarray(np.array([[True, False]])).save(tmp_path / "bits.png")  # white, black
    with Image.open(tmp_path / "bits.png") as image:
        assert image.mode == "1"
    np.testing.assert_array_equal(cells(write_yaml(tmp_path, image="bits.png")), [[0.0, 1.0]])

    palette = Image.new("P", (3, 1))
    palette.putdata([2, 0, 1])
    palette.putpalette([0, 0, 0, 255, 255, 255, 205, 205, 205])  # black, white, map grey
    palette.save(tmp_path / "palette.png")
    np.testing.assert_array_equal(
        cells(write_yaml(tmp_path, image="palette.png")), [[0.5, 1.0, 0.0]]
    )


def test_image_path_is_relative_to_the_yaml_folder_unless_absolute(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    (tmp_path / "images").mkdir()
    (tmp_path / "images" / "map.pgm").write_text(P2_3X2)
    monkeypatch.chdir(tmp_path / "images")  # not where the YAML is
    relative = read_map(write_yaml(tmp_path, image="images/map.pgm"))
    absolute = read_map(write_yaml(tmp_path, image=str(tmp_path / "images" / "map.pgm")))
    assert relative.same_cells(absolute)


def test_numbers_as_yaml_cpp_reads_them(tmp_path: Path) -> None:
    (tmp_path / "map.pgm").write_text(P2_3X2)
    path = tmp_path / "map.yaml"
    path.write_text(
        "image: map.pgm\nresolution: 5e-2\norigin: [0, 0, 0]\nnegate: false\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\n"
    )
    assert read_map(path).resolution_m == 0.05


# --- the PGM reader --------------------------------------------------------------------------


def test_pgm_header_comments_and_depths(tmp_path: Path) -> None:
    path = tmp_path / "a.pgm"
    path.write_bytes(b"P2 # plain\n# width, height\n2 # w\n1\n# max\n1000\n0 # first\n1000\n")
    samples, maxval = read_pgm(path)
    assert (samples.tolist(), samples.dtype, maxval) == ([[0, 1000]], np.uint16, 1000)
    path.write_bytes(b"P5\n# c\n2 1\n255\n\x00\xff")
    samples, maxval = read_pgm(path)
    assert (samples.tolist(), samples.dtype, maxval) == ([[0, 255]], np.uint8, 255)


@pytest.mark.parametrize("maxval", [255, 65535])
def test_pgm_reader_agrees_with_pillow(tmp_path: Path, maxval: int) -> None:
    rng = np.random.default_rng(7)
    samples = rng.integers(0, maxval, size=(13, 17), endpoint=True)
    path = tmp_path / "random.pgm"
    path.write_bytes(p5(17, 13, maxval, samples.ravel().tolist()))
    ours, _ = read_pgm(path)
    with Image.open(path) as image:
        np.testing.assert_array_equal(ours, np.asarray(image))
    np.testing.assert_array_equal(ours, samples)
    plain = tmp_path / "plain.pgm"
    rows = "\n".join(" ".join(map(str, row)) for row in samples)
    plain.write_text(f"P2\n17 13\n{maxval}\n{rows}\n")
    np.testing.assert_array_equal(read_pgm(plain)[0], samples)


@pytest.mark.parametrize(
    ("content", "match"),
    [
        (b"", "field 'magic': the file is empty"),
        (b"P6\n3 2\n255\n" + bytes(18), "field 'magic': not a greyscale PGM"),
        (b"BM\x00\x00", "field 'magic': not a greyscale PGM"),
        (b"P2\nthree 2\n255\n", "field 'width': must be a whole number > 0, got 'three'"),
        (b"P2\n0 2\n255\n", "field 'width': must be a whole number > 0, got '0'"),
        (b"P2\n3 -2\n255\n", "field 'height': must be a whole number > 0, got '-2'"),
        (b"P2\n3 2\n0\n", "field 'maxval': must be in 1..65535, got 0"),
        (b"P2\n3 2\n65536\n", "field 'maxval': must be in 1..65535, got 65536"),
        (b"P5\n3 2\n", "field 'maxval': the header ends before it"),
        (b"P5\n3 2\n255\n" + bytes(4), "expected 6 bytes .* found 4"),
        (b"P5\n3 2\n65535\n" + bytes(6), "expected 12 bytes .* found 6"),
        (b"P2\n3 2\n255\n1 2 3 4 5\n", "expected 6 sample values, found 5"),
        (b"P2\n3 2\n255\n1 2 x 4 5 6\n", "row 0, column 2\\) is 'x'"),
        (b"P2\n3 2\n255\n1 2 3 4 5 -6\n", "is '-6'"),
        (b"P2\n3 2\n100\n1 2 3 4 5 101\n", "sample 101 at image row 1, column 2 is above maxval"),
        (b"P5\n2 1\n15\n\x0f\x10", "sample 16 at image row 0, column 1 is above maxval 15"),
    ],
)
def test_bad_pgm_files(tmp_path: Path, content: bytes, match: str) -> None:
    path = tmp_path / "bad.pgm"
    path.write_bytes(content)
    with pytest.raises(FileFormatError, match=match) as err:
        read_pgm(path)
    assert str(err.value).startswith(f"{path}: ")


def test_bad_pgm_through_read_map_names_the_image(tmp_path: Path) -> None:
    (tmp_path / "map.pgm").write_bytes(b"P5\n3 2\n255\n\x00")
    with pytest.raises(FileFormatError, match="expected 6 bytes") as err:
        read_map(write_yaml(tmp_path))
    assert str(err.value).startswith(str(tmp_path / "map.pgm"))


# --- the cell limit --------------------------------------------------------------------------


def test_huge_pgm_header_is_refused_before_reading_the_data(tmp_path: Path) -> None:
    (tmp_path / "map.pgm").write_bytes(b"P5\n100000 100000\n255\n\x00\x00\x00")
    match = (
        "100000 rows x 100000 columns = 10000000000 cells, over the limit of max_cells=268435456"
    )
    with pytest.raises(FileFormatError, match=match) as err:
        read_map(write_yaml(tmp_path))
    assert str(err.value).startswith(str(tmp_path / "map.pgm"))
    assert DEFAULT_MAX_CELLS == 1 << 28


def test_short_pgm_body_is_not_allocated_at_its_claimed_size(tmp_path: Path) -> None:
    path = tmp_path / "map.pgm"
    path.write_bytes(b"P5\n10000 10000\n255\n\x00\x00\x00")  # claims 100 MB, under the limit
    tracemalloc.start()
    try:
        with pytest.raises(FileFormatError, match=r"expected 100000000 bytes .* found 3"):
            read_pgm(path)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 1_000_000


def test_max_cells_on_png_and_npz(tmp_path: Path) -> None:
    write_png(tmp_path / "map.png", np.zeros((4, 4)))
    path = write_yaml(tmp_path, image="map.png")
    with pytest.raises(
        FileFormatError, match="4 rows x 4 columns = 16 cells, over the limit of max_cells=10"
    ):
        read_map(path, max_cells=10)
    assert read_map(path, max_cells=16).shape == (4, 4)
    read_map(path).write(tmp_path / "map.npz")
    with pytest.raises(FileFormatError, match="occupancy has 4 rows x 4 columns"):
        read_map(tmp_path / "map.npz", max_cells=15)


def test_pillow_bomb_limit_warns_never_and_refuses_as_a_file_error(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    write_png(tmp_path / "map.png", np.zeros((4, 4)))
    path = write_yaml(tmp_path, image="map.png")
    monkeypatch.setattr(Image, "MAX_IMAGE_PIXELS", 10)  # 16 pixels: Pillow would warn
    assert read_map(path).shape == (4, 4)
    with pytest.raises(FileFormatError, match="over the limit of max_cells=12"):
        read_map(path, max_cells=12)
    monkeypatch.setattr(Image, "MAX_IMAGE_PIXELS", 5)  # 16 > 2 * 5: Pillow refuses
    with pytest.raises(FileFormatError, match="MAX_IMAGE_PIXELS") as err:
        read_map(path)
    assert str(err.value).startswith(str(tmp_path / "map.png"))


@pytest.mark.parametrize("max_cells", [0, -1, 1.5, True])
def test_bad_max_cells(tmp_path: Path, max_cells: object) -> None:
    with pytest.raises(InvalidInputError, match="max_cells"):
        read_map(tmp_path / "map.yaml", max_cells=max_cells)  # type: ignore[arg-type]


# --- YAML errors -----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("fields", "match"),
    [
        *[({f: DROP}, f"field '{f}': missing") for f in ("image", "resolution", "origin")],
        *[
            ({f: DROP}, f"field '{f}': missing")
            for f in ("negate", "occupied_thresh", "free_thresh")
        ],
        ({"image": 5}, "field 'image': must be a file name, got 5"),
        ({"image": ""}, "field 'image': must not be empty"),
        ({"resolution": "fine"}, "field 'resolution': must be a number, got 'fine'"),
        ({"resolution": 0}, "field 'resolution': must be in \\[0.0001, 10000\\], got 0"),
        ({"resolution": -0.05}, "field 'resolution': must be in \\[0.0001, 10000\\]"),
        ({"resolution": float("nan")}, "field 'resolution': must be finite"),
        ({"origin": [0.0, 0.0]}, "field 'origin': must be a list of 3 numbers"),
        ({"origin": "0 0 0"}, "field 'origin': must be a list of 3 numbers"),
        ({"origin": [0.0, "x", 0.0]}, "field 'origin': must be a number, got 'x'"),
        ({"origin": [0.0, float("inf"), 0.0]}, "field 'origin': must be finite"),
        ({"negate": 2}, "field 'negate': must be 0, 1, true or false, got 2"),
        ({"negate": "maybe"}, "field 'negate': must be 0, 1"),
        ({"occupied_thresh": 1.5}, "field 'occupied_thresh': must be in \\[0, 1\\], got 1.5"),
        ({"free_thresh": -0.1}, "field 'free_thresh': must be in \\[0, 1\\]"),
        (
            {"free_thresh": 0.7, "occupied_thresh": 0.6},
            "free_thresh': must be below occupied_thresh",
        ),
        (
            {"free_thresh": 0.6, "occupied_thresh": 0.6},
            "free_thresh': must be below occupied_thresh",
        ),
        ({"mode": "binary"}, "field 'mode': must be one of trinary, scale, raw, got 'binary'"),
        ({"mode": None}, "field 'mode': must be one of"),
    ],
)
def test_bad_yaml_fields(tmp_path: Path, fields: dict[str, object], match: str) -> None:
    (tmp_path / "map.pgm").write_text(P2_3X2)
    path = write_yaml(tmp_path, **fields)
    with pytest.raises(FileFormatError, match=match) as err:
        read_map(path)
    assert str(err.value).startswith(f"{path}: ")


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("image: [map.pgm\nresolution: 0.05\n", "line 2: not valid YAML"),
        ("image: map.pgm\n\tresolution: 0.05\n", "not valid YAML"),
        ("- image\n- map.pgm\n", "must be a YAML mapping .* got list"),
        ("", "must be a YAML mapping .* got NoneType"),
    ],
)
def test_bad_yaml_documents(tmp_path: Path, text: str, match: str) -> None:
    path = tmp_path / "map.yaml"
    path.write_text(text)
    with pytest.raises(FileFormatError, match=match) as err:
        read_map(path)
    assert str(err.value).startswith(f"{path}: ")


def test_missing_files(tmp_path: Path) -> None:
    path = write_yaml(tmp_path, image="nowhere.pgm")
    with pytest.raises(FileFormatError) as err:
        read_map(path)
    assert (
        str(err.value) == f"{path}: field 'image': image file {tmp_path / 'nowhere.pgm'}: not found"
    )
    with pytest.raises(FileFormatError, match="not found"):
        read_map(tmp_path / "absent.yaml")


def test_undecodable_image_names_the_image(tmp_path: Path) -> None:
    (tmp_path / "map.png").write_bytes(b"not a png at all")
    with pytest.raises(FileFormatError, match="cannot decode the image") as err:
        read_map(write_yaml(tmp_path, image="map.png"))
    assert str(err.value).startswith(str(tmp_path / "map.png"))


def test_unknown_suffix(tmp_path: Path) -> None:
    with pytest.raises(
        FileFormatError, match=r"expected a map_server \.yaml/\.yml file or a mapbench \.npz"
    ):
        read_map(tmp_path / "map.pgm")


# --- .npz ------------------------------------------------------------------------------------


def npz_arrays() -> dict[str, np.ndarray]:
    return {
        "format": np.array("mapbench-grid-1"),
        "occupancy": np.array([[0.0, 0.25], [0.5, 1.0]], np.float32),
        "resolution_m": np.array(0.1),
        "origin": np.array([1.0, 2.0, 0.3]),
    }


def test_npz_reads_its_keys(tmp_path: Path) -> None:
    np.savez(tmp_path / "map.npz", **npz_arrays())
    grid = read_map(tmp_path / "map.npz")
    assert grid.spec == GridSpec(0.1, 1.0, 2.0, 0.3, rows=2, cols=2)
    np.testing.assert_array_equal(grid.data, [[0.0, 0.25], [0.5, 1.0]])


@pytest.mark.parametrize(
    ("key", "value", "match"),
    [
        *[
            (k, DROP, f"field '{k}': missing")
            for k in ("format", "occupancy", "resolution_m", "origin")
        ],
        ("format", np.array("other"), "field 'format': must be the string 'mapbench-grid-1'"),
        ("occupancy", np.zeros(4, np.float32), "field 'occupancy': must be a 2-D"),
        ("occupancy", np.zeros((2, 2), np.uint8), "field 'occupancy': must hold float32"),
        ("occupancy", np.array([[0, None]]), "field 'occupancy': must hold float32"),
        ("occupancy", np.array([[0.0, np.nan]], np.float32), "field 'occupancy': .*non-finite"),
        ("occupancy", np.array([[0.0, 1.5]], np.float32), "field 'occupancy': .*1.5"),
        ("resolution_m", np.array(-1.0), "field 'resolution_m': must be in \\[0.0001, 10000\\]"),
        ("resolution_m", np.array([0.1, 0.1]), "field 'resolution_m': must be a number"),
        ("origin", np.array([1.0, 2.0]), "field 'origin': must be 3 numbers"),
        ("origin", np.array([1.0, np.nan, 0.0]), "field 'origin': must be finite"),
    ],
)
def test_bad_npz(tmp_path: Path, key: str, value: object, match: str) -> None:
    arrays = npz_arrays()
    if value is DROP:
        del arrays[key]
    else:
        arrays[key] = value  # type: ignore[assignment]
    path = tmp_path / "map.npz"
    np.savez(path, **arrays)  # type: ignore[arg-type]
    with pytest.raises(FileFormatError, match=match) as err:
        read_map(path)
    assert str(err.value).startswith(f"{path}: ")


def test_npz_that_is_not_an_archive(tmp_path: Path) -> None:
    path = tmp_path / "map.npz"
    path.write_bytes(b"hello")
    with pytest.raises(FileFormatError, match=r"not a \.npz archive"):
        read_map(path)
    with path.open("wb") as f:
        np.save(f, np.zeros((2, 2)))
    with pytest.raises(FileFormatError, match=r"single \.npy array"):
        read_map(path)


# --- writing ---------------------------------------------------------------------------------


def test_trinary_writes_map_saver_pixels_that_read_back(tmp_path: Path) -> None:
    grid = OccupancyGrid([[0.0, 0.5], [1.0, 0.0]], GridSpec(0.05, 1.5, -2.0, 0.25))
    write_map(grid, tmp_path / "out.yaml")
    samples, maxval = read_pgm(tmp_path / "out.pgm")
    # top image row is grid row 1: occupied 0, free 254; then free 254, unknown 205
    assert (samples.tolist(), maxval) == ([[0, 254], [254, 205]], 255)
    assert read_map(tmp_path / "out.yaml").same_cells(grid)
    assert (tmp_path / "out.yaml").read_text() == (
        "image: out.pgm\nmode: trinary\nresolution: 0.05\norigin: [1.5, -2.0, 0.25]\n"
        "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"
    )


def test_trinary_thresholds_other_probabilities_at_one_half(tmp_path: Path) -> None:
    grid = OccupancyGrid([[0.7, 0.3, 0.5]], GridSpec(1.0))
    write_map(grid, tmp_path / "out.yaml", mode="trinary")
    np.testing.assert_array_equal(cells(tmp_path / "out.yaml"), [[1.0, 0.0, 0.5]])


def test_trinary_with_other_thresholds_picks_pixels_that_read_back(tmp_path: Path) -> None:
    grid = OccupancyGrid([[0.0, 0.5, 1.0]], GridSpec(1.0))
    # with free_thresh 0.25 map_saver's grey 205 (occ 0.196) would read as free
    write_map(grid, tmp_path / "out.yaml", free_thresh=0.25)
    assert read_map(tmp_path / "out.yaml").same_cells(grid)
    assert 205 not in read_pgm(tmp_path / "out.pgm")[0]


def test_scale_writes_grey_alpha_png_quantised_to_1_255(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    data = rng.random((5, 7)).astype(np.float32)
    data[0, :3] = [0.5, 0.0, 1.0]
    grid = OccupancyGrid(data, GridSpec(0.2))
    write_map(grid, tmp_path / "out.yaml")  # not trinary: scale by default
    with Image.open(tmp_path / "out.png") as image:
        assert image.mode == "LA"
        assert np.asarray(image)[-1, 0, 1] == 0  # the unknown cell, on the bottom image row
    back = read_map(tmp_path / "out.yaml")
    assert back.unknown_cells.sum() == 1
    assert back.unknown_cells[0, 0]
    np.testing.assert_allclose(back.data, data, atol=1 / 510 + 1e-7)
    doc = yaml.safe_load((tmp_path / "out.yaml").read_text())
    assert (doc["mode"], doc["occupied_thresh"], doc["free_thresh"]) == ("scale", 1.0, 0.0)


def test_raw_writes_percent_and_255_for_unknown(tmp_path: Path) -> None:
    grid = OccupancyGrid([[0.37, 0.5], [1.0, 0.0]], GridSpec(1.0))
    write_map(grid, tmp_path / "out.yaml", mode="raw")
    assert read_pgm(tmp_path / "out.pgm")[0].tolist() == [[100, 0], [37, 255]]
    assert read_map(tmp_path / "out.yaml").same_cells(grid)


def test_npz_is_exact_and_image_name_is_chosen(tmp_path: Path) -> None:
    grid = OccupancyGrid([[0.123456789, 0.5]], GridSpec(0.1, 3.0, 4.0, -1.0))
    write_map(grid, tmp_path / "out.npz")
    assert read_map(tmp_path / "out.npz").same_cells(grid)
    write_map(grid, tmp_path / "named.yaml", image="pictures.png")
    assert yaml.safe_load((tmp_path / "named.yaml").read_text())["image"] == "pictures.png"
    assert (tmp_path / "pictures.png").is_file()


def test_writing_does_not_modify_the_grid(tmp_path: Path) -> None:
    grid = OccupancyGrid([[0.0, 0.3], [0.5, 1.0]], GridSpec(0.5))
    before = grid.data.copy()
    for name, mode in (("t.yaml", "trinary"), ("s.yaml", "scale"), ("r.yaml", "raw")):
        write_map(grid, tmp_path / name, mode=mode)
    write_map(grid, tmp_path / "g.npz")
    np.testing.assert_array_equal(grid.data, before)
    assert not grid.data.flags.writeable


@pytest.mark.parametrize(
    ("name", "options", "match"),
    [
        ("m.yaml", {"mode": "binary"}, "mode must be one of"),
        ("m.yaml", {"occupied_thresh": 1.5}, "occupied_thresh must be in \\[0, 1\\]"),
        ("m.yaml", {"free_thresh": "low"}, "free_thresh must be a number"),
        ("m.yaml", {"free_thresh": 0.7, "occupied_thresh": 0.6}, "must be below occupied_thresh"),
        ("m.yaml", {"occupied_thresh": 1.0}, "no 8-bit pixel reads back as occupied"),
        ("m.yaml", {"negate": 2}, "negate must be a bool"),
        ("m.yaml", {"mode": "raw", "negate": True}, "negate is not allowed in raw mode"),
        ("m.yaml", {"image": "m.jpg"}, "image must be a .pgm or .png"),
        ("m.yaml", {"mode": "scale", "image": "m.pgm"}, "needs a .png image"),
        ("m.npz", {"mode": "scale", "negate": True}, "mode, negate apply to map_server YAML"),
        ("m.txt", {}, "unknown map file type '.txt'"),
    ],
)
def test_bad_write_options(
    tmp_path: Path, name: str, options: dict[str, object], match: str
) -> None:
    grid = OccupancyGrid([[0.0, 1.0]], GridSpec(1.0))
    with pytest.raises(InvalidInputError, match=match):
        write_map(grid, tmp_path / name, **options)  # type: ignore[arg-type]
    assert list(tmp_path.iterdir()) == []


def test_write_refuses_non_grids_and_reports_unwritable_paths(tmp_path: Path) -> None:
    with pytest.raises(InvalidInputError, match="grid must be an OccupancyGrid"):
        write_map([[0.0]], tmp_path / "m.yaml")  # type: ignore[arg-type]
    grid = OccupancyGrid([[0.0]], GridSpec(1.0))
    with pytest.raises(FileFormatError, match="cannot write"):
        write_map(grid, tmp_path / "no" / "m.yaml")


# --- round trips: read, write back with the same options, read: the same cells -------------


ALL_GREYS = "P2\n16 16\n255\n" + " ".join(map(str, range(256))) + "\n"
# every grey, opaque (rows 0-15) and with alpha 0, 128, 254 or 1 (rows 16-31)
GREYS_WITH_ALPHA = np.stack(
    [
        np.arange(512).reshape(32, 16) % 256,
        np.r_[np.full(256, 255), np.tile([0, 128, 254, 1], 64)].reshape(32, 16),
    ],
    axis=-1,
)


@pytest.mark.parametrize(
    ("mode", "negate", "occupied", "free"),
    [
        ("trinary", 0, 0.65, 0.196),
        ("trinary", 1, 0.65, 0.196),
        ("trinary", 0, 0.9, 0.1),
        ("scale", 0, 1.0, 0.0),
        ("scale", 0, 0.8, 0.2),
        ("scale", 1, 0.65, 0.196),
        ("raw", 0, 0.65, 0.196),
    ],
)
@pytest.mark.parametrize("image", ["greys.pgm", "greys.png"])
def test_round_trip_every_8_bit_grey(
    tmp_path: Path, mode: str, negate: int, occupied: float, free: float, image: str
) -> None:
    (tmp_path / "greys.pgm").write_text(ALL_GREYS)
    write_png(tmp_path / "greys.png", GREYS_WITH_ALPHA)
    options = {"occupied_thresh": occupied, "free_thresh": free}
    first = read_map(write_yaml(tmp_path, image=image, mode=mode, negate=negate, **options))
    write_map(
        first, tmp_path / "back.yaml", mode=mode, negate=bool(negate) and mode != "raw", **options
    )
    assert read_map(tmp_path / "back.yaml").same_cells(first)


@pytest.mark.parametrize("mode", ["trinary", "raw"])
def test_round_trip_16_bit_and_rgba(tmp_path: Path, mode: str) -> None:
    rng = np.random.default_rng(11)
    (tmp_path / "deep.pgm").write_bytes(p5(40, 30, 65535, rng.integers(0, 65536, 1200).tolist()))
    write_png(tmp_path / "rgba.png", rng.integers(0, 256, (30, 40, 4)))
    for image in ("deep.pgm", "rgba.png"):
        first = read_map(write_yaml(tmp_path, image=image, mode=mode))
        write_map(first, tmp_path / "back.yaml", mode=mode)
        assert read_map(tmp_path / "back.yaml").same_cells(first), image


# --- properties ------------------------------------------------------------------------------


finite = st.floats(-MAX_COORDINATE_M, MAX_COORDINATE_M)
specs = st.builds(
    GridSpec,
    st.floats(MIN_RESOLUTION_M, MAX_RESOLUTION_M),
    finite,
    finite,
    st.floats(-MAX_YAW_RAD, MAX_YAW_RAD),
)
shapes = st.tuples(st.integers(1, 6), st.integers(1, 6))


@settings(max_examples=40, deadline=None)
@given(
    data=arrays(np.float32, shapes, elements=st.sampled_from([0.0, 0.5, 1.0])),
    spec=specs,
    name=st.sampled_from(["map.yaml", "map.yml"]),
)
def test_trinary_grid_survives_yaml(data: np.ndarray, spec: GridSpec, name: str) -> None:
    grid = OccupancyGrid(data, spec)
    with tempfile.TemporaryDirectory() as folder:
        write_map(grid, Path(folder) / name)
        assert read_map(Path(folder) / name).same_cells(grid)


@settings(max_examples=40, deadline=None)
@given(data=arrays(np.float32, shapes, elements=st.floats(0, 1, width=32)), spec=specs)
def test_float_grid_survives_npz_exactly(data: np.ndarray, spec: GridSpec) -> None:
    grid = OccupancyGrid(data, spec)
    with tempfile.TemporaryDirectory() as folder:
        write_map(grid, Path(folder) / "map.npz")
        assert read_map(Path(folder) / "map.npz").same_cells(grid)


@settings(max_examples=40, deadline=None)
@given(data=arrays(np.float32, shapes, elements=st.floats(0, 1, width=32)))
def test_scale_quantises_once(data: np.ndarray) -> None:
    grid = OccupancyGrid(data, GridSpec(0.05))
    with tempfile.TemporaryDirectory() as folder:
        first, second = Path(folder) / "first.yaml", Path(folder) / "second.yaml"
        write_map(grid, first, mode="scale")
        once = read_map(first)
        np.testing.assert_allclose(once.data, data, atol=1 / 510 + 1e-7)
        np.testing.assert_array_equal(once.unknown_cells, grid.unknown_cells)
        write_map(once, second, mode="scale")
        assert read_map(second).same_cells(once)


# --- the real maps ---------------------------------------------------------------------------


@pytest.mark.shared_data
@pytest.mark.parametrize("yaml_path", real_map_yamls(), ids=lambda p: p.stem)
def test_real_map_round_trips(tmp_path: Path, yaml_path: Path) -> None:
    grid = read_map(yaml_path)
    doc = yaml.safe_load(yaml_path.read_text())
    same = {
        "mode": doc.get("mode", "trinary"),
        "negate": bool(doc["negate"]),
        "occupied_thresh": doc["occupied_thresh"],
        "free_thresh": doc["free_thresh"],
    }
    for name, options in (("same.yaml", same), ("scale.yaml", {"mode": "scale"}), ("g.npz", {})):
        write_map(grid, tmp_path / name, **options)
        assert read_map(tmp_path / name).same_cells(grid), name


@pytest.mark.shared_data
def test_every_real_map_loads_with_free_and_occupied_cells(shared_data: Path) -> None:
    paths = sorted((shared_data / "maps").glob("*.yaml"))
    assert paths
    for path in paths:
        grid = read_map(path)
        assert grid.free.any(), path.name
        assert grid.occupied.any(), path.name


@pytest.mark.shared_data
def test_willow_grey_205_is_unknown(shared_data: Path) -> None:
    grid = read_map(shared_data / "maps" / "willow-full.yaml")
    assert grid.shape == (526, 584)
    assert grid.resolution_m == 0.1
    samples, _ = read_pgm(shared_data / "maps" / "willow-full.pgm")
    grey = np.flipud(samples) == 205
    assert grey.any()
    assert grid.unknown_cells[grey].all()


# --- hostile files (issue 16): each class ends in one FileFormatError, and one line from the CLI


def laughs(levels: int = 9, width: int = 9) -> str:
    """YAML anchors each holding ``width`` aliases of the one before: ``width ** levels``
    strings (387 million for 9 x 9) once expanded, a few hundred bytes as text."""
    lines = ["l0: &l0 [" + ", ".join(['"lol"'] * width) + "]"]
    for i in range(1, levels):
        lines.append(f"l{i}: &l{i} [" + ", ".join([f"*l{i - 1}"] * width) + "]")
    return "\n".join(lines) + "\n"


VALID_TEXT = (
    "image: map.pgm\nresolution: 0.05\norigin: [1.0, -2.0, 0.5]\nnegate: 0\n"
    "occupied_thresh: 0.65\nfree_thresh: 0.196\n"
)


def yaml_with(tmp_path: Path, field: str, value_text: str, prelude: str = "") -> Path:
    """The valid map YAML with ``field`` set to the YAML text ``value_text``."""
    (tmp_path / "map.pgm").write_text(P2_3X2)
    lines = [ln for ln in VALID_TEXT.splitlines() if not ln.startswith(f"{field}:")]
    path = tmp_path / "map.yaml"
    path.write_text(prelude + "\n".join(lines) + f"\n{field}: {value_text}\n")
    return path


def assert_cli_one_line(path: Path, capsys: pytest.CaptureFixture[str], *fragments: str) -> None:
    from mapbench.cli import main

    code = main(["worlds", "--describe", str(path)])
    out, err = capsys.readouterr()
    assert code == 1, out
    assert err.count("\n") == 1 and err.startswith("mapbench: error: "), err
    assert "Traceback" not in err
    for fragment in fragments:
        assert fragment in err


@pytest.mark.parametrize("field", ["extra", "resolution", "negate", "origin"])
def test_integer_of_5000_digits_anywhere(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], field: str
) -> None:
    # PyYAML builds the int with int(), which refuses more than 4300 digits with a ValueError
    # (not a YAMLError), even for a key the reader ignores.
    path = yaml_with(tmp_path, field, "1" * 5000 if field != "origin" else f"[{'1' * 5000}, 0, 0]")
    with pytest.raises(FileFormatError, match=r"not valid YAML: .*4300") as err:
        read_map(path)
    assert str(path) in str(err.value) and len(str(err.value)) < 400
    assert_cli_one_line(path, capsys, "not valid YAML")


@pytest.mark.parametrize(
    "field", ["image", "resolution", "origin", "negate", "mode", "occupied_thresh", "free_thresh"]
)
def test_billion_laughs_in_any_checked_field(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], field: str
) -> None:
    # The aliases share one list in memory; only formatting the value with !r expanded them
    # (387 million strings). The message shows at most a few items of a few levels.
    path = yaml_with(tmp_path, field, "*l8", prelude=laughs())
    tracemalloc.start()
    try:
        with pytest.raises(FileFormatError, match=f"field '{field}'") as err:
            read_map(path)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert len(str(err.value)) < 300
    assert peak < 8 << 20
    assert_cli_one_line(path, capsys, field)


def test_yaml_over_the_size_limit_is_refused_before_reading(tmp_path: Path) -> None:
    path = yaml_with(tmp_path, "comment", "x" * MAX_YAML_BYTES)
    with pytest.raises(FileFormatError, match="too large"):
        read_map(path)


def test_libyaml_parses_when_present() -> None:
    # The pure-Python parser took 17 s on a 1.3 MB YAML; libyaml's takes a fraction of one.
    assert mapfiles._YAML_LOADER is (yaml.CSafeLoader if yaml.__with_libyaml__ else yaml.SafeLoader)


@pytest.mark.parametrize("which", ["yaml", "image", "npz"])
def test_device_symlinks_are_refused_without_reading(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], which: str
) -> None:
    # /dev/zero reads without end; stat tells it is a character device before any read.
    if which == "image":
        path = yaml_with(tmp_path, "image", "zero.pgm")
        (tmp_path / "zero.pgm").symlink_to("/dev/zero")
    else:
        path = tmp_path / f"map.{which}"
        path.symlink_to("/dev/zero")
    with pytest.raises(FileFormatError, match="a device, expected a regular file") as err:
        read_map(path)
    assert str(path) in str(err.value)
    assert_cli_one_line(path, capsys, "a device")


def test_fifo_is_refused_without_opening(tmp_path: Path) -> None:
    # Opening a FIFO blocks until a writer comes: a child with a timeout keeps a regression
    # from hanging the suite.
    from memcap import READ_MAP, run_capped

    fifo = tmp_path / "map.yaml"
    os.mkfifo(fifo)
    done = run_capped(READ_MAP, str(fifo), timeout_s=60)
    assert done.stdout.startswith("FileFormatError") and "a FIFO" in done.stdout, done


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [
        ("resolution", "1.4e154", r"resolution': must be in \[0.0001, 10000\], got 1.4e\+154"),
        ("resolution", "1.0e-300", r"resolution': must be in \[0.0001, 10000\]"),
        ("resolution", "'5e-324'", r"resolution': must be in \[0.0001, 10000\]"),
        ("origin", "[1.7e308, 0, 0]", r"origin': must be in \[-1e\+07, 1e\+07\]"),
        ("origin", "[1.8e308, 0, 0]", r"origin': must be finite"),
        ("origin", "[0, -2.0e7, 0]", r"origin': must be in \[-1e\+07, 1e\+07\]"),
        ("origin", "[0, 0, 1.0e300]", r"origin': must be in \[-1000, 1000\]"),
        ("occupied_thresh", "1.0e400", r"occupied_thresh': must be finite"),
    ],
)
def test_numbers_out_of_their_documented_range(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], field: str, value: str, match: str
) -> None:
    # 1.4e154 squared overflowed in the description; 1.8e308 printed a 309-digit pose; 1e-300
    # m cells gave 17 "acute" corners.
    path = yaml_with(tmp_path, field, value)
    with pytest.raises(FileFormatError, match=match):
        read_map(path)
    assert_cli_one_line(path, capsys, field)


def test_npz_numbers_out_of_range(tmp_path: Path) -> None:
    base = {
        "format": np.array("mapbench-grid-1"),
        "occupancy": np.zeros((2, 2), np.float32),
        "resolution_m": np.array(0.05),
        "origin": np.zeros(3),
    }
    for key, value, match in [
        ("resolution_m", np.array(1e200), r"resolution_m': must be in \[0.0001, 10000\]"),
        ("origin", np.array([0.0, 1.7e308, 0.0]), r"origin': must be in \[-1e\+07, 1e\+07\]"),
        ("origin", np.array([2**62, 0, 0], np.int64), r"origin': must be in"),
    ]:
        np.savez(tmp_path / "m.npz", **{**base, key: value})
        with pytest.raises(FileFormatError, match=match):
            read_map(tmp_path / "m.npz")


def test_png_bomb_is_refused_from_its_header(tmp_path: Path) -> None:
    # 12000 x 12000 1-bit pixels, 18 KB on disk and within max_cells and Pillow's own limit:
    # decoding it took 1.4 GB. The estimate from the header is refused before any decoding.
    from memcap import png_bomb

    png_bomb(tmp_path / "map.png", 12000, 12000)
    path = write_yaml(tmp_path, image="map.png")
    tracemalloc.start()
    try:
        with pytest.raises(FileFormatError, match=r"max_bytes=1073741824") as err:
            read_map(path)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 4 << 20
    assert str(tmp_path / "map.png") in str(err.value)
    # Raised, the limit lets the same file through (here a smaller one, to stay cheap).
    png_bomb(tmp_path / "small.png", 300, 200)
    small = write_yaml(tmp_path, image="small.png")
    with pytest.raises(FileFormatError, match="max_bytes=1000"):
        read_map(small, max_bytes=1000)
    assert read_map(small).shape == (200, 300)


def test_npz_bomb_is_refused_from_its_member_header(tmp_path: Path) -> None:
    # 2**27 float64 zeros, 1.2 MB on disk: 1 GiB decoded (the 1 MB file took 2.3 GB).
    from memcap import npz_bomb

    npz_bomb(tmp_path / "map.npz", 8192, 16384)
    tracemalloc.start()
    try:
        with pytest.raises(
            FileFormatError, match=r"occupancy would take about 4294967296 bytes.*max_bytes"
        ):
            read_map(tmp_path / "map.npz")
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 4 << 20
    npz_bomb(tmp_path / "small.npz", 2, 16384)
    assert read_map(tmp_path / "small.npz").shape == (2, 16384)


def test_pgm_decoded_bytes_are_capped_too(tmp_path: Path) -> None:
    (tmp_path / "map.pgm").write_bytes(p5(100, 100, 255, [0] * 10000))
    # 10000 cells x (2 x 1 byte + 16) = 180000 bytes.
    with pytest.raises(FileFormatError, match="about 180000 bytes"):
        read_pgm(tmp_path / "map.pgm", max_bytes=179999)
    assert read_pgm(tmp_path / "map.pgm", max_bytes=180000)[0].shape == (100, 100)


@pytest.mark.parametrize("kind", ["png", "npz"])
def test_bombs_in_a_memory_capped_process(tmp_path: Path, kind: str) -> None:
    # Under a 1 GiB address-space cap the unchecked readers died with MemoryError; the
    # checked ones refuse from the header, as a FileFormatError.
    from memcap import READ_MAP, npz_bomb, png_bomb, run_capped

    if kind == "png":
        png_bomb(tmp_path / "map.png", 12000, 12000)
        path = write_yaml(tmp_path, image="map.png")
    else:
        path = tmp_path / "map.npz"
        npz_bomb(path, 8192, 16384)
    done = run_capped(READ_MAP, str(path))
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("FileFormatError") and "max_bytes" in done.stdout, done.stdout


@pytest.mark.shared_data
@pytest.mark.parametrize(
    ("resolution", "fragment"),
    [("10000", "no free cell"), ("1e-320", "resolution_m must be in [0.0001, 10000]")],
)
def test_describe_a_map_world_at_an_extreme_resolution(
    shared_data: Path, resolution: str, fragment: str
) -> None:
    # --resolution 10000 on willow-full (0.1 m): the block reduction padded the map to
    # 100000 x 100000 float32 cells first (37 GiB). In a memory-capped child, as the CLI runs.
    from memcap import run_capped

    willow = shared_data / "maps" / "willow-full.yaml"
    done = run_capped(
        "import sys; from mapbench.cli import main; sys.exit(main(sys.argv[1:]))",
        "worlds",
        "--describe",
        str(willow),
        "--resolution",
        resolution,
    )
    assert done.returncode == 1, done.stderr
    assert done.stderr.count("\n") == 1 and done.stderr.startswith("mapbench: error: ")
    assert fragment in done.stderr
