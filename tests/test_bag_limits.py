"""ROS 1 bag chunks decompressed within a limit (issue 16): a chunk is compressed whole with
bz2 or LZ4, and rosbags decompressed it in one call, so a few kilobytes of chunk could become
gigabytes before any check. The bags are written here with rosbags; the bombs replace the
writer's compressor."""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path

import lz4.frame
import numpy as np
import pytest
from rosbags.rosbag1 import Writer as Writer1

from mapbench.cli import main
from mapbench.errors import FileFormatError
from mapbench.logs import read_rosbag
from mapbench.logs.bagmap import read_bag_map
from memcap import run_capped
from test_bagmap import write_map
from test_logs import BagWriter

CODECS = {"bz2": Writer1.CompressionFormat.BZ2, "lz4": Writer1.CompressionFormat.LZ4}


def compressed_bag(
    path: Path, codec: str | None, fill: Callable[[BagWriter], None], compressor=None
) -> Path:
    """A ROS 1 bag written by ``fill``, its chunks compressed with ``codec`` (None: stored)
    or, when given, by ``compressor`` (bytes -> the chunk's stored bytes)."""
    bag = BagWriter(path, ros1=True)
    if codec is not None:
        bag.writer.set_compression(CODECS[codec])
    if compressor is not None:
        bag.writer.compressor = compressor
    with bag:
        fill(bag)
    return path


def big_map(bag: BagWriter) -> None:
    # 1024 x 2048 free cells: a 2 MiB message in one chunk, a few kilobytes compressed.
    write_map(bag, "/map", 1.0, np.zeros((1024, 2048), np.int8))


def scans(bag: BagWriter) -> None:
    bag.static(("base_link", "laser", 0.2, 0.0, 0.0))
    for k in range(3):
        bag.odom(float(k), x=float(k), yaw=0.0)
        bag.scan(k + 0.5, [1.0, 2.0, 3.0])


@pytest.mark.parametrize("codec", ["bz2", "lz4"])
def test_compressed_chunks_read_as_stored_ones(tmp_path: Path, codec: str) -> None:
    # The capped decoding must give rosbags the same bytes: same map, same log.
    stored = read_bag_map(compressed_bag(tmp_path / "plain.bag", None, big_map))
    packed = read_bag_map(compressed_bag(tmp_path / f"{codec}.bag", codec, big_map))
    np.testing.assert_array_equal(packed.data, stored.data)
    assert packed.spec == stored.spec and packed.shape == (1024, 2048)
    log = read_rosbag(compressed_bag(tmp_path / f"scans-{codec}.bag", codec, scans))
    plain = read_rosbag(compressed_bag(tmp_path / "scans.bag", None, scans))
    np.testing.assert_array_equal(log.ranges_m, plain.ranges_m)
    np.testing.assert_array_equal(log.times_s, plain.times_s)


@pytest.mark.parametrize("codec", ["bz2", "lz4"])
def test_a_chunk_past_the_limit_is_one_error_naming_the_bag_and_chunk(
    tmp_path: Path, codec: str
) -> None:
    path = compressed_bag(tmp_path / "map.bag", codec, big_map)
    # The map's chunk holds 2 MiB of cells and a little more; 1 MiB is not enough, 3 MiB is.
    message = (
        rf"{re.escape(str(path))}: chunk 0 \({codec}, at byte \d+\) decompresses past the "
        r"limit of 1048576 bytes decompressed from the bag's chunks; pass max_bytes= to read it"
    )
    with pytest.raises(FileFormatError, match=message):
        read_bag_map(path, max_bytes=1 << 20)
    assert read_bag_map(path, max_bytes=3 << 20).shape == (1024, 2048)
    log_path = compressed_bag(tmp_path / "scans.bag", codec, scans)
    with pytest.raises(FileFormatError, match=r"chunk 0 \(.*\) decompresses past the limit of 100"):
        read_rosbag(log_path, max_bytes=100)


def test_the_limit_counts_every_chunk(tmp_path: Path) -> None:
    # Three chunks of about 1.1 MiB each (rosbags closes a chunk past 1 MiB): each fits in
    # 2 MiB, all three do not.
    def three_maps(bag: BagWriter) -> None:
        for k in range(3):
            write_map(bag, "/map", float(k), np.full((1024, 1100), k, np.int8))

    path = compressed_bag(tmp_path / "maps.bag", "lz4", three_maps)
    with pytest.raises(FileFormatError, match=r"chunk [12] \(lz4, at byte \d+\) decompresses"):
        read_bag_map(path, max_bytes=2 << 20)
    assert float(read_bag_map(path, max_bytes=4 << 20).data[0, 0]) == pytest.approx(0.02)


