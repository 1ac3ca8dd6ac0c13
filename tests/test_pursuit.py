"""The pursuit-evasion stage (issue 15): hand-worked games, the random-walk baseline, the
belief, the metrics and the pluggable policies."""

from __future__ import annotations

import json
import math
import sys
import textwrap

import hypothesis.strategies as st
import numpy as np
import pytest
from hypothesis import given, settings

from drawing import grid
from mapbench.errors import InvalidInputError, MapbenchError
from mapbench.pursuit import (
    PursuitSettings,
    evaluate_map,
    kaplan_meier_median,
    make_game,
    play,
    policy,
    summarise,
    trace,
)

# On 1 m cells with a 0.5 m radius every free cell is in the configuration space and a game
# cell is a map cell (k = 1); one step a second at 1 m/s is one cell a time step; a tag is
# sharing a cell (tag distance 0); the sensor sees the whole drawing.
HAND = PursuitSettings(
    duration_s=60, rate_hz=1, pursuer_speed_mps=1, evader_speed_mps=1, robot_radius_m=0.5,
    sensor_range_m=100, tag_distance_m=0, min_separation_m=0,
)  # fmt: skip

# Drawings: the first text line is the top row (row = lines - 1 - line index).
CORRIDOR = """
###########
#.........#
###########
"""


def run_from(
    map_, ideal, pursuer: tuple[int, int], evader: tuple[int, int], who: str = "greedy",
    s: PursuitSettings = HAND,
):  # fmt: skip
    g = make_game(map_, ideal, s, pursuer=who, evader="static")
    g.start_at(pursuer, evader, 0, 0)
    while not g.step():
        pass
    return g


def test_greedy_tags_a_static_evader_down_a_corridor_in_its_distance():
    # Pursuer at (1, 1), evader at (1, 9): 8 cells apart, one a step -> tagged at step 8.
    c = grid(CORRIDOR)
    g = run_from(c, c, (1, 1), (1, 9))
    assert (g.tagged, g.t, g.bumps) == (True, 8, 0)
    # At half the speed a step completes every other time step: t = 1, 3, ..., 15, and the
    # eighth is observed at t = 16.
    half = PursuitSettings(**{**HAND.to_dict(), "pursuer_speed_mps": 0.5})
    assert run_from(c, c, (1, 1), (1, 9), s=half).t == 16
    # The entropy is 0 from the first time step on: the evader is in sight all along.
    assert np.all(g.entropy_trace == 0)


def test_a_wall_between_them_blocks_sight():
    walled = grid("""
    #########
    #...#...#
    #...#...#
    #...#...#
    #########
    """)
    g = make_game(walled, walled, HAND, pursuer="greedy", evader="static")
    g.start_at((2, 1), (2, 7), 0, 0)
    assert not g.seen and g.entropy > 0
    opened = grid(CORRIDOR)
    g = make_game(opened, opened, HAND, pursuer="greedy", evader="static")
    g.start_at((1, 1), (1, 9), 0, 0)
    assert g.seen and g.entropy == 0


OPEN3 = """
###########
#.........#
#.........#
#.........#
###########
"""


def test_a_phantom_wall_makes_the_pursuer_take_the_long_way():
    # The map walls (2, 5) and (3, 5), which the ideal lacks: the map's path from (2, 1) to
    # (2, 9) goes round by row 1, 8 + 2 = 10 steps (the sight line along row 2 is the
    # ideal's, so the evader stays in view); the ideal's own path is 8.
    ideal = grid(OPEN3)
    phantom = grid("""
    ###########
    #....#....#
    #....#....#
    #.........#
    ###########
    """)
    assert run_from(ideal, ideal, (2, 1), (2, 9)).t == 8
    g = run_from(phantom, ideal, (2, 1), (2, 9))
    assert (g.tagged, g.t, g.bumps) == (True, 10, 0)


