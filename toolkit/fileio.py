"""Atomic file output (a reader never sees a half-written file), and UTF-8 input whose
errors name the file, line and column."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from toolkit.errors import OutputError, ParseError


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder and a rename."""
    target = Path(path)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    except OSError as e:
        raise OutputError(f"{target}: cannot write: {e.strerror}") from None
    try:
        # mkstemp creates the file private (0600); give it the usual umask-based mode.
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except OSError as e:
        Path(tmp).unlink(missing_ok=True)
        raise OutputError(f"{target}: cannot write: {e.strerror}") from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write_text(path: str | os.PathLike[str], text: str) -> None:
    """Text version of :func:`atomic_write_bytes` (UTF-8)."""
    atomic_write_bytes(path, text.encode("utf-8"))


def read_utf8(path: str | os.PathLike[str], what: str = "text") -> str:
    """The text of ``path``, which must be UTF-8: a :class:`ParseError` naming the line and
    column of the first byte that is not, or an unreadable file.

    >>> import tempfile, os
    >>> with tempfile.NamedTemporaryFile("wb", suffix=".hoa", delete=False) as f:
    ...     _ = f.write(b"HOA: v1\\nname: \\xff")
    >>> try:
    ...     read_utf8(f.name, "HOA")
    ... except ParseError as e:
    ...     print(str(e).replace(f.name, "FILE"))
    FILE:2:7: not UTF-8 text (HOA files are UTF-8)
    >>> os.unlink(f.name)
    """
    try:
        data = Path(path).read_bytes()
    except OSError as e:
        raise ParseError(f"cannot read: {e.strerror}", file=str(path)) from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        row = data[:e.start].count(b"\n") + 1
        col = e.start - (data.rfind(b"\n", 0, e.start) + 1) + 1
        raise ParseError(f"not UTF-8 text ({what} files are UTF-8)", file=str(path), line=row,
                         column=col) from None
