"""Moved to ``ewf_env.core.single_agent``; this path keeps old imports working."""

from .core.single_agent import *  # noqa: F403
