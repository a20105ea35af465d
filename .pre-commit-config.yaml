# `make lint` before each commit: the same tools, from the project's .venv (`make install`), so no hook
# downloads anything. Set up once: .venv/bin/pre-commit install. Run by hand: .venv/bin/pre-commit run -a.
# CI does not run this file; it runs `make lint` itself (.ci/run), which is the same list.
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff (rules, complexity ≤ 10, ≤ 10 parameters; pyproject.toml)
        entry: .venv/bin/ruff check
        language: system
        types: [python]
        files: ^(firmware_py|sim_harness|policies|calibration|tests|tools)/
      - id: import-layers
        name: import layers (lint-imports, [tool.importlinter])
        entry: .venv/bin/lint-imports
        language: system
        pass_filenames: false
        types: [python]
      - id: function-length
        name: no function over 50 lines (tools/check_function_length.py)
        entry: .venv/bin/python tools/check_function_length.py
        language: system
        pass_filenames: false
        types: [python]
      - id: mypy
        name: mypy over firmware_py ([tool.mypy])
        entry: .venv/bin/mypy
        language: system
        pass_filenames: false
        types: [python]
      - id: annotation-coverage
        name: ≥ 90 % of firmware_py's functions fully annotated (tools/annotation_coverage.py)
        entry: .venv/bin/python tools/annotation_coverage.py firmware_py --min 0.9
        language: system
        pass_filenames: false
        types: [python]
