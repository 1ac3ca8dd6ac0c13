"""atheris harness of the PGM reader (P2 and P5), through :func:`mapbench.read_pgm`."""

from harness import MAX_BYTES, SCRATCH, check, mapfiles, run

PATH = SCRATCH / "map.pgm"


def test_one_input(data: bytes) -> None:
    PATH.write_bytes(data)
    check(lambda: mapfiles.read_pgm(PATH, max_bytes=MAX_BYTES))


if __name__ == "__main__":
    run(test_one_input)
