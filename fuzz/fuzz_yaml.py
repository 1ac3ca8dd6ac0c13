"""atheris harness of the map_server YAML reader: the fuzzed bytes are the YAML file, beside a
valid PGM it may name (``map.pgm``)."""

from harness import MAX_BYTES, SCRATCH, VALID_PGM, check, mapfiles, run

(SCRATCH / "map.pgm").write_bytes(VALID_PGM)
PATH = SCRATCH / "map.yaml"


def test_one_input(data: bytes) -> None:
    PATH.write_bytes(data)
    check(lambda: mapfiles.read_map(PATH, max_bytes=MAX_BYTES))


if __name__ == "__main__":
    run(test_one_input)
