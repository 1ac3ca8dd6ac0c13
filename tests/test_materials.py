"""Sonar materials per surface (issue 12 item 2): a vector world's walls and obstacles with
their own material, rasterised to the cells the sonar kernel reads at a hit; the rest, and every
wall of a map-file world, with the ``[sonar]`` default."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mapbench import _core, worlds
from mapbench.bench import suite as suites
from mapbench.errors import FileFormatError, InvalidInputError
from mapbench.logs import ReadingKind
from mapbench.sim import SURFACES, SonarModel, simulate
from mapbench.worlds import World
from mapbench.worlds.materials import Surface, check_material, material_p0


def _crate_room(**materials: object) -> World:
    """A 4 x 2 m room (walls 0.2 m) with a 1 x 1 m crate, its west face at x = 2.5 m, and a
    0.2 x 0.2 m post; the robot starts at (0.5, 0.5)."""
    w = World.from_polygons(
        "crate room",
        "a room with a crate and a post",
        free=[[(0, 0), (4, 0), (4, 2), (0, 2)]],
        obstacles=[
            [(2.5, 0.5), (3.5, 0.5), (3.5, 1.5), (2.5, 1.5)],
            [(1.0, 1.6), (1.2, 1.6), (1.2, 1.8), (1.0, 1.8)],
        ],
        start=(0.5, 0.5, 0.0),
    )
    return w.with_materials(materials) if materials else w


def test_obstacles_are_named_surfaces_and_no_material_is_no_map() -> None:
    w = _crate_room()
    assert [s.name for s in w.surfaces] == ["obstacle 0", "obstacle 1"]
    assert all(s.material is None for s in w.surfaces) and w.wall_material is None
    assert w.material_map(0.1) is None
    # Every built-in world, as shipped, has no materials: its sonar is the [sonar] default.
    for name in worlds.names():
        assert worlds.get(name).material_map(0.1) is None
    # A map file's walls have one material, the default: never a map.
    assert worlds.MapWorld.from_grid("g", worlds.ideal_map("loop", 0.1)).material_map() is None


def test_the_material_map_by_hand() -> None:
    # At 0.1 m the grid starts one cell beyond the walls' lower-left corner (-0.2, -0.2): its
    # origin is (-0.3, -0.3) and it has 4.4 / 0.1 + 2 = 46 columns and 2.4 / 0.1 + 2 = 26 rows.
    # The crate's cells are those whose centres lie in [2.5, 3.5] x [0.5, 1.5]: centres at
    # x = 2.55 .. 3.45 (10 columns) and y = 0.55 .. 1.45 (10 rows), 100 cells; the post's
    # [1.0, 1.2] x [1.6, 1.8]: 2 x 2 = 4 cells.
    w = _crate_room(**{"obstacle 0": "rough", "obstacle 1": 0.3})
    m = w.material_map(0.1)
    assert m is not None and m.index.shape == (26, 46) and m.index.dtype == np.uint8
    assert m.p0 == (0.95, 0.3)
    spec = w.grid_spec(0.1)
    r, c = spec.world_to_cell(3.0, 1.0)
    assert m.index[r, c] == 1 and int((m.index == 1).sum()) == 100
    r, c = spec.world_to_cell(1.1, 1.7)
    assert m.index[r, c] == 2 and int((m.index == 2).sum()) == 4
    # The enclosing walls keep the default (index 0), and free cells are never given one.
    ideal = w.rasterise(0.1)
    assert not (m.index[ideal.free] > 0).any()
    r, c = spec.world_to_cell(-0.1, 1.0)
    assert ideal.occupied[r, c] and m.index[r, c] == 0
    # "walls" gives every wall its material; the obstacles named after it keep theirs, and one
    # p0 gets one index however many objects have it.
    m = _crate_room(walls="mirror", **{"obstacle 1": 0.0}).material_map(0.1)
    assert m is not None and m.p0 == (0.0,)
    assert int((m.index == 1).sum()) == int((~ideal.free).sum())


@pytest.mark.parametrize(
    ("materials", "match"),
    [
        ({"obstacle 2": "rough"}, r"world 'crate room': no object 'obstacle 2'.*obstacle 1"),
        ({"obstacle 0": "glass"}, r"world 'crate room': obstacle 0: unknown material 'glass'"),
        ({"walls": 1.5}, r"world 'crate room': walls: material 1\.5"),
        ({"walls": math.nan}, r"world 'crate room': walls: material nan"),
        ({"obstacle 1": True}, r"world 'crate room': obstacle 1: material True"),
    ],
)
def test_bad_materials_name_the_world_and_the_object(materials: dict, match: str) -> None:
    with pytest.raises(InvalidInputError, match=match):
        _crate_room().with_materials(materials)
    if "obstacle 2" not in materials:
        with pytest.raises(InvalidInputError, match=match):
            World.from_polygons(
                "crate room",
                "",
                free=[[(0, 0), (4, 0), (4, 2), (0, 2)]],
                obstacles=[[(2.5, 0.5), (3.5, 0.5), (3.5, 1.5)], [(1, 1.6), (1.2, 1.6), (1, 1.8)]],
                start=(0.5, 0.5, 0.0),
                materials=materials,
            )


def test_materials_are_the_surface_settings() -> None:
    assert {m: material_p0(m, "x") for m in SURFACES} == SURFACES
    assert check_material(1, "x") == 1.0 and isinstance(check_material(1, "x"), float)
    with pytest.raises(InvalidInputError, match="surface 'a': material -1"):
        Surface("a", _crate_room().surfaces[0].region, -1)
    w = _crate_room()
    with pytest.raises(InvalidInputError, match="two surfaces are called 'obstacle 0'"):
        World(w.name, "", w.free, start=w.start, surfaces=(w.surfaces[0], w.surfaces[0]))


def _scan(world: World, pose_xy_deg: tuple[float, float, float], default: float, n: int):
    """``n`` salted readings of one ray (beam 0, no bounce) from a world point and heading on
    the world's ideal map at 0.05 m, with its materials and the sonar default ``default``."""
    ideal = world.rasterise(0.05)
    m = world.material_map(0.05)
    spec = ideal.spec
    u, v = spec.world_to_local(pose_xy_deg[0], pose_xy_deg[1])
    poses = np.tile([u, v, math.radians(pose_xy_deg[2])], (n, 1)).astype(np.float64)
    salts = (np.arange(n, dtype=np.uint64) * np.uint64(7919) + np.uint64(1)).astype(np.uint64)
    _, kinds, _ = _core.sonar_scan(
        np.ascontiguousarray(ideal.occupied, np.uint8), None, poses, 0.0, math.radians(1.0),
        math.radians(22.5), 0, 2.0, 100.0, 3, default, salts,
        None if m is None else m.index, None if m is None else np.asarray(m.p0, np.float64),
    )  # fmt: skip
    return kinds


