"""Run files: written whole or not at all, and read without running code unless trusted.

Writing: under a temporary name beside the final one, then renamed (``os.replace`` is atomic on
one file system). A full disk or a kill in the middle leaves at most a ``.NAME.PID.tmp.SUFFIX``
file, never a truncated file under a name a loader would take.

Reading: the safe formats (``training.policy_file``, ``training.stats``' JSON, config.json) are
data only. SB3's ``.zip`` and pickles run code when read; loaders refuse them with
``UntrustedFileError`` unless asked with ``trust=True`` (``--trust-model`` on a command line)."""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

TRUST_HINT = (
    "reading it runs whatever code the file names. Convert a file you trust once "
    "(python -m ewf_env.training.policy_file MODEL.zip, python -m ewf_env.training.stats STATS.pkl) "
    "or pass trust=True (--trust-model on the command line) for a file you trust"
)


MAX_JSON_BYTES = 16 * 2**20  # a run's JSON is kilobytes


def _unique(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    keys = [k for k, _ in pairs]
    twice = sorted({k for k in keys if keys.count(k) > 1})
    if twice:
        raise ValueError(f"key(s) {twice} given twice")
    return dict(pairs)


def read_json(path: str | Path, max_bytes: int = MAX_JSON_BYTES) -> Any:
    """A run's JSON file (model.json, config.json): a regular file of at most ``max_bytes``, no key
    twice, not nested without end; ``FileNotFoundError`` or ``ValueError``, naming the file."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file" if not path.exists() else f"{path}: not a regular file")
    if path.stat().st_size > max_bytes:
        raise ValueError(f"{path}: {path.stat().st_size:,} bytes, more than {max_bytes:,}")
    try:
        return json.loads(path.read_text(encoding="utf-8"), object_pairs_hook=_unique)
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: not valid JSON ({exc})") from None
    except RecursionError:
        raise ValueError(f"{path}: nested too deep") from None
    except ValueError as exc:  # a key twice
        raise ValueError(f"{path}: {exc} (JSON would keep the last silently)") from None


def convert_main(convert: Callable[[str], Path], usage: str) -> int:
    """A converter's command line (``python -m ewf_env.training.policy_file`` / ``.stats``): every
    argument converted, or an error naming it (rc 1); no argument or ``--help``: the usage."""
    argv = sys.argv[1:]
    if not argv or argv[0] in ("-h", "--help"):
        print(usage)
        return 0 if argv else 2
    rc = 0
    for arg in argv:
        try:
            print(f"{arg} -> {convert(arg)}")
        except Exception as exc:  # a corrupt or missing file raises anything: name it, go on
            print(f"error: {arg}: {type(exc).__name__}: {exc}", file=sys.stderr)
            rc = 1
    return rc


class UntrustedFileError(ValueError):
    """A pickle or an SB3 ``.zip`` was to be read without ``trust=True``."""


def refuse_untrusted(path: str | Path, what: str) -> UntrustedFileError:
    """The error for reading ``path`` (``what``: "an SB3 model .zip", "a pickle") untrusted."""
    return UntrustedFileError(f"{path}: {what} holds pickled data, and {TRUST_HINT}")


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A temporary path beside ``path`` with its suffix (SB3 appends ``.zip`` to a path without
    it) to write to; renamed onto ``path`` when the block ends, removed if it raises."""
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp{path.suffix}")
    try:
        yield tmp
        if tmp.exists():  # some writers (safetensors) create 0600 files: the umask's mode, as open() gives
            umask = os.umask(0)
            os.umask(umask)
            tmp.chmod(0o666 & ~umask)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def write_text(path: str | Path, text: str) -> Path:
    """``Path(path).write_text(text)``, atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)
