"""Helpers shared by the subcommands: consoles, output names, JSON printing."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

from rich.console import Console

#: Human output goes to stderr when --json asks stdout for machine output.
console = Console(stderr=False, highlight=False)
err_console = Console(stderr=True, highlight=False)


def default_output(source: Path, suffix: str, *, strip: tuple[str, ...] = ()) -> Path:
    """``paths/square.csv`` → ``paths/square.<suffix>``; strips known suffixes like ``.plan``."""
    stem = source.name
    for ext in (".csv", ".mcap", ".txt") + strip:
        if stem.endswith(ext):
            stem = stem[: -len(ext)]
    for ext in strip:
        if stem.endswith(ext):
            stem = stem[: -len(ext)]
    return source.with_name(f"{stem}{suffix}")


def check_output(path: Path) -> None:
    """Refuse an output whose folder is missing or not writable, before any work is done."""
    import os

    from snakecli.errors import InputError

    folder = path.parent
    if not folder.exists():
        raise InputError(f"{path}: the folder {folder} does not exist; create it or choose another output")
    if not folder.is_dir():
        raise InputError(f"{path}: cannot write it: {folder} is not a folder")
    if not os.access(folder, os.W_OK):
        raise InputError(f"{path}: cannot write it: the folder {folder} is not writable")


def print_json(data: Any) -> None:
    sys.stdout.write(json.dumps(data, indent=2, sort_keys=False) + "\n")
    sys.stdout.flush()