def _within_binomial(hits: int, n: int, q: float) -> bool:
    return abs(hits - n * q) < 4.5 * math.sqrt(n * q * (1 - q))


def test_a_rough_crate_echoes_where_the_mirror_law_gives_none() -> None:
    # From (1.5, 0.134) the ray at 30 degrees from +x meets the crate's west face x = 2.5 (it
    # spans y 0.5..1.5; the face's normal, (-1, 0), is estimated exactly 4 cells from its
    # corners) at y = 0.134 + tan 30 = 0.711, 1 / cos 30 = 1.155 m away, at incidence 30
    # degrees, beyond the critical 22.5: the mirror law gives no echo (and no bounce is
    # traced). A rough crate (p0 0.95) answers with the law's probability
    # 0.95 ^ (1 / cos^2 30) = 0.95 ^ (4 / 3) = 0.934; the mirror world (default 0) never does.
    n = 4000
    pose = (1.5, 0.134, 30.0)
    q = SURFACES["rough"] ** (1 / math.cos(math.radians(30)) ** 2)
    assert abs(q - 0.95 ** (4 / 3)) < 1e-12
    mirror = _scan(_crate_room(), pose, 0.0, n)
    assert (mirror == ReadingKind.NONE).all()
    rough = _scan(_crate_room(**{"obstacle 0": "rough"}), pose, 0.0, n)
    assert _within_binomial(int((rough == ReadingKind.DIRECT).sum()), n, q)
    # p0 0.5 on the crate instead: 0.5 ^ (4 / 3) = 0.397.
    half = _scan(_crate_room(**{"obstacle 0": 0.5}), pose, 0.0, n)
    assert _within_binomial(int((half == ReadingKind.DIRECT).sum()), n, 0.5 ** (4 / 3))


