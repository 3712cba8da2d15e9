"""Reading a text input file (trajectory CSV, CCSDS KVN) with errors that name file and line.

UTF-8, with an optional byte-order mark (spreadsheets write one; ``codecs.BOM_UTF8`` is
dropped, as Python's ``utf-8-sig`` codec does). A byte that is not UTF-8 (a Latin-1 ``é``)
is an error naming the file, the line and the byte offset, not a bare UnicodeDecodeError.

>>> import tempfile, pathlib
>>> p = pathlib.Path(tempfile.mkdtemp()) / "t.csv"
>>> _ = p.write_bytes(b"a\\nb\\xe9\\n")
>>> try:
...     read_text_lines(p, ValueError, "trajectory")
... except ValueError as err:
...     print(str(err).split(":", 1)[1])
2: byte 0xe9 at offset 3 is not UTF-8; the trajectory must be UTF-8 text
"""

from __future__ import annotations

import codecs
from pathlib import Path

__all__ = ["read_text_lines"]


def read_text_lines(path: str | Path, error: type[Exception], what: str) -> list[str]:
    """The lines of ``path`` decoded as UTF-8 (BOM allowed); problems raise ``error``."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as err:
        raise error(f"{p}: cannot read the {what}: {err.strerror}") from err
    if data.startswith(codecs.BOM_UTF8):
        data = data[len(codecs.BOM_UTF8):]
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as err:
        line = data.count(b"\n", 0, err.start) + 1
        raise error(
            f"{p}:{line}: byte 0x{data[err.start]:02x} at offset {err.start} is not UTF-8; "
            f"the {what} must be UTF-8 text"
        ) from None
    return text.splitlines()
