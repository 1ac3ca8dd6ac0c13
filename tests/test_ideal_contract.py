"""The ideal map's contract (DESIGN section 4): an ideal map holds only {0, 0.5, 1}. Every
public entry that takes one refuses any other value with one InvalidInputError, and the CLI
(which reads IDEAL with ``worlds.ideal_map``) and the API give the same figures for the same
files."""

from __future__ import annotations

import json
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from drawing import grid
from mapbench import InvalidInputError, OccupancyGrid, read_map, worlds
from mapbench.cli import main
from mapbench.distort import distort
from mapbench.metrics import (
    MetricWarning,
    baselines,
    check_ideal,
    cross_correlation,
    environment_difficulty,
    map_score,
    occupied_map_score,
    path_analysis,
    prepare,
    reachable_space,
    score,
    trivial_maps,
    worst_map,
)
from mapbench.metrics.prepared import read_analysis, write_analysis

# A 9 x 11 room at 0.1 m: its centre has a clearance of 0.4 m, room for a 0.1 m robot.
ROOM = """
###########
#.........#
#.........#
#.........#
#.........#
#.........#
#.........#
#.........#
###########
"""
RADIUS_M = 0.1


def room() -> OccupancyGrid:
    return grid(ROOM, 0.1)


def with_values(g: OccupancyGrid, values: dict[tuple[int, int], float]) -> OccupancyGrid:
    d = g.data.copy()
    for cell, v in values.items():
        d[cell] = v
    return g.with_data(d)


def message(count: int, cells: int, first: str, row: int, col: int) -> str:
    verb = "holds" if count == 1 else "hold"
    return (
        "ideal must hold only 0 (free), 0.5 (unknown) and 1 (occupied), as an ideal map does: "
        f"{count} of its {cells} cells {verb} another value (the first, {first}, at "
        f"[row, col] [{row}, {col}]); make it an ideal map with ideal.trinary() (thresholded at "
        "0.5), or read a map file with mapbench.worlds.ideal_map(path), as `mapbench score` does"
    )


def _read_analysis(ideal: OccupancyGrid, tmp_path: Path) -> Any:
    good = prepare(room(), robot_radius_m=RADIUS_M)
    path = tmp_path / "analysis.npz"
    write_analysis(good, path)
    return read_analysis(path, ideal, good.settings)


#: Every public entry that takes an ideal map, called with ``ideal`` (and the room as the
#: generated map where one is needed).
ENTRIES: dict[str, Callable[[OccupancyGrid, Path], Any]] = {
    "score": lambda i, _: score(i, room(), robot_radius_m=RADIUS_M),
    "score-aligned": lambda i, _: score(i, room(), robot_radius_m=RADIUS_M, align=True),
    "prepare": lambda i, _: prepare(i, robot_radius_m=RADIUS_M),
    "baselines": lambda i, _: baselines(i, robot_radius_m=RADIUS_M),
    "trivial_maps": lambda i, _: trivial_maps(i),
    "cross_correlation": lambda i, _: cross_correlation(i, room()),
    "map_score": lambda i, _: map_score(i, room(), robot_radius_m=RADIUS_M),
    "occupied_map_score": lambda i, _: occupied_map_score(i, room(), robot_radius_m=RADIUS_M),
    "worst_map": lambda i, _: worst_map(i, robot_radius_m=RADIUS_M),
    "path_analysis": lambda i, _: path_analysis(i, room(), robot_radius_m=RADIUS_M),
    "reachable_space": lambda i, _: reachable_space(i, robot_radius_m=RADIUS_M),
    "environment_difficulty": lambda i, _: environment_difficulty(i, robot_radius_m=RADIUS_M),
    "read_analysis": _read_analysis,
    "check_ideal": lambda i, _: check_ideal(i),
}


@pytest.mark.parametrize("entry", sorted(ENTRIES))
def test_a_cell_of_0_3_is_refused_by_every_entry(entry: str, tmp_path: Path) -> None:
    # Two cells of other values; row 0 is the bottom wall, so [2, 3] is in the room.
    ideal = with_values(room(), {(2, 3): 0.3, (6, 8): 0.7})
    before = ideal.data.copy()
    with pytest.raises(InvalidInputError) as info:
        ENTRIES[entry](ideal, tmp_path)
    assert str(info.value) == message(2, 99, "0.3", 2, 3)
    assert "\n" not in str(info.value)
    # The input is not modified, and stays read-only.
    assert np.array_equal(ideal.data, before)
    assert not ideal.data.flags.writeable


@pytest.mark.parametrize("entry", sorted(ENTRIES))
def test_a_three_valued_room_is_accepted_by_every_entry(entry: str, tmp_path: Path) -> None:
    ideal = room()
    before = ideal.data.copy()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MetricWarning)
        ENTRIES[entry](ideal, tmp_path)
    assert np.array_equal(ideal.data, before)


def test_an_identical_map_is_still_perfect() -> None:
    ideal = room()
    r = score(ideal, ideal, robot_radius_m=RADIUS_M)
    assert r.cross_correlation == 1.0
    assert r.map_score.raw == 0.0 and r.map_score.normalised == 1.0
    assert r.map_score.skill == 1.0 and r.occupied_map_score.normalised == 1.0
    assert r.path_analysis.false_negative_rate == 0.0
    assert r.path_analysis.breach_rate == 0.0
    # Prepared, the same figures.
    prepared = score(prepare(ideal, robot_radius_m=RADIUS_M), ideal)
    assert prepared.to_dict() == r.to_dict()


