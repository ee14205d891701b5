"""Files a run writes appear whole or not at all: written under a temporary name beside their
final one, then renamed (``os.replace`` is atomic on one file system). A full disk or a kill in
the middle leaves at most a ``.NAME.PID.tmp.SUFFIX`` file, never a truncated file under a name a
loader would take."""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A temporary path beside ``path`` with its suffix (SB3 appends ``.zip`` to a path without
    it) to write to; renamed onto ``path`` when the block ends, removed if it raises."""
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp{path.suffix}")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def write_text(path: str | Path, text: str) -> Path:
    """``Path(path).write_text(text)``, atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


def save_model(model, path: str | Path) -> Path:
    """``model.save(path)`` (an SB3 model), atomically."""
    with atomic_path(path) as tmp:
        model.save(tmp)
    return Path(path)