def test_a_mirror_crate_in_a_rough_world_keeps_the_mirror_law() -> None:
    # The same ray with every surface rough by default (p0 0.95) and the crate a mirror: no
    # echo ever. The enclosing wall, by default rough, answers at the law's probability: from
    # (1.5, 0.5) heading 150 degrees the ray meets the west wall x = 0 at y = 0.5 + 1.5 tan 30
    # = 1.366, at incidence 30, passing below the post.
    n = 4000
    world = _crate_room(**{"obstacle 0": "mirror"})
    crate = _scan(world, (1.5, 0.134, 30.0), 0.95, n)
    assert (crate == ReadingKind.NONE).all()
    wall = _scan(world, (1.5, 0.5, 150.0), 0.95, n)
    q = 0.95 ** (4 / 3)
    assert _within_binomial(int((wall == ReadingKind.DIRECT).sum()), n, q)
    # Without the world's materials the crate follows the default like everything else.
    plain = _scan(_crate_room(), (1.5, 0.134, 30.0), 0.95, n)
    assert _within_binomial(int((plain == ReadingKind.DIRECT).sum()), n, q)


def _same(a, b) -> bool:  # type: ignore[no-untyped-def]
    return (
        np.array_equal(a.ranges_m, b.ranges_m)
        and np.array_equal(a.kinds, b.kinds)
        and np.array_equal(a.true_poses, b.true_poses)
        and np.array_equal(a.odom_poses, b.odom_poses)
    )


@pytest.mark.parametrize("surface", ["mirror", "default"])
def test_materials_equal_to_the_default_change_no_reading(surface: str) -> None:
    # A world without materials, and the same world whose every wall and obstacle has the
    # sonar's own material, give the same log bit for bit (the diffuse draws are keyed by
    # reading and ray, not by material).
    base = worlds.get("cluttered")
    model = SonarModel(surface=surface)
    a = simulate(base, seed=3, duration_s=20, rate_hz=2.0, sonar=model)
    named = {"walls": surface, **{s.name: surface for s in base.surfaces}}
    b = simulate(base.with_materials(named), seed=3, duration_s=20, rate_hz=2.0, sonar=model)
    assert _same(a, b)
    # ... and the world object is the built-in world by name.
    assert _same(a, simulate("cluttered", seed=3, duration_s=20, rate_hz=2.0, sonar=model))


def test_rough_obstacles_in_a_mirror_world_echo_more() -> None:
    base = worlds.get("cluttered")
    mirror = simulate(base, seed=1, duration_s=60, rate_hz=2.0)
    rough = base.with_materials({s.name: "rough" for s in base.surfaces})
    log = simulate(rough, seed=1, duration_s=60, rate_hz=2.0)
    assert np.array_equal(mirror.true_poses, log.true_poses)  # the same tour
    none = [float(np.mean(x.kinds == ReadingKind.NONE)) for x in (mirror, log)]
    direct = [float(np.mean(x.kinds == ReadingKind.DIRECT)) for x in (mirror, log)]
    assert direct[1] > direct[0] and none[1] <= none[0]
    # Only readings that can see an obstacle change: the rough-everywhere world echoes more
    # still.
    everywhere = simulate(
        base, seed=1, duration_s=60, rate_hz=2.0, sonar=SonarModel(surface="rough")
    )
    assert float(np.mean(everywhere.kinds == ReadingKind.DIRECT)) > direct[1]


@settings(max_examples=20, deadline=None)
@given(
    st.lists(
        st.one_of(st.none(), st.sampled_from(sorted(SURFACES)), st.floats(0.0, 1.0)),
        min_size=2,
        max_size=2,
    ),
    st.one_of(st.none(), st.sampled_from(sorted(SURFACES))),
)
def test_material_map_cells_follow_the_objects(materials: list, walls: object) -> None:
    w = _crate_room().with_materials(
        {"walls": walls, "obstacle 0": materials[0], "obstacle 1": materials[1]}
    )
    m = w.material_map(0.1)
    if walls is None and all(x is None for x in materials):
        assert m is None
        return
    assert m is not None and len(set(m.p0)) == len(m.p0)
    spec, free = w.grid_spec(0.1), w.rasterise(0.1).free

    def p0_at(x: float, y: float) -> float | None:
        k = int(m.index[spec.world_to_cell(x, y)])
        return None if k == 0 else m.p0[k - 1]

    expect = [None if x is None else material_p0(x, "x") for x in materials]
    wall = None if walls is None else material_p0(walls, "x")
    assert p0_at(3.0, 1.0) == (expect[0] if expect[0] is not None else wall)
    assert p0_at(1.1, 1.7) == (expect[1] if expect[1] is not None else wall)
    assert p0_at(-0.1, 1.0) == wall
    assert not (m.index[free] > 0).any()


