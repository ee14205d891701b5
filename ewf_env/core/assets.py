"""Where the shipped scenarios and models are, whichever ``ewf_env`` Python imports.

The project keeps them at the top level (``assets/``), and the package ships them as
``ewf_env.assets`` (``pyproject.toml`` maps the one to the other). An installed ewf-env, editable
or not, finds them as that package. But after a plain ``pip install .``, a command run from the
checkout's root imports the checkout's ``ewf_env/`` (the current folder comes first on
``sys.path``), which has no ``assets`` package: then the checkout's own ``assets/`` is the answer,
the same files the wheel was built from.
"""

from __future__ import annotations

import importlib.resources
import importlib.util
from functools import cache
from pathlib import Path


@cache
def assets_dir() -> Path:
    """The folder holding ``scenarios/`` and ``models/``."""
    try:
        found = importlib.util.find_spec("ewf_env.assets") is not None
    except ModuleNotFoundError:
        found = False
    if found:
        return Path(str(importlib.resources.files("ewf_env.assets")))
    checkout = Path(__file__).resolve().parents[2] / "assets"
    if (checkout / "scenarios").is_dir():
        return checkout
    raise ModuleNotFoundError(
        "ewf_env's shipped scenarios and models are missing: neither the package ewf_env.assets nor a "
        f"checkout's {checkout} exists; reinstall ewf-env (pip install --force-reinstall ewf-env)",
        name="ewf_env.assets",
    )
