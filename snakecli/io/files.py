"""Writing user-named output files: one clear error line, atomic replacement, the usual mode."""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path
from typing import Iterator

from snakecli.errors import InputError


def umask() -> int:
    """The process umask (read without changing it for longer than the call)."""
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def output_file(path: str | os.PathLike, what: str = "output") -> Iterator[None]:
    """Turn an OS error while writing ``path`` into one :class:`InputError` line naming the file.

    >>> with output_file("/nonexistent-dir/x.csv", "--csv"):
    ...     raise FileNotFoundError(2, "No such file or directory")
    Traceback (most recent call last):
    snakecli.errors.InputError: --csv /nonexistent-dir/x.csv: cannot write it (No such file or directory); choose a folder you can write to
    """
    try:
        yield
    except OSError as exc:
        reason = exc.strerror or exc.__class__.__name__
        raise InputError(f"{what} {path}: cannot write it ({reason}); choose a folder you can write to") from None


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` under a temporary name beside ``path`` and move it into place (LF newlines,
    mode 0666 & ~umask); on failure nothing is left and an existing file is untouched."""
    p = Path(path)
    with output_file(p):
        p.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".part", dir=p.parent)
        try:
            os.chmod(tmp, 0o666 & ~umask())
            with os.fdopen(fd, "w", newline="\n") as fh:
                fh.write(text)
            os.replace(tmp, p)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
