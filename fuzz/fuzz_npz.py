"""atheris harness of the mapbench ``.npz`` reader."""

from harness import MAX_BYTES, SCRATCH, check, mapfiles, run

PATH = SCRATCH / "map.npz"


def test_one_input(data: bytes) -> None:
    PATH.write_bytes(data)
    check(lambda: mapfiles.read_map(PATH, max_bytes=MAX_BYTES))


if __name__ == "__main__":
    run(test_one_input)