def test_a_missing_wall_makes_the_pursuer_bump():
    # The ideal has a wall at (3, 1), off the sight line from (1, 1) to (5, 5); the map does
    # not. Shortest paths tie; the pursuer takes direction 1 (row + 1) first: (1,1) -> (2,1),
    # bumps into (3,1) at step 2 and learns it, then 7 steps east and north: tag at 9.
    # On the ideal it goes round from the start: 8 steps, no bump.
    ideal = grid("""
    #######
    #.....#
    #.....#
    ##....#
    #.....#
    #.....#
    #######
    """)
    opened = grid("""
    #######
    #.....#
    #.....#
    #.....#
    #.....#
    #.....#
    #######
    """)
    g = run_from(opened, ideal, (1, 1), (5, 5))
    assert (g.tagged, g.t, g.bumps) == (True, 9, 1)
    g = run_from(ideal, ideal, (1, 1), (5, 5))
    assert (g.tagged, g.t, g.bumps) == (True, 8, 0)


ROOMS = """
##############
#......#.....#
#......#.....#
#............#
#......#.....#
####.#####.###
#............#
#......#.....#
##############
"""
BASE = PursuitSettings(
    duration_s=40, rate_hz=2, pursuer_speed_mps=1, evader_speed_mps=1, robot_radius_m=0.5,
    sensor_range_m=3, tag_distance_m=1, min_separation_m=4,
)  # fmt: skip


def test_random_walks_give_a_stable_baseline_and_seeds_reproduce():
    rooms = grid(ROOMS)
    n = 300
    a = play(rooms, rooms, pursuer="random", evader="random", episodes=n, seed=1, settings=BASE)
    b = play(rooms, rooms, pursuer="random", evader="random", episodes=n, seed=2, settings=BASE)
    pa, pb = summarise(a).tag_rate, summarise(b).tag_rate
    assert 0.05 < pa < 0.95, "the baseline should be neither trivial nor hopeless here"
    # Two independent reproductions: their difference is within 4 standard errors of a
    # difference of binomial shares.
    p = (pa + pb) / 2
    assert abs(pa - pb) <= 4 * math.sqrt(2 * p * (1 - p) / n)
    again = play(rooms, rooms, pursuer="random", evader="random", episodes=n, seed=1, settings=BASE)
    for key in ("tag_steps", "bumps", "seen_steps", "starts", "entropy_bits"):
        np.testing.assert_array_equal(getattr(a, key), getattr(again, key))
    assert not np.array_equal(a.starts, b.starts)
    # An episode is the same whatever others are played with it.
    few = play(rooms, rooms, pursuer="random", evader="random", episodes=5, seed=1, settings=BASE)
    np.testing.assert_array_equal(few.tag_steps, a.tag_steps[:5])


def test_starts_are_reachable_and_far_enough_apart():
    rooms = grid(ROOMS)
    ep = play(rooms, rooms, pursuer="greedy", evader="static", episodes=50, seed=3, settings=BASE)
    free = ~rooms.occupied
    p, e = ep.starts[:, :2], ep.starts[:, 2:]
    assert free[p[:, 0], p[:, 1]].all() and free[e[:, 0], e[:, 1]].all()
    assert (np.hypot(*(p - e).T) >= BASE.min_separation_m).all()


@pytest.mark.parametrize("who", ["random", "greedy", "information"])
def test_the_belief_sums_to_one_and_is_certain_whenever_the_evader_is_seen(who):
    rooms = grid(ROOMS)
    g = make_game(rooms, rooms, BASE, pursuer=who, evader="random")
    trav = g.traversable()
    for ep in range(4):
        g.reset(5, ep)
        before = g.entropy
        while True:
            b = g.belief()
            assert abs(float(b.sum(dtype=np.float64)) - 1) < 1e-5
            assert (b >= 0).all()
            assert g.entropy <= math.log2(trav.sum()) + 1e-9
            if g.seen:
                # Seen with certainty: all mass on its cell, 0 bits, never more than before.
                assert g.entropy == 0 and g.entropy <= before
                assert b[g.evader] == pytest.approx(1.0)
            before = g.entropy
            if g.step():
                break


