# The same checks as .ci/lint (CI runs that script; this runs them on every commit).
# Set up once with:  pip install -e ".[dev]" && pre-commit install
# mypy runs from the project venv (language: system) so it sees numpy/gymnasium/scipy types.
repos:
  - repo: local
    hooks:
      - id: ruff-check
        name: ruff check
        entry: ruff check --force-exclude
        language: system
        types_or: [python, pyi]
      - id: ruff-format
        name: ruff format --check
        entry: ruff format --check --force-exclude
        language: system
        types_or: [python, pyi]
      - id: mypy
        name: mypy (vehgym/)
        entry: mypy
        language: system
        pass_filenames: false
        types_or: [python, pyi]
