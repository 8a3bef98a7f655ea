# Lint and format checks on every commit:  pip install -e ".[lint]" && pre-commit install
# All files at once:                      pre-commit run --all-files
# The hooks run the ruff of the lint extra (language: system), so that the hook, CI
# (.ci/run) and a developer's `ruff check .` are one version with one configuration
# (pyproject.toml), and no hook repository has to be fetched.
repos:
  - repo: local
    hooks:
      - id: ruff-check
        name: ruff check
        entry: ruff check --force-exclude
        language: system
        types_or: [python, pyi]
        require_serial: true
      - id: ruff-format
        name: ruff format
        entry: ruff format --force-exclude --check
        language: system
        types_or: [python, pyi]
        require_serial: true
