"""A file given to read (an option's, a shape's offsets): checked by its type and size before it is opened,
since reading a FIFO may block for ever and a device or a huge file may never end or fill the memory."""

from __future__ import annotations

import stat
from pathlib import Path

KIB, MIB, GIB = 1024, 1024 ** 2, 1024 ** 3


def check_input_file(text: str, max_bytes: int, what: str = "file") -> None:
    """ValueError (one line, naming ``text``) unless it names an existing regular file of at most
    ``max_bytes``."""
    try:
        st = Path(text).stat()
    except FileNotFoundError:
        raise ValueError(f"{text!r}: no such file") from None
    except OSError as e:
        raise ValueError(f"{text!r}: cannot read it ({e.strerror or e})") from None
    if stat.S_ISDIR(st.st_mode):
        raise ValueError(f"{text!r} is a folder, not a file")
    if not stat.S_ISREG(st.st_mode):
        raise ValueError(f"{text!r} is not a regular file (a FIFO, a device or a socket): give a {what} saved as a file")
    if st.st_size > max_bytes:
        raise ValueError(f"{text!r} holds {st.st_size} bytes, more than a {what} may ({size_text(max_bytes)})")


def size_text(n: int) -> str:
    """``n`` bytes in the largest whole unit (GiB, MiB, KiB)."""
    for unit, size in (("GiB", GIB), ("MiB", MIB), ("KiB", KIB)):
        if n >= size:
            return f"{n / size:g} {unit}"
    return f"{n} bytes"


def read_text_file(path: str | Path, what: str = "file") -> str:
    """The UTF-8 text of ``path``; :class:`gcs.files.errors.FileFormatError` (one line naming the file and,
    for bytes that are not text, where the first one is) when it cannot be read or is not text."""
    from gcs.files.errors import FileFormatError

    p = Path(path)
    try:
        return p.read_text(encoding="utf-8")
    except OSError as e:
        raise FileFormatError(f"cannot read the {what} {p}: {e.strerror or e}") from None
    except UnicodeDecodeError as e:
        raise FileFormatError(f"{p}: byte {e.object[e.start]:#04x} at offset {e.start} is not UTF-8 text: "
                              f"this is no {what}") from None
