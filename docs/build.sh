#!/usr/bin/env bash
# Build the documentation site: docs/_build/html/index.html. Warnings are errors; the
# notebooks are executed (a failing cell fails the build); the API reference is regenerated.
# docs/conf.py installs MathJax with npm into docs/_vendor on first use (OPTNAV_DOCS_MATHJAX=cdn
# skips that; =local makes a missing local copy an error).
set -euo pipefail
cd "$(dirname "$0")/.."
start=$SECONDS
python -m sphinx -W --keep-going -b html docs docs/_build/html "$@"
echo "docs: built in $((SECONDS - start)) s -> docs/_build/html/index.html"
