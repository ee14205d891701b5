"""Moved to ``ewf_env.analysis.paper``; this path keeps old imports and ``python -m ewf_env.paper`` working."""

from .analysis.paper import *
from .analysis.paper import main

if __name__ == "__main__":
    raise SystemExit(main())
