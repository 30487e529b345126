# Sourced by scripts/demo.sh and scripts/test.sh: create .venv (once), install the project into it (again
# only when pyproject.toml or the extras asked for changed), and put it first on PATH.
# Usage: . scripts/_venv.sh "EXTRAS"   (e.g. "plots" or "test,train,plots")
# A second run installs nothing, so it works without a package index.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
PYTHON=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  "$PYTHON" -m venv .venv
fi
# the stamp says which pyproject.toml (sha256) was installed with which extras; an install whose extras
# include the ones asked for (test.sh's include demo.sh's) serves as it is
stamp=.venv/.hrc-installed
have_sha="" have_extras=""
if [ -f "$stamp" ]; then read -r have_sha have_extras < "$stamp" || true; fi
want_sha=$(sha256sum pyproject.toml | cut -d' ' -f1)
installed=0
if [ "${have_sha:-}" = "$want_sha" ]; then
  installed=1
  for extra in ${1//,/ }; do
    [[ ",${have_extras:-}," == *",$extra,"* ]] || installed=0
  done
fi
if [ $installed -eq 0 ]; then
  # torch is pinned to the CPU build that lies on disk on these machines (pyproject.toml, extra "train")
  .venv/bin/python -m pip install --quiet --disable-pip-version-check -e ".[$1]"
  echo "$want_sha $1" > "$stamp"
fi
export PATH="$PWD/.venv/bin:$PATH"