def test_the_entropy_never_rises_while_a_static_evader_stays_in_sight():
    c = grid(CORRIDOR)
    s = PursuitSettings(**{**HAND.to_dict(), "pursuer_speed_mps": 0.25})
    g = make_game(c, c, s, pursuer="random", evader="static")
    g.start_at((1, 1), (1, 9), 0, 0)
    while not g.step():
        pass
    assert np.all(g.entropy_trace == 0)


def test_the_initial_belief_is_uniform_over_the_maps_traversable_cells():
    # A wall between them: nothing seen, so the belief is uniform over the map's free cells
    # less those the pursuer covers from (2, 1) (its own room, columns 1..3).
    walled = grid("""
    #########
    #...#...#
    #...#...#
    #...#...#
    #########
    """)
    g = make_game(walled, walled, HAND, pursuer="greedy", evader="static")
    g.start_at((2, 1), (2, 7), 0, 0)
    b = g.belief()
    assert np.allclose(b[1:4, 5:8], 1 / 9) and b[:, :5].sum() == 0
    assert g.entropy == pytest.approx(math.log2(9))


def _walk(b: np.ndarray, trav: np.ndarray) -> np.ndarray:
    """The belief's prediction, by array shifts: each of the 4 neighbours gets a quarter of a
    cell's mass when traversable, the share of a blocked (or off-grid) one stays."""
    out = np.zeros_like(b)
    rows, cols = b.shape
    for dr, dc in ((1, 0), (-1, 0), (0, 1), (0, -1)):
        dest = np.zeros_like(trav)
        src = (slice(max(0, -dr), rows - max(0, dr)), slice(max(0, -dc), cols - max(0, dc)))
        dst = (slice(max(0, dr), rows - max(0, -dr)), slice(max(0, dc), cols - max(0, -dc)))
        dest[src] = trav[dst]
        moved = np.zeros_like(b)
        moved[dst] = (b / 4 * dest)[src]
        out += moved + b / 4 * ~dest
    return out


def test_the_belief_matches_a_dense_numpy_filter():
    # A pursuer that stays put, an evader out of its sight: the Rust belief (background plus
    # a box) against the whole-grid filter written out with numpy, step by step.
    from mapbench.kernels import line_of_sight

    rooms = grid(ROOMS)
    g = make_game(rooms, rooms, BASE, pursuer="random", evader="static")
    p, e = (7, 2), (1, 11)
    g.start_at(p, e, 0, 0)
    trav = g.traversable().astype(bool)
    occ = rooms.occupied
    rr, cc = np.indices(trav.shape)
    near = (rr - p[0]) ** 2 + (cc - p[1]) ** 2 <= BASE.sensor_range_m**2
    cover = np.zeros_like(trav)
    for r, c in zip(*np.nonzero(near), strict=True):
        cover[r, c] = line_of_sight(occ, p, (int(r), int(c)))
    b = trav.astype(np.float64)
    b[cover] = 0
    b /= b.sum()
    rate = BASE.evader_speed_mps / BASE.rate_hz  # cells per time step, 1 m cells
    for t in range(60):
        assert not g.seen
        np.testing.assert_allclose(g.belief(), b, atol=1e-6)
        if math.floor((t + 1) * rate) > math.floor(t * rate):
            b = _walk(b, trav)
        b[cover] = 0
        b /= b.sum()
        g.step(pursuer=0)
    assert g.entropy == pytest.approx(-(b[b > 0] * np.log2(b[b > 0])).sum(), abs=1e-9)


