"""atheris harness of the text log readers behind ``read_log``: the fuzzed bytes are a log
file, read with the format found from its content (CARMEN, mapbench's own header and
TRUEPOS lines, a Radish corrected log, a Udacity measurement file beside a valid poses file)."""

from logharness import MAX_BYTES, SCRATCH, check_log, read_log, run

PATH = SCRATCH / "run-measurement.txt"
# The Udacity reader takes the poses from the file named with "poses" for "measurement".
(SCRATCH / "run-poses.txt").write_text("".join(f"{t} {t * 10} 0 0\n" for t in range(0, 2000, 100)))


def test_one_input(data: bytes) -> None:
    PATH.write_bytes(data)
    check_log(lambda: read_log(PATH, max_bytes=MAX_BYTES))


if __name__ == "__main__":
    run(test_one_input)
