#!/usr/bin/env bash
# Print the path of a Python >= 3.12 interpreter, or fail with a clear message.
# Order: $PYTHON, python3.13/python3.12 on PATH, pyenv's copies, plain python3.
set -u
ok() { "$1" -c 'import sys; sys.exit(0 if sys.version_info >= (3, 12) else 1)' 2>/dev/null; }
for c in "${PYTHON:-}" python3.13 python3.12 \
         $(ls -d "${PYENV_ROOT:-$HOME/.pyenv}"/versions/3.1[2-9]*/bin/python3 2>/dev/null | sort -rV) \
         python3; do
  [ -n "$c" ] || continue
  p=$(command -v "$c" 2>/dev/null) || continue
  if ok "$p"; then
    # pyenv shims answer for versions that are not selected: resolve to the real binary
    real=$("$p" -c 'import sys; print(sys.executable)' 2>/dev/null) && { echo "$real"; exit 0; }
  fi
done
echo "error: no Python >= 3.12 found (tried \$PYTHON, python3.13, python3.12, pyenv, python3)" >&2
exit 1