@pytest.mark.parametrize("codec", ["bz2", "lz4"])
def test_a_chunk_that_does_not_decompress_is_one_error(
    tmp_path: Path, codec: str, capsys: pytest.CaptureFixture[str]
) -> None:
    path = compressed_bag(tmp_path / "bad.bag", codec, scans, compressor=lambda _: b"\0" * 64)
    with pytest.raises(FileFormatError, match=rf"chunk 0 \({codec}, .*\) does not decompress"):
        read_rosbag(path)
    # The same through the CLI: one line, exit 1.
    capsys.readouterr()
    assert main(["log", "info", str(path)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "does not decompress: not " in err[0], err


def test_log_info_takes_the_limit_from_max_bytes(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = compressed_bag(tmp_path / "scans.bag", "bz2", scans)
    assert main(["log", "info", str(path)]) == 0
    capsys.readouterr()
    assert main(["log", "info", str(path), "--max-bytes", "100"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "decompresses past the limit of 100 bytes" in err[0], err


def lz4_bomb(padding_bytes: int) -> Callable[[bytes], bytes]:
    """A compressor whose frame holds the chunk and then ``padding_bytes`` zeros: a valid
    chunk (rosbags reads its messages from the front) that decompresses to gigabytes."""

    def compress(data: bytes) -> bytes:
        block = bytes(1 << 24)
        c = lz4.frame.LZ4FrameCompressor()
        parts = [c.begin(), c.compress(data)]
        parts += [c.compress(block) for _ in range(padding_bytes >> 24)]
        return b"".join([*parts, c.flush()])

    return compress


CAPPED_SCORE = """
    import sys
    from mapbench.cli import main
    from mapbench.logs.bagmap import read_bag_map
    try:
        read_bag_map(sys.argv[1])
    except Exception as e:
        print(type(e).__name__, str(e)[:300])
    else:
        print("read")
    sys.exit(main(["score", sys.argv[2], sys.argv[1]]))
"""


def test_a_chunk_bomb_is_refused_within_the_memory_cap(tmp_path: Path) -> None:
    # About 8 MB of LZ4 frame that decompresses to 1.5 GiB, more than the child's 1 GiB of
    # address space: rosbags' own decompression raised MemoryError (a traceback from the
    # CLI). Capped, the decoder stops at 256 MiB and the error names the chunk.
    bag = compressed_bag(tmp_path / "bomb.bag", "lz4", big_map, compressor=lz4_bomb(3 << 29))
    assert bag.stat().st_size < 16 << 20
    ideal = tmp_path / "ideal.yaml"
    from mapbench.grid import GridSpec, OccupancyGrid

    OccupancyGrid(np.zeros((4, 4), np.float32), GridSpec(0.1)).write(ideal)
    done = run_capped(CAPPED_SCORE, str(bag), str(ideal))
    first, *rest = done.stdout.splitlines()
    assert first.startswith("FileFormatError ") and "chunk 0 (lz4, at byte" in first, first
    assert "decompresses past the limit of 268435456 bytes" in first
    assert done.returncode == 1 and not rest, done.stdout
    err = done.stderr.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("mapbench: error: ") and "chunk 0" in err[0], err


# A ROS 1 bag and an MCAP file whose first record claims 2^40 (4 GiB - 16 for ROS 1) bytes:
# rosbags allocated the claimed length for the read, a MemoryError in the capped child (found
# by fuzz/fuzz_bag.py).
CLAIMED_LENGTH = {
    "claims.bag": b"#ROSBAG V2.0\n" + (0xFFFFFFF0).to_bytes(4, "little") + bytes(64),
    "claims.mcap": b"\x89MCAP0\r\n\x01" + (1 << 40).to_bytes(8, "little") + bytes(64),
}

CAPPED_READ = """
    import sys
    from mapbench.logs import read_log
    from mapbench.logs.bagmap import read_bag_map
    for read in (read_log, read_bag_map):
        try:
            read(sys.argv[1])
        except Exception as e:
            print(type(e).__name__, str(e)[:300])
        else:
            print("read")
"""


@pytest.mark.parametrize("name", sorted(CLAIMED_LENGTH))
def test_a_record_claiming_terabytes_is_one_error(tmp_path: Path, name: str) -> None:
    path = tmp_path / name
    path.write_bytes(CLAIMED_LENGTH[name])
    done = run_capped(CAPPED_READ, str(path))
    assert done.returncode == 0, done.stderr[-2000:]
    lines = done.stdout.splitlines()
    assert len(lines) == 2, done.stdout
    for line in lines:
        assert line.startswith(f"FileFormatError {path}: cannot read the bag: a record asks"), line


def test_a_message_definition_rosbags_cannot_parse_is_quoted_short(tmp_path: Path) -> None:
    # rosbags quoted the whole definition (2.7 kB here) in its error (found by fuzz_bag.py).
    path = compressed_bag(tmp_path / "run.bag", None, scans)
    # A separator line between the definitions of an Odometry connection's types, broken.
    path.write_bytes(path.read_bytes().replace(b"=" * 80, b"=" * 40 + b"q" + b"=" * 39))
    with pytest.raises(FileFormatError, match=r"cannot read the bag: .*\.\.\.\(\d+ chars\)") as e:
        read_rosbag(path)
    assert len(str(e.value)) < 500 and "\n" not in str(e.value)


def test_a_type_definition_rosbags_cannot_resolve_is_one_error(tmp_path: Path) -> None:
    # An MCAP whose schema names a type it does not define: rosbags' KeyError escaped
    # read_rosbag (found by fuzz_bag.py).
    from rosbags.rosbag2 import StoragePlugin
    from rosbags.rosbag2 import Writer as Writer2

    bag = BagWriter(tmp_path / "run", ros1=False)
    bag.writer = Writer2(tmp_path / "run", version=9, storage_plugin=StoragePlugin.MCAP)
    with bag:
        scans(bag)
    (mcap,) = (tmp_path / "run").glob("*.mcap")
    assert read_rosbag(mcap).steps == 2
    data = mcap.read_bytes()
    mcap.write_bytes(data.replace(b"TwistWithCovariance twist", b"TwistWithCowariance twist"))
    message = r"run\.mcap: cannot read the bag: rosbags failed with KeyError"
    with pytest.raises(FileFormatError, match=message):
        read_rosbag(mcap)


@pytest.mark.parametrize("codec", [None, "lz4"])
def test_a_chunk_whose_records_do_not_parse_is_one_error(
    tmp_path: Path, codec: str | None, capsys: pytest.CaptureFixture[str]
) -> None:
    # The index points 8 bytes short of each record: rosbags' ReaderError, raised while the
    # messages are read (not on opening, as AnyReaderError is), escaped (found by fuzz_bag.py).
    if codec is None:

        def shifted(data: bytes) -> bytes:
            return bytes(8) + data
    else:

        def shifted(data: bytes) -> bytes:
            return lz4.frame.compress(bytes(8) + data)

    path = compressed_bag(tmp_path / "run.bag", codec, scans, compressor=shifted)
    with pytest.raises(FileFormatError, match=r"run\.bag: cannot read the bag: "):
        read_rosbag(path)
    capsys.readouterr()
    assert main(["log", "info", str(path)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cannot read the bag: Header could not be read" in err[0], err


def test_whatever_else_rosbags_raises_is_one_error(tmp_path: Path) -> None:
    # An index position past 2^63 in the bag header: a ValueError from rosbags' seek, none of
    # its own error types (found by fuzz_bag.py, an OverflowError at another offset).
    path = compressed_bag(tmp_path / "run.bag", None, scans)
    data = bytearray(path.read_bytes())
    at = data.index(b"index_pos=") + len(b"index_pos=")
    data[at : at + 8] = b"\xff" * 8
    path.write_bytes(bytes(data))
    message = r"run\.bag: cannot read the bag: rosbags failed with ValueError: cannot fit"
    with pytest.raises(FileFormatError, match=message):
        read_rosbag(path)
    with pytest.raises(FileFormatError, match=message):
        read_bag_map(path)


def small_map(bag: BagWriter) -> None:
    write_map(bag, "/map", 1.0, np.zeros((4, 5), np.int8))


@pytest.mark.parametrize(
    ("fill", "field", "read"),
    [
        (small_map, b"Pose origin", read_bag_map),
        (scans, b"Pose pose", read_rosbag),
    ],
    ids=["map without origin", "odometry without pose"],
)
def test_messages_that_lack_their_types_fields_are_one_error(
    tmp_path: Path, fill: Callable[[BagWriter], None], field: bytes, read: Callable
) -> None:
    # A bag carries its own message definitions and rosbags builds the classes from them: a
    # map whose MapMetaData has no `origin` raised AttributeError out of read_bag_map (found
    # by fuzz_bag.py). The field is renamed in the MCAP's schema, at the same length (ROS 1
    # bags carry the definitions' MD5 too, which rosbags checks).
    from rosbags.rosbag2 import StoragePlugin
    from rosbags.rosbag2 import Writer as Writer2

    bag = BagWriter(tmp_path / "run", ros1=False)
    bag.writer = Writer2(tmp_path / "run", version=9, storage_plugin=StoragePlugin.MCAP)
    with bag:
        fill(bag)
    (path,) = (tmp_path / "run").glob("*.mcap")
    read(path)  # the bag as written reads
    data = path.read_bytes()
    assert field in data
    path.write_bytes(data.replace(field, field[:-1] + b"X"))
    with pytest.raises(FileFormatError, match=r"\.mcap: its messages lack the fields") as e:
        read(path)
    assert "AttributeError" in str(e.value) and "\n" not in str(e.value)
