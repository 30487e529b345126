#!/usr/bin/env bash
# Set up (runtime + training extra + test tools) and run the whole test suite.
# pytest exits 5 when it collects no test: that is a failure here, like any non-zero exit.
set -euo pipefail
. "$(dirname "$0")/_venv.sh" "test,train,plots,live,campaign"
python -m pytest -q "$@"