@settings(max_examples=25, deadline=None)
@given(
    cells=st.lists(st.booleans(), min_size=48, max_size=48),
    seed=st.integers(0, 2**32),
    who=st.sampled_from(["random", "greedy", "information"]),
    evader=st.sampled_from(["random", "flee", "static"]),
)
def test_random_rooms_keep_the_belief_a_distribution(cells, seed, who, evader):
    data = np.array(cells, dtype=np.float32).reshape(6, 8)
    data[0, 0] = data[5, 7] = 0  # two free cells at least
    from mapbench import GridSpec, OccupancyGrid

    room = OccupancyGrid(data, GridSpec(1.0, rows=6, cols=8))
    s = PursuitSettings(**{**BASE.to_dict(), "min_separation_m": 0, "duration_s": 10})
    try:
        g = make_game(room, room, s, pursuer=who, evader=evader)
    except InvalidInputError:
        return  # fewer than two connected cells: no game
    g.reset(seed, 0)
    while True:
        b = g.belief()
        assert abs(float(b.sum(dtype=np.float64)) - 1) < 1e-5
        assert g.entropy >= 0
        if g.seen:
            assert g.entropy == 0
        if g.step():
            break


def test_inputs_are_not_modified_and_identical_maps_have_no_gap():
    rooms = grid(ROOMS)
    before = rooms.data.copy()
    r = evaluate_map(rooms, rooms, episodes=20, seed=4, settings=BASE)
    np.testing.assert_array_equal(rooms.data, before)
    for key, v in r.gap.items():
        if not key.endswith(("_low", "_high")):
            assert v == 0 or math.isnan(v), key


def test_a_map_without_a_wall_bumps_and_has_a_gap():
    rooms = grid(ROOMS)
    # The map lacks the wall between the two floors: a random walk on it tries to step
    # through that wall, and is stopped by the ideal's.
    opened = grid(ROOMS.replace("####.#####.###", "#............#", 1))
    assert not np.array_equal(opened.data, rooms.data)
    r = evaluate_map(opened, rooms, pursuer="random", evader="random", episodes=40, seed=2,
                     settings=BASE)  # fmt: skip
    assert r.built_metrics.bumps_per_episode > 0 and r.ideal_metrics.bumps_per_episode == 0
    assert r.gap["bumps_per_episode"] == r.built_metrics.bumps_per_episode


# --- metrics -------------------------------------------------------------------------------


def test_kaplan_meier_median_by_hand():
    # Tags at 2, 4, 6 s, one censored at 5 s, two at 10 s. Survival: after 2 s 5/6; at 4 s
    # 5/6 * 4/5 = 2/3; the censored one leaves 3 at risk; at 6 s 2/3 * 2/3 = 4/9 <= 1/2.
    t = np.array([2.0, 4.0, 6.0, 5.0, 10.0, 10.0])
    tagged = np.array([True, True, True, False, False, False])
    m, (lo, hi) = kaplan_meier_median(t, tagged)
    assert m == 6.0
    assert math.isnan(hi) or hi >= m
    assert math.isnan(lo) or lo <= m
    # Fewer than half tagged: no median.
    assert math.isnan(kaplan_meier_median(t, np.array([1, 1, 0, 0, 0, 0], bool))[0])


def test_summarise_by_hand():
    from mapbench.pursuit import Episodes

    s = PursuitSettings(duration_s=10, rate_hz=1)
    ent = np.zeros((4, 11), np.float32)
    ent[:, 0] = 4.0
    ent[2:, :] = 4.0  # the two censored episodes never find the evader
    ep = Episodes(
        tag_steps=np.array([2, 4, -1, -1]), bumps=np.array([0, 1, 2, 3]),
        seen_steps=np.array([1, 1, 0, 0]), starts=np.zeros((4, 4), np.int64),
        entropy_bits=ent, settings=s, pursuer="greedy", evader="flee", seed=0,
    )  # fmt: skip
    m = summarise(ep)
    assert m.tag_rate == 0.5
    # Wilson's interval for 2 of 4 at 95 %: (0.150, 0.850).
    assert m.tag_rate_ci == pytest.approx((0.1500, 0.8500), abs=1e-4)
    assert m.median_time_to_tag_s == 4.0  # survival 3/4 after 2 s, 1/2 after 4 s
    assert m.restricted_mean_time_to_tag_s == (2 + 4 + 10 + 10) / 4
    assert m.mean_time_to_tag_s == 3.0
    assert m.bumps_per_episode == 1.5
    # Mean entropy: two episodes at 4 bits for one step of 11, two at 4 bits throughout.
    assert m.mean_entropy_bits == pytest.approx((4 / 11 * 2 + 4 * 2) / 4)
    # The mean curve is 4 at t = 0 and 2 after: half-life 1 s.
    assert m.entropy_half_life_s == 1.0
    assert m.seen_share == pytest.approx(2 / (3 + 5 + 11 + 11))


