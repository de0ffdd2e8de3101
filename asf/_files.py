"""Reading text files from the outside: regular files only, with a size cap, UTF-8."""

from __future__ import annotations

import os
import stat

__all__ = ["read_text_capped"]


def read_text_capped(path: str | os.PathLike[str], max_bytes: int, what: str = "file") -> str:
    """The text of ``path``, refusing anything that is not a regular UTF-8 file of at most
    ``max_bytes`` bytes (a leading UTF-8 byte-order mark is dropped).

    Devices, pipes and sockets are refused before they are opened, so ``/dev/zero`` or a FIFO
    never blocks or fills memory.

    Raises
    ------
    FileNotFoundError
        If there is no such file.
    ValueError
        If it is a folder, not a regular file, too large, or not UTF-8 (the message names
        ``what``, the path and the problem).
    OSError
        If it cannot be read.
    """
    name = os.fspath(path)
    st = os.stat(name)
    if stat.S_ISDIR(st.st_mode):
        raise ValueError(f"{what} {name!r} is a directory, not a file")
    if not stat.S_ISREG(st.st_mode):
        raise ValueError(
            f"{what} {name!r} is not a regular file (a device, a pipe or a socket); give a text "
            "file"
        )
    if st.st_size > max_bytes:
        raise ValueError(
            f"{what} {name!r} has {st.st_size:,} bytes, more than allowed ({max_bytes:,})"
        )
    with open(name, "rb") as fh:
        data = fh.read(max_bytes + 1)
    if len(data) > max_bytes:
        raise ValueError(f"{what} {name!r} grew beyond {max_bytes:,} bytes while being read")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{what} {name!r} is not UTF-8 text (byte {exc.start})") from None
