name: ci
on:
  push:
  pull_request:
jobs:
  test:
    runs-on: ubuntu-latest
    steps:
      - uses: actions/checkout@v4
      - id: setup-python
        uses: actions/setup-python@v5
        with:
          python-version: "3.12"
      - name: make test
        run: bash .ci/run
        env:
          PYTHON: ${{ steps.setup-python.outputs.python-path }}
