"""Running a snippet of Python in a child process whose address space is capped
(``RLIMIT_AS``), for the tests of decompression bombs and huge allocations: a limit that is
not checked before the memory is spent shows up as a MemoryError or a crash of the child, never
as a test suite taken down by the kernel's out-of-memory killer."""

from __future__ import annotations

import io
import os
import subprocess
import sys
import textwrap

#: The cap [bytes]: enough for the interpreter with NumPy, Pillow and mapbench loaded (about
#: 0.1 GiB of address space with one BLAS thread), far below what any bomb decodes to.
CAP_BYTES = 1 << 30  # 1 GiB


def _cap() -> None:
    import resource

    resource.setrlimit(resource.RLIMIT_AS, (CAP_BYTES, CAP_BYTES))


def run_capped(code: str, *args: str, timeout_s: float = 120) -> subprocess.CompletedProcess[str]:
    """Runs ``code`` (dedented) as ``python -c`` with ``args`` in ``sys.argv[1:]``, under
    :data:`CAP_BYTES` of address space and with one BLAS/OpenMP thread."""
    env = {
        **os.environ,
        "OPENBLAS_NUM_THREADS": "1",
        "OMP_NUM_THREADS": "1",
        "RAYON_NUM_THREADS": "1",
    }
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code), *args],
        capture_output=True,
        text=True,
        timeout=timeout_s,
        env=env,
        preexec_fn=_cap,
        check=False,
    )


#: A child that reads the map file ``sys.argv[1]`` and prints the error's type and message,
#: or ``read`` when it reads.
READ_MAP = """
    import sys
    from mapbench import read_map
    try:
        read_map(sys.argv[1])
    except Exception as e:
        print(type(e).__name__, str(e)[:300])
    else:
        print("read")
"""


def png_bomb(path: os.PathLike[str] | str, width: int, height: int) -> None:
    """A 1-bit all-black PNG of ``width`` x ``height`` pixels, written a row at a time: about
    20 KB on disk for 12000 x 12000 pixels (within Pillow's own bomb limit), which Pillow
    decodes to 144 MB and a reader that is not careful turns into gigabytes."""
    import struct
    import zlib

    def chunk(kind: bytes, data: bytes) -> bytes:
        body = kind + data
        return struct.pack(">I", len(data)) + body + struct.pack(">I", zlib.crc32(body))

    row = b"\x00" + bytes((width + 7) // 8)  # filter byte 0, then the packed bits
    z = zlib.compressobj(9)
    idat = b"".join(z.compress(row) for _ in range(height)) + z.flush()
    ihdr = struct.pack(">IIBBBBB", width, height, 1, 0, 0, 0, 0)  # 1 bit, greyscale
    with open(path, "wb") as f:
        f.write(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", idat))
        f.write(chunk(b"IEND", b""))


def npz_bomb(path: os.PathLike[str] | str, rows: int, cols: int) -> None:
    """A mapbench ``.npz`` whose float64 occupancy holds ``rows`` x ``cols`` zeros (``cols`` a
    multiple of 16384), about 1 MB on disk for 2**27 cells, 1 GiB decoded. The deflate stream
    is one compressed block of zeros repeated (a full flush makes every copy identical), so it
    is written in a fraction of a second and never held in memory."""
    import struct
    import zipfile
    import zlib

    import numpy as np

    small = {
        "format.npy": np.array("mapbench-grid-1"),
        "resolution_m.npy": np.array(0.05),
        "origin.npy": np.zeros(3),
    }
    with zipfile.ZipFile(path, "w") as z:
        for name, array in small.items():
            with z.open(name, "w") as f:
                np.lib.format.write_array(f, array)
    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(
        header, {"descr": "<f8", "fortran_order": False, "shape": (rows, cols)}
    )
    head = header.getvalue()
    block = bytes(1 << 17)  # 16384 float64 zeros
    n_blocks = rows * cols * 8 // len(block)
    deflate = zlib.compressobj(9, zlib.DEFLATED, -15)
    first = deflate.compress(head) + deflate.flush(zlib.Z_FULL_FLUSH)
    piece = deflate.compress(block) + deflate.flush(zlib.Z_FULL_FLUSH)
    last = deflate.flush(zlib.Z_FINISH)
    crc = zlib.crc32(head)
    for _ in range(n_blocks):
        crc = zlib.crc32(block, crc)
    size = len(head) + n_blocks * len(block)
    packed = len(first) + n_blocks * len(piece) + len(last)
    name = b"occupancy.npy"
    with open(path, "r+b") as f:
        # Append the member after the others and rewrite the central directory with it.
        with zipfile.ZipFile(f) as z:
            infos = z.infolist()
            offset = z.start_dir
        f.seek(offset)
        local = struct.pack(
            "<IHHHHHIIIHH", 0x04034B50, 20, 0, 8, 0, 0, crc, packed, size, len(name), 0
        )
        f.write(local + name + first)
        for _ in range(n_blocks):
            f.write(piece)
        f.write(last)
        directory = f.tell()
        entries = [
            (
                i.filename.encode(),
                i.CRC,
                i.compress_size,
                i.file_size,
                i.header_offset,
                i.compress_type,
            )
            for i in infos
        ] + [(name, crc, packed, size, offset, 8)]
        for fname, ecrc, csize, usize, where, method in entries:
            f.write(
                struct.pack(
                    "<IHHHHHHIIIHHHHHII",
                    0x02014B50,
                    20,
                    20,
                    0,
                    method,
                    0,
                    0,
                    ecrc,
                    csize,
                    usize,
                    len(fname),
                    0,
                    0,
                    0,
                    0,
                    0,
                    where,
                )
                + fname
            )
        end = f.tell()
        f.write(
            struct.pack(
                "<IHHHHIIH",
                0x06054B50,
                0,
                0,
                len(entries),
                len(entries),
                end - directory,
                directory,
                0,
            )
        )
        f.truncate()
