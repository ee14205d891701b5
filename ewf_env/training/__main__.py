"""``python -m ewf_env.training``: train.py's program (``ewf_env.training.cli``)."""

from .cli import main

raise SystemExit(main())
