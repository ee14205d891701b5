# pre-commit install   (the dev extra: pip install -e ".[dev]"); runs the ruff pinned in pyproject.toml,
# so commit with the venv active (source .venv/bin/activate): language "system" uses the ruff on PATH
repos:
  - repo: local
    hooks:
      - id: ruff-check
        name: ruff check
        entry: ruff check --fix
        language: system
        types: [python]
      - id: ruff-format
        name: ruff format
        entry: ruff format
        language: system
        types: [python]
