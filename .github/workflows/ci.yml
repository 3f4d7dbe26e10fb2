# The project's test suite on a fresh machine: `.ci/run` installs everything (the package and
# its test extras into .venv, headless Chromium for the browser tests) and runs `make test`.
# The dev set of real logs (../shared/real_logs) is not in the repository: the tests that read
# it skip cleanly.
name: tests

on:
  push:
  pull_request:
  workflow_dispatch:

permissions:
  contents: read

concurrency:
  group: tests-${{ github.ref }}
  cancel-in-progress: true

jobs:
  test:
    runs-on: ubuntu-latest
    timeout-minutes: 45
    steps:
      - uses: actions/checkout@v4

      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
          cache: pip
          cache-dependency-path: pyproject.toml

      - name: Run the test suite
        run: .ci/run
