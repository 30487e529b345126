#!/usr/bin/env bash
# Snapshot a running (or finished) campaign into the repository, so that its evidence survives the machine:
# DEST/runs.jsonl.gz (every finished row) and DEST/report.md with its plots (`campaign --report-only`).
#   bash scripts/campaign_snapshot.sh CAMPAIGN_DIR DEST "CAMPAIGN ARGS (without --out)"
# Resume on another machine: mkdir DIR && gunzip -c DEST/runs.jsonl.gz > DIR/runs.jsonl, then the same
# campaign command with --out DIR.
set -euo pipefail
src=$1 dest=$2 args=$3
mkdir -p "$dest"
tmp=$(mktemp -d)
# only whole lines: the campaign may be writing the last one
python3 - "$src/runs.jsonl" "$tmp/runs.jsonl" <<'PY'
import json, sys
with open(sys.argv[1], encoding="utf-8") as f, open(sys.argv[2], "w", encoding="utf-8") as out:
    for line in f:
        try:
            json.loads(line)
        except json.JSONDecodeError:
            continue
        out.write(line if line.endswith("\n") else line + "\n")
PY
gzip -9n -c "$tmp/runs.jsonl" > "$dest/runs.jsonl.gz"
# shellcheck disable=SC2086
hrc-localizer campaign $args --out "$tmp" --report-only > /dev/null
cp "$tmp/report.md" "$tmp"/*.png "$dest/"
rm -rf "$tmp"
echo "snapshot: $(gunzip -c "$dest/runs.jsonl.gz" | wc -l) runs -> $dest"
