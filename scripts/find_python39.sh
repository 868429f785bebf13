#!/usr/bin/env bash
# Prints the path of a working Python 3.9 interpreter (phyre 0.2.2 has wheels only up to 3.9).
# The bare pyenv shim `python3.9` refuses to run unless a 3.9 version is selected, so ask pyenv.
set -euo pipefail
try() { [ -x "$1" ] && "$1" -c 'import sys; assert sys.version_info[:2] == (3, 9)' 2>/dev/null && { echo "$1"; exit 0; }; }
if [ -n "${PYTHON39:-}" ]; then try "$PYTHON39"; fi
if command -v pyenv >/dev/null; then
  prefix=$(pyenv prefix 3.9 2>/dev/null || true)
  [ -z "$prefix" ] && prefix=$(pyenv root)/versions/$(pyenv versions --bare 2>/dev/null | grep -E '^3\.9' | tail -n1)
  try "$prefix/bin/python3.9"
fi
for c in /usr/bin/python3.9 /usr/local/bin/python3.9; do try "$c"; done
echo "error: no Python 3.9 found (phyre 0.2.2 needs it). Install one (e.g. 'pyenv install 3.9.18') or set PYTHON39=/path/to/python3.9" >&2
exit 1
