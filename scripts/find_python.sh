#!/usr/bin/env bash
# Print the path of a working Python 3.12 interpreter, or explain and fail.
# pyenv shims answer "command not found" for python3.12 when the global version
# is another one, so try the real interpreter paths too.
set -u
try() { "$@" -c 'import sys, ssl, venv; assert sys.version_info[:2] == (3, 12)' >/dev/null 2>&1; }
if [ -n "${PYTHON312:-}" ] && try "$PYTHON312"; then echo "$PYTHON312"; exit 0; fi
for cand in python3.12 /usr/bin/python3.12 /usr/local/bin/python3.12; do
  if try "$cand"; then command -v "$cand"; exit 0; fi
done
if command -v pyenv >/dev/null 2>&1; then
  for cand in "$(pyenv root)"/versions/3.12*/bin/python3.12; do
    if [ -x "$cand" ] && try "$cand"; then echo "$cand"; exit 0; fi
  done
fi
echo "error: Python 3.12 not found. Install it (e.g. 'pyenv install 3.12' or your OS package) or set PYTHON312=/path/to/python3.12" >&2
exit 1