def test_the_first_cell_is_found_past_the_first_block_of_rows() -> None:
    # The check goes a block of 256 rows at a time: the first bad cell lies in the second.
    d = np.zeros((600, 3), np.float32)
    d[300, 1] = 0.25
    d[599, 2] = 0.999
    d[0, 0] = -0.0  # is 0
    ideal = OccupancyGrid(d, room().spec.with_shape(600, 3))
    with pytest.raises(InvalidInputError) as info:
        check_ideal(ideal)
    assert str(info.value) == message(2, 1800, "0.25", 300, 1)


def test_a_value_next_to_one_half_is_shown_unrounded() -> None:
    ideal = with_values(room(), {(4, 4): float(np.nextafter(np.float32(0.5), np.float32(1)))})
    with pytest.raises(
        InvalidInputError, match=r"the first, 0\.50000006, at \[row, col\] \[4, 4\]"
    ):
        check_ideal(ideal)


def test_trinary_makes_an_ideal_map_the_entries_accept() -> None:
    blurred = distort(room(), "blur", 0.5, seed=0)
    assert not blurred.is_trinary
    with pytest.raises(InvalidInputError):
        score(blurred, room(), robot_radius_m=RADIUS_M)
    ideal = blurred.trinary()
    assert ideal.is_trinary
    assert check_ideal(ideal) is ideal
    assert np.array_equal(
        ideal.data, np.where(blurred.data > 0.5, 1.0, np.where(blurred.data < 0.5, 0.0, 0.5))
    )
    score(ideal, blurred, robot_radius_m=RADIUS_M)


def test_the_error_names_the_argument() -> None:
    with pytest.raises(InvalidInputError, match=r"^reference must hold only 0"):
        check_ideal(with_values(room(), {(1, 1): 0.2}), "reference")
    with pytest.raises(InvalidInputError, match="must be an OccupancyGrid"):
        check_ideal(np.zeros((3, 3)))


# The CLI and the API on the same files.


def cli_json(capsys: pytest.CaptureFixture[str], *argv: str) -> dict[str, Any]:
    code = main(["score", *argv, "--json"])
    out, err = capsys.readouterr()
    assert code == 0, err
    d = json.loads(out)
    d.pop("undefined")
    return d


def api_json(ideal_file: Path, generated_file: Path) -> dict[str, Any]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MetricWarning)
        r = score(worlds.ideal_map(ideal_file), read_map(generated_file))
    return json.loads(json.dumps(r.to_dict(), allow_nan=False))


def perturbed(ideal: OccupancyGrid) -> OccupancyGrid:
    """A generated map of probabilities: the ideal with gaps in its walls, blurred."""
    return distort(distort(ideal, "missing_wall", 0.3, seed=3), "blur", 0.3, seed=3)


def test_cli_and_api_agree_on_a_built_in_world(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    ideal = worlds.ideal_map("office", 0.1)
    ideal.write(tmp_path / "office.yaml")
    generated = perturbed(ideal)
    assert not generated.is_trinary
    generated.write(tmp_path / "generated.npz")
    cli = cli_json(capsys, str(tmp_path / "office.yaml"), str(tmp_path / "generated.npz"))
    assert cli == api_json(tmp_path / "office.yaml", tmp_path / "generated.npz")
    # The ideal read back is the ideal written.
    assert worlds.ideal_map(tmp_path / "office.yaml").same_cells(ideal)


def test_cli_and_api_agree_on_an_ideal_map_of_probabilities(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # A map of probabilities given as IDEAL (a map built from corrected poses, say): the CLI
    # thresholds it, as worlds.ideal_map does; the API refuses it as read.
    office = worlds.ideal_map("office", 0.1)
    reference = distort(office, "blur", 0.4, seed=1)
    reference.write(tmp_path / "reference.npz")
    generated = perturbed(office)
    generated.write(tmp_path / "generated.npz")
    converted = worlds.ideal_map(tmp_path / "reference.npz")
    assert converted.is_trinary
    assert converted.same_cells(reference.trinary())
    with pytest.raises(InvalidInputError, match="ideal must hold only 0"):
        score(read_map(tmp_path / "reference.npz"), generated)
    cli = cli_json(capsys, str(tmp_path / "reference.npz"), str(tmp_path / "generated.npz"))
    assert cli == api_json(tmp_path / "reference.npz", tmp_path / "generated.npz")


@pytest.mark.shared_data
def test_cli_and_api_agree_on_a_real_map(
    shared_data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    ideal_file = shared_data / "maps" / "stage-simple_rooms.yaml"
    if not ideal_file.is_file():
        pytest.skip(f"{ideal_file} not found")
    ideal = worlds.ideal_map(ideal_file)
    assert ideal.is_trinary
    perturbed(ideal).write(tmp_path / "generated.npz")
    cli = cli_json(capsys, str(ideal_file), str(tmp_path / "generated.npz"))
    assert cli == api_json(ideal_file, tmp_path / "generated.npz")
