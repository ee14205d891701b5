"""The one place that says how to install what training needs (the ``train`` extra).

Stable-Baselines3 and torch are optional: ``ewf_env`` and the scripted baselines work without
them. Whatever needs them (``train.py``, ``ewf_env.training.vec_env`` / ``subproc`` /
``callbacks``, ``residual:`` policies in ``baselines.learned``) imports them inside
``with train_extra(what):`` or calls ``require_train(what)``, so a missing package is reported
with the command that installs it, not as a bare ``ModuleNotFoundError`` deep in a traceback.
"""

from __future__ import annotations

import importlib
import importlib.metadata
from collections.abc import Iterator
from contextlib import contextmanager
from types import ModuleType

TRAIN_MODULES = ("torch", "stable_baselines3", "safetensors")  # what the train extra provides (torch first)
DECLARED = {  # pyproject.toml's extras, for a checkout that was never installed
    "train": ["stable-baselines3>=2.9", "safetensors>=0.4", "tqdm", "rich", "tensorboard"],
    "rllib": ["ray[rllib]==2.60.0", "tensorboard"],
}


def extra_requirements(extra: str) -> list[str]:
    """The requirements of ewf-env's ``extra`` as the installed package declares them."""
    try:
        declared = importlib.metadata.requires("ewf-env") or []
    except importlib.metadata.PackageNotFoundError:
        declared = []
    found = [r.split(";")[0].strip() for r in declared if f'extra == "{extra}"' in r]
    return found or DECLARED[extra]


def install_hint(extra: str) -> str:
    """pip commands that install ``extra`` anywhere (ewf-env is not on a package index, so
    ``pip install 'ewf-env[train]'`` works only where pip can find the wheel)."""
    packages = " ".join(f"'{r}'" for r in extra_requirements(extra))
    return (
        "install torch first as the CPU build, pip install torch==2.13.0 (an unpinned torch pulls a "
        f"multi-GB CUDA build), then the {extra} extra's packages, pip install {packages} "
        f"(in a checkout: bash scripts/setup.sh test,{extra})"
    )


INSTALL_HINT = install_hint("train")


def missing_train_extra(exc: ModuleNotFoundError, what: str) -> ModuleNotFoundError:
    """A ``ModuleNotFoundError`` naming ``what`` needs the missing module and how to install it
    (raise it ``from exc``); ``exc`` itself if the missing module is not one the extra provides."""
    top = (exc.name or "").split(".")[0]
    if top not in TRAIN_MODULES:
        return exc
    return ModuleNotFoundError(f"{what} needs {top}, which is not installed: {INSTALL_HINT}", name=exc.name)


@contextmanager
def train_extra(what: str) -> Iterator[None]:
    """Imports inside this block that fail for want of torch or stable_baselines3 raise
    ``missing_train_extra``'s error instead (other missing modules propagate unchanged)."""
    try:
        yield
    except ModuleNotFoundError as exc:
        err = missing_train_extra(exc, what)
        if err is exc:
            raise
        raise err from exc


def require_train(what: str, modules: tuple[str, ...] = TRAIN_MODULES) -> list[ModuleType]:
    """Import ``modules`` (torch and stable_baselines3 by default) or raise a
    ``ModuleNotFoundError`` that names ``what`` needs them and the extra to install."""
    with train_extra(what):
        return [importlib.import_module(name) for name in modules]
