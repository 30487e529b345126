#!/usr/bin/env bash
# Set up (runtime only, no PyTorch) and run the demo on the embedded default scenario / the real UTIL log.
set -euo pipefail
. "$(dirname "$0")/_venv.sh" "plots"
hrc-localizer demo "$@"
