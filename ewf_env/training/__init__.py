"""Training support that is not an env: the learnability probe and the run diagnostics.

Imports Stable-Baselines3 only where a callback needs it (``diagnostics.DiagnosticsCallback``).
"""
