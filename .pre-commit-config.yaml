# pre-commit install  (once; then these run on every commit) — or: pre-commit run --all-files
# The same checks as the lint step of .ci/run; the versions match the `lint` extra of pyproject.toml.
repos:
  - repo: https://github.com/astral-sh/ruff-pre-commit
    rev: v0.17.7
    hooks:
      - id: ruff-check
        args: [--fix]
      - id: ruff-format
  - repo: local
    hooks:
      # mypy runs in the project's own environment (it needs numpy, pydantic, ... and the
      # pydantic plugin), on the module list of [tool.mypy] files, not on the staged files
      - id: mypy
        name: mypy
        entry: mypy
        language: system
        pass_filenames: false
        types: [python]
  - repo: https://github.com/pre-commit/pre-commit-hooks
    rev: v5.0.0
    hooks:
      - id: check-toml
      - id: check-yaml
