# Contributor hooks: pip install pre-commit && pre-commit install
# CI (.ci/run) runs the same checks on the whole tree; configuration lives in pyproject.toml.
repos:
  - repo: https://github.com/astral-sh/ruff-pre-commit
    rev: v0.17.7
    hooks:
      - id: ruff-check
        args: [--fix]
      # The code base is not ruff-formatted; enable once it is.
      # - id: ruff-format
  - repo: local
    hooks:
      # mypy and lint-imports need the project and its dependencies importable:
      # run them from the project's environment (pip install -e '.[test,lint]').
      - id: mypy
        name: mypy
        entry: mypy
        language: system
        types: [python]
        pass_filenames: false   # checks the targets configured in [tool.mypy]
      - id: import-linter
        name: import-linter (architecture contracts)
        entry: lint-imports
        language: system
        types: [python]
        pass_filenames: false