_SUITE = """
seeds = 1
localisation = ["true"]
[worlds]
names = ["loop", "star"]
resolution_m = 0.1
{materials}
[paradigms]
names = ["konolige"]
[sim]
rate_hz = 1.0
duration_s = 20.0
"""


def _load(tmp_path: Path, materials: str) -> suites.Suite:
    path = tmp_path / "s.toml"
    path.write_text(_SUITE.format(materials=materials))
    return suites.load(path)


def test_suite_materials_reach_the_simulator(tmp_path: Path) -> None:
    plain = _load(tmp_path, "")
    table = '[worlds.materials.loop]\nwalls = "rough"\n"obstacle 0" = "mirror"\n'
    given_ = _load(tmp_path, table)
    runs = {r.world: r for r in suites.expand(given_)}
    before = {r.world: r for r in suites.expand(plain)}
    # The star has no materials: the same run id and log as without the table.
    assert runs["star"].run_id == before["star"].run_id
    assert runs["star"].log_key == before["star"].log_key
    assert runs["loop"].config["materials"] == {"obstacle 0": "mirror", "walls": "rough"}
    assert runs["loop"].run_id != before["loop"].run_id
    assert runs["loop"].log_key != before["loop"].log_key
    args = suites.simulation_arguments(runs["loop"].config)
    world = args["world"]
    assert world.wall_material == "rough" and world.surfaces[0].material == "mirror"
    m = world.material_map(0.1)
    assert m is not None and m.p0 == (0.95, 0.0)
    # The setting reaches the log: rough walls around a mirror block echo more than mirrors.
    a = simulate(**suites.simulation_arguments(before["loop"].config))
    b = simulate(**args)
    assert np.array_equal(a.true_poses, b.true_poses)
    assert np.mean(b.kinds == ReadingKind.DIRECT) > np.mean(a.kinds == ReadingKind.DIRECT)


@pytest.mark.parametrize(
    ("table", "match"),
    [
        (
            '[worlds.materials.loop]\n"obstacle 1" = "rough"\n',
            r"worlds\.materials\.loop.*'loop': no object 'obstacle 1'",
        ),
        (
            '[worlds.materials.loop]\nwalls = "glass"\n',
            r"worlds\.materials\.loop.*'loop': walls: unknown material 'glass'",
        ),
        ('[worlds.materials.maze]\nwalls = "rough"\n', r"materials\.maze.*not a world in"),
        ('[worlds.materials]\nloop = "rough"\n', r"worlds\.materials\.loop.*expected a table"),
    ],
)
def test_suite_materials_are_checked_at_load(tmp_path: Path, table: str, match: str) -> None:
    with pytest.raises(FileFormatError, match=match):
        _load(tmp_path, table)


def test_suite_materials_must_be_a_table(tmp_path: Path) -> None:
    path = tmp_path / "s.toml"
    text = _SUITE.format(materials="").replace(
        "resolution_m = 0.1", "resolution_m = 0.1\nmaterials = 3"
    )
    path.write_text(text)
    with pytest.raises(FileFormatError, match=r"worlds\.materials.*expected a table"):
        suites.load(path)


def test_suite_materials_of_a_map_file_are_refused(tmp_path: Path) -> None:
    from mapbench.mapfiles import write_map

    write_map(worlds.ideal_map("loop", 0.1), tmp_path / "lab.yaml")
    path = tmp_path / "s.toml"
    text = _SUITE.format(materials='[worlds.materials."lab.yaml"]\nwalls = "rough"\n')
    path.write_text(text.replace('["loop", "star"]', '["lab.yaml"]'))
    with pytest.raises(FileFormatError, match="a map file's walls all have one material"):
        suites.load(path)
