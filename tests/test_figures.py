"""The notebook figures of mapbench.report.figures: one run of a results database loaded with
its maps and path analysis, drawn on an Axes the caller made, with the artists checked against
the run's data (no image comparison)."""

from __future__ import annotations

import math
import shutil
import sqlite3
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from matplotlib.figure import Figure

from mapbench.errors import MapbenchError
from mapbench.mapfiles import read_map
from mapbench.metrics import score
from mapbench.report.figures import (
    draw_run_graph,
    draw_run_map,
    draw_run_overlay,
    load_run,
)
from mapbench.results import load


@pytest.fixture(scope="module")
def run_id(inline_run: Path) -> str:
    """The tiny suite's run with the most failed pairs among those with colliding edges, so
    that every layer of the overlay is drawn."""
    df = load(inline_run)
    df = df[(df.status == "ok") & (df.colliding_edges > 0) & (df.failed_pairs > 0)]
    assert len(df), "the tiny suite has no run with both failed pairs and colliding edges"
    return str(df.sort_values(["failed_pairs", "run_id"]).iloc[-1].run_id)


def test_load_run_reads_the_runs_maps_and_scores_them_as_the_row(
    inline_run: Path, run_id: str
) -> None:
    run = load_run(inline_run.parent, run_id)  # the folder or the file: both work
    assert load_run(inline_run, run_id).run_id == run_id
    saved = read_map(inline_run.parent / "runs" / run_id / "map.npz")
    np.testing.assert_array_equal(run.generated.data, saved.data)
    row = load(inline_run).set_index("run_id").loc[run_id]
    assert (run.world, run.paradigm, run.localisation, run.seed) == (
        row.world,
        row.paradigm,
        row.localisation,
        row.seed,
    )
    # Scored again with the run's settings: the row's numbers exactly.
    pa = run.result.path_analysis
    assert pa.failed_pair_count == row.failed_pairs
    assert len(pa.colliding_edges) == row.colliding_edges
    assert run.result.map_score.normalised == row.map_score_normalised
    cc = run.result.cross_correlation
    assert (math.isnan(cc) and math.isnan(row.cross_correlation)) or cc == row.cross_correlation


def test_draw_run_map_shows_the_map_in_world_metres(inline_run: Path, run_id: str) -> None:
    run = load_run(inline_run, run_id)
    ax = Figure().subplots()
    image = draw_run_map(ax, run)
    assert image in ax.images
    np.testing.assert_array_equal(image.get_array(), run.generated.data)
    s = run.generated.spec
    assert image.get_extent() == pytest.approx(
        [s.origin_x_m, s.origin_x_m + s.width_m, s.origin_y_m, s.origin_y_m + s.height_m]
    )
    assert run.paradigm in ax.get_title() and run.world in ax.get_title()
    ideal = draw_run_map(Figure().subplots(), run, which="ideal")
    np.testing.assert_array_equal(ideal.get_array(), run.ideal.data)
    with pytest.raises(ValueError, match="which must be 'generated' or 'ideal'"):
        draw_run_map(ax, run, which="both")  # type: ignore[arg-type]


@pytest.mark.parametrize("which", ["generated", "ideal"])
def test_draw_run_graph_draws_one_chain_per_edge(inline_run: Path, run_id: str, which: str) -> None:
    run = load_run(inline_run, run_id)
    pa = run.result.path_analysis
    graph = pa.generated_graph if which == "generated" else pa.ideal_graph
    ax = Figure().subplots()
    edges = draw_run_graph(ax, run, which=which)  # type: ignore[arg-type]
    segments = edges.get_segments()
    assert len(segments) == graph.n_edges > 0
    for i, seg in enumerate(segments):
        np.testing.assert_allclose(seg, graph.edge_xy(i))
    # The nodes: one marker per node, over the kinds drawn.
    assert sum(len(line.get_xdata()) for line in ax.get_lines()) == graph.n_nodes


def test_draw_run_overlay_draws_failed_pairs_and_colliding_edges(
    inline_run: Path, run_id: str
) -> None:
    run = load_run(inline_run, run_id)
    pa = run.result.path_analysis
    ax = Figure().subplots()
    layers = draw_run_overlay(ax, run)
    assert list(layers) == ["ideal_graph", "generated_graph", "colliding_edges", "failed_pairs"]
    # The generated map as the path analysis saw it: on the ideal map's grid.
    assert len(ax.images) == 1
    np.testing.assert_array_equal(ax.images[0].get_array(), run.result.generated.data)
    assert len(layers["ideal_graph"].get_segments()) == pa.ideal_graph.n_edges
    # Colliding edges in orange, the others in green: together the generated graph.
    hot = layers["colliding_edges"].get_segments()
    plain = layers["generated_graph"].get_segments()
    assert len(hot) == len(pa.colliding_edges) and len(hot) + len(plain) == pa.edges
    np.testing.assert_allclose(hot[0], pa.generated_graph.edge_xy(pa.colliding_edges[0]))
    # One red segment per failed pair, from one endpoint to the other.
    pairs = layers["failed_pairs"].get_segments()
    assert len(pairs) == pa.failed_pair_count
    a, b = pa.failed_pairs[0]
    x, y = run.ideal.spec.cell_to_world(pa.endpoints[:, 0], pa.endpoints[:, 1])
    np.testing.assert_allclose(pairs[0], [[x[a], y[a]], [x[b], y[b]]])
    assert tuple(layers["failed_pairs"].get_colors()[0][:3]) == (1.0, 0.0, 0.0)


def test_draw_run_overlay_of_a_perfect_map_has_no_failure_layers(
    inline_run: Path, run_id: str
) -> None:
    run = load_run(inline_run, run_id)
    perfect = replace(run, generated=run.ideal, result=score(run.ideal, run.ideal))
    layers = draw_run_overlay(Figure().subplots(), perfect)
    assert list(layers) == ["ideal_graph", "generated_graph"]
    assert len(layers["generated_graph"].get_segments()) == perfect.result.path_analysis.edges


def test_load_run_errors_name_the_run_and_the_file(inline_run: Path, tmp_path: Path) -> None:
    with pytest.raises(MapbenchError, match="no run 'nope'"):
        load_run(inline_run, "nope")
    with pytest.raises(MapbenchError, match="no such results database"):
        load_run(tmp_path, "nope")
    # The database without its artefacts: the missing map is named.
    shutil.copy(inline_run, tmp_path / "results.sqlite")
    some = str(load(inline_run).run_id.iloc[0])
    with pytest.raises(MapbenchError, match=f"run {some}: .*worlds/.*\\.npz"):
        load_run(tmp_path, some)
    con = sqlite3.connect(tmp_path / "results.sqlite")
    with con:
        con.execute("UPDATE runs SET status = 'failed', error = 'boom' WHERE run_id = ?", (some,))
    con.close()
    with pytest.raises(MapbenchError, match=f"run {some} did not finish \\(failed: boom\\)"):
        load_run(tmp_path, some)