# --- policies ------------------------------------------------------------------------------


def test_policies_plug_in_as_module_class(tmp_path, monkeypatch):
    (tmp_path / "my_policies.py").write_text(
        textwrap.dedent("""
        class East:
            name = "east"
            def act(self, view):
                return 3

        class Bad:
            def act(self, view):
                return 9
    """)
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    c = grid(CORRIDOR)
    g = make_game(c, c, HAND, pursuer="random", evader="static")
    p = policy("my_policies:East", "pursuer")
    from mapbench.pursuit.game import _run_stepped

    _run_stepped(g, p, policy("static", "evader"), 0, 0)
    ep = play(c, c, pursuer="my_policies:East", evader="static", episodes=3, seed=0,
              settings=HAND)  # fmt: skip
    assert ep.pursuer == "east"
    # Going east tags a static evader east of it, in its distance; one west of it never.
    for (_pr, pc, _er, ec), t in zip(ep.starts, ep.tag_steps, strict=True):
        assert t == (ec - pc if ec > pc else -1)
    with pytest.raises(InvalidInputError, match=r"direction 0\.\.4"):
        play(c, c, pursuer="my_policies:Bad", evader="static", episodes=1, settings=HAND)
    with pytest.raises(MapbenchError, match="no attribute"):
        policy("my_policies:Nope", "pursuer")
    with pytest.raises(InvalidInputError, match="unknown evader policy"):
        policy("greedy", "evader")
    assert "my_policies" in sys.modules


def test_trace_records_the_episode_play_plays():
    rooms = grid(ROOMS)
    ep = play(rooms, rooms, episodes=3, seed=9, settings=BASE)
    tr = trace(rooms, rooms, seed=9, episode=2, settings=BASE)
    assert tr.tagged == (ep.tag_steps[2] >= 0)
    steps = ep.tag_steps[2] if tr.tagged else BASE.steps
    assert len(tr.pursuer_xy) == steps + 1
    np.testing.assert_allclose(tr.entropy_bits, ep.entropy_bits[2, : steps + 1])
    assert tr.snapshots and tr.snapshots[0][1].shape == tr.game_spec.shape


def test_bad_input_is_one_clear_error():
    rooms = grid(ROOMS)
    other = grid(CORRIDOR)
    from mapbench import GridSpec, OccupancyGrid

    far = OccupancyGrid(other.data, GridSpec(1.0, 100.0, 100.0, 0.0, *other.shape))
    with pytest.raises(MapbenchError, match="does not overlap"):
        play(far, rooms, settings=BASE)
    with pytest.raises(InvalidInputError, match="more than one game cell"):
        play(rooms, rooms, settings=PursuitSettings(**{**BASE.to_dict(), "rate_hz": 0.5}))
    with pytest.raises(InvalidInputError, match="episodes"):
        play(rooms, rooms, episodes=0, settings=BASE)
    with pytest.raises(InvalidInputError, match="sensor_range_m"):
        PursuitSettings(sensor_range_m=math.nan)
    with pytest.raises(InvalidInputError, match="min separation"):
        play(rooms, rooms, episodes=1, settings=PursuitSettings(**{**BASE.to_dict(),
             "min_separation_m": 100}))  # fmt: skip


# --- suites, report, command line -----------------------------------------------------------

PURSUIT_SUITE = """
name = "pur"
seeds = 1
localisation = ["true"]
[worlds]
names = ["corridor"]
resolution_m = 0.1
[paradigms]
names = ["matthies-elfes"]
[sim]
duration_s = 30.0
[pursuit]
episodes = 12
duration_s = 30.0
evader = "random"
"""


def test_a_suite_with_a_pursuit_table_records_the_gap_and_the_report_shows_it(tmp_path):
    import json
    import sqlite3

    from mapbench.bench import loads, run_suite
    from mapbench.bench.store import flat_metrics
    from mapbench.bench.suite import expand
    from mapbench.report.page import write_report

    suite = loads(PURSUIT_SUITE)
    # Defaults filled in from the suite's robot and sim tables.
    assert suite.pursuit is not None
    assert suite.pursuit["robot_radius_m"] == suite.robot["radius_m"]
    assert suite.pursuit["sensor_range_m"] == suite.robot["max_range_m"]
    assert suite.pursuit["pursuer_speed_mps"] == suite.sim["speed_mps"]
    assert (suite.pursuit["pursuer"], suite.pursuit["evader"]) == ("greedy", "random")
    plain = loads(PURSUIT_SUITE.split("[pursuit]")[0])
    assert plain.pursuit is None
    assert expand(suite)[0].run_id != expand(plain)[0].run_id
    db = run_suite(suite, jobs=1, output=tmp_path)
    row = sqlite3.connect(db).execute("SELECT status, error, metrics_json FROM runs").fetchone()
    assert row[0] == "ok", row[1]
    m = flat_metrics(json.loads(row[2]))
    assert m["pursuit_episodes"] == 12
    assert m["pursuit_gap_tag_rate"] == pytest.approx(
        m["pursuit_tag_rate"] - m["pursuit_ideal_tag_rate"]
    )
    index = write_report(db, tmp_path / "report")
    page = index.read_text()
    assert "tag gap" in page and "world0-pursuit.png" in page
    assert (tmp_path / "report" / "world0-pursuit.png").is_file()


@pytest.mark.parametrize(
    ("table", "key"),
    [
        ("episodes = 0", "pursuit.episodes"),
        ("pursuer = 'chase'", "pursuit.pursuer"),
        ("cell_m = 'big'", "pursuit.cell_m"),
        ("tag_distance_m = -1", "pursuit"),
        ("speed = 1", "pursuit.speed"),
    ],
)
def test_bad_pursuit_tables_name_the_key(table, key):
    from mapbench.bench import loads
    from mapbench.errors import FileFormatError

    text = PURSUIT_SUITE.replace("episodes = 12", table)
    with pytest.raises(FileFormatError, match=key.replace(".", r"\.")):
        loads(text)


def test_pursue_on_the_command_line(tmp_path, capsys):
    from mapbench import worlds
    from mapbench.cli import main

    worlds.ideal_map("star", resolution_m=0.1).write(tmp_path / "map.npz")
    args = ["pursue", str(tmp_path / "map.npz"), "--world", "star", "--episodes", "4"]
    assert main([*args, "--duration", "20", "--json", "--plot", str(tmp_path / "p.png")]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["episodes"] == 4 and out["gap"]["tag_rate"] == 0
    assert (tmp_path / "p.png").stat().st_size > 0
    assert main([*args, "--duration", "10", "--plot", str(tmp_path / "p.gif")]) == 0
    text = capsys.readouterr().out
    assert "tag rate" in text and "figure" in text
    from PIL import Image

    with Image.open(tmp_path / "p.gif") as im:
        assert im.n_frames > 1
    # Bad input: one line, exit 1.
    assert main([*args, "--pursuer", "chase"]) == 1
    err = capsys.readouterr().err
    assert err.startswith("mapbench: error:") and err.count("\n") == 1 and "chase" in err
