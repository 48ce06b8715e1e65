#!/usr/bin/env bash
# Checks that the README's three builds — the CLI (main job), the Rust tests and the Python
# extension — resolve the same features for every dependency they share, so that each one
# is compiled once for all three. A difference is closed in
# crates/moonhop-workspace-hack/Cargo.toml. Reads Cargo.lock only: no compilation.
set -euo pipefail
cd "$(dirname "$0")/.."
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
resolve() {  # name, cargo tree arguments...
  local out="$tmp/$1"
  shift
  cargo tree "$@" -f '{p} [{f}]' --prefix none --locked -q |
    sed 's/ (\*)$//; s/ (proc-macro)//; s/ ([^)]*)$//' | sort -u >"$out"
}
resolve cli -p moonhop-cli -e no-dev
resolve tests --workspace --exclude moonhop-py
resolve extension -p moonhop-py -e no-dev
python3 - "$tmp" <<'PY'
import sys
from pathlib import Path

def load(p):
    d = {}
    for line in Path(p).read_text().splitlines():
        if line.strip():
            name, version = line.split()[:2]
            d.setdefault((name, version), set()).add(line.strip())
    return d

builds = {b: load(Path(sys.argv[1]) / b) for b in ("cli", "tests", "extension")}
bad = 0
names = list(builds)
for i, a in enumerate(names):
    for b in names[i + 1:]:
        for key in sorted(set(builds[a]) & set(builds[b])):
            if builds[a][key] != builds[b][key]:
                bad += 1
                print(f"{key[0]} {key[1]}: {a} {sorted(builds[a][key])} vs {b} {sorted(builds[b][key])}")
shared = len(set(builds["cli"]) & set(builds["extension"]))
if bad:
    print(f"{bad} shared dependencies resolve different features: see crates/moonhop-workspace-hack")
    sys.exit(1)
print(f"features unified: {shared} dependencies shared by the CLI and the extension, "
      f"{len(builds['tests'])} in the test build, no difference")
PY
