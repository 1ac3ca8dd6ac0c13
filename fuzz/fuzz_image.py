"""atheris harness of the images decoded by Pillow (PNG and the rest), through a valid map_server
YAML that names the fuzzed file ``map.png``."""

from harness import MAX_BYTES, SCRATCH, check, mapfiles, run

PATH = SCRATCH / "map.png"
YAML = SCRATCH / "png.yaml"
YAML.write_text(
    "image: map.png\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: 0\n"
    "occupied_thresh: 0.65\nfree_thresh: 0.196\n"
)


def test_one_input(data: bytes) -> None:
    PATH.write_bytes(data)
    check(lambda: mapfiles.read_map(YAML, max_bytes=MAX_BYTES))


if __name__ == "__main__":
    run(test_one_input)
