"""Moved to ``ewf_env.core.expert``; this path keeps old imports working."""

from .core.expert import *  # noqa: F403
