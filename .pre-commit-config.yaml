# Contributors: `make install`, then `.venv/bin/pre-commit install`. The hooks run the project's own
# pinned ruff and mypy from .venv (the `lint` extra), so a commit is checked exactly as `make lint` is.
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff
        entry: .venv/bin/ruff check --force-exclude
        language: system
        types_or: [python, jupyter]
      - id: mypy
        name: mypy
        entry: .venv/bin/mypy
        language: system
        types: [python]
        pass_filenames: false
