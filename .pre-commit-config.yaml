# pre-commit (https://pre-commit.com): `pre-commit install` once, then every commit runs
# the checks the suite runs (test_lint.py, test_typing.py, test_layers.py), from the
# project's own virtualenv (`make setup`), so the versions are the dev extra's and no hook
# environment is downloaded.  Run them all by hand: `pre-commit run --all-files`.
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff (ruff.toml)
        entry: .venv/bin/ruff check --force-exclude
        language: system
        types: [python]
      - id: mypy
        name: mypy (mypy.ini, lsmetro_ros/core)
        entry: .venv/bin/mypy
        language: system
        types: [python]
        files: ^lsmetro_ros/core/
        pass_filenames: false
      - id: lint-imports
        name: lint-imports (.importlinter, the layers)
        entry: .venv/bin/lint-imports
        language: system
        types: [python]
        files: ^lsmetro_ros/
        pass_filenames: false
