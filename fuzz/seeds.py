"""Writes each harness's seed corpus into ``sys.argv[1]`` (a scratch folder, never the repo)
from the real maps of the shared data folder (``MAPBENCH_SHARED_DATA``, default
``../shared/data`` beside the checkout): the YAML files, the PGM and PNG images, and each map
as a mapbench ``.npz``. Prints the folder of each corpus; writes nothing when the data is
absent (the harnesses then start from an empty corpus)."""

from __future__ import annotations

import os
import sys
from pathlib import Path

from mapbench import read_map, write_map


def main(out: Path) -> None:
    data = Path(
        os.environ.get("MAPBENCH_SHARED_DATA", Path(__file__).resolve().parents[2] / "shared/data")
    )
    corpora = {name: out / name for name in ("yaml", "pgm", "image", "npz")}
    for folder in corpora.values():
        folder.mkdir(parents=True, exist_ok=True)
    maps = sorted((data / "maps").glob("*.yaml")) if (data / "maps").is_dir() else []
    for path in maps:
        (corpora["yaml"] / path.name).write_bytes(path.read_bytes())
        write_map(read_map(path), corpora["npz"] / f"{path.stem}.npz")
    for path in sorted((data / "maps").glob("*.pgm")) if maps else []:
        (corpora["pgm"] / path.name).write_bytes(path.read_bytes())
    for path in sorted((data / "maps").glob("*.png")) if maps else []:
        (corpora["image"] / path.name).write_bytes(path.read_bytes())
    for name, folder in corpora.items():
        print(name, folder)


if __name__ == "__main__":
    main(Path(sys.argv[1]))
