# Sourced by scripts/demo.sh and scripts/test.sh: create .venv (once) and install the project into it.
# Usage: . scripts/_venv.sh "EXTRAS"   (e.g. "plots" or "test,train,plots")
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
PYTHON=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  "$PYTHON" -m venv .venv
fi
.venv/bin/python -m pip install --quiet --disable-pip-version-check --upgrade pip
# torch is pinned to the CPU build that lies on disk on these machines (see pyproject.toml, extra "train")
.venv/bin/python -m pip install --quiet --disable-pip-version-check -e ".[$1]"
export PATH="$PWD/.venv/bin:$PATH"
