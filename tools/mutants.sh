#!/usr/bin/env bash
# The mutation job (issue 27): tools/mutants.py over the modules of tools/mutation_scope.toml,
# report in docs/mutation.md. Options: tools/mutants.sh --help; docs/testing.md, "Mutation job".
#
#   tools/mutants.sh                                   # every module (hours: docs/testing.md)
#   tools/mutants.sh --module localization --python-only
#   tools/mutants.sh --since origin/main               # only lines a diff touched
#
# PYTHON: the interpreter with nimscore's test dependencies and the built extension
# (default: python3 on PATH, e.g. an activated venv). The Rust half needs cargo-mutants
# (cargo install --locked cargo-mutants).
set -euo pipefail
cd "$(dirname "$0")/.."
exec "${PYTHON:-python3}" tools/mutants.py "$@"
