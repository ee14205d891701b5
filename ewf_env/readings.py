"""Moved to ``ewf_env.analysis.readings``; this path keeps old imports and ``python -m ewf_env.readings`` working."""

from .analysis.readings import *
from .analysis.readings import main

if __name__ == "__main__":
    raise SystemExit(main())
