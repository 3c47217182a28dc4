# Local hooks only (nothing is downloaded): the venv's ruff and mypy, as `.ci/run` runs them.
# Set up once with `.venv/bin/pre-commit install`.
repos:
  - repo: local
    hooks:
      - id: ruff-check
        name: ruff check
        entry: ruff check
        language: system
        types: [python]
      - id: ruff-format
        name: ruff format --check
        entry: ruff format --check
        language: system
        types: [python]
      - id: mypy
        name: mypy wganvo
        entry: mypy
        language: system
        pass_filenames: false
        files: ^(wganvo/|pyproject\.toml$)
