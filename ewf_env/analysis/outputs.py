"""Output folders checked before anything is computed: a command that cannot write its results
says so at once (rc 2, naming the option), not after flying every episode."""

from __future__ import annotations

import os
from pathlib import Path


def _file_in_the_way(path: Path) -> Path | None:
    """``path`` or the nearest folder above it that exists and is not a folder, if any: what
    ``mkdir(parents=True)`` would fail on."""
    for p in (path, *path.parents):
        if p.exists():
            return None if p.is_dir() else p
    return None


def prepare_folder(path: str | Path, flag: str) -> Path:
    """Make the folder ``path`` and write a file in it, or raise ``ValueError`` naming ``flag``."""
    path = Path(path)
    blocked = _file_in_the_way(path)
    if blocked == path:
        raise ValueError(f"{flag} {path} is a file; give a folder")
    if blocked is not None:
        raise ValueError(f"{flag} {path}: {blocked} is a file, so no folder can be made under it; give a folder")
    probe = path / f".write-test-{os.getpid()}"
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise ValueError(f"{flag} {path} cannot be written: {exc.strerror or exc}") from None
    return path
