#!/bin/sh
# Print the path of a Python >= 3.12 interpreter, or explain how to get one and fail.
ok() { "$1" -c 'import sys; sys.exit(0 if sys.version_info >= (3, 12) else 1)' 2>/dev/null; }
for cand in "$PYTHON" python3.13 python3.12 python3; do
  [ -n "$cand" ] || continue
  p=$(command -v "$cand" 2>/dev/null) || continue
  if ok "$p"; then echo "$p"; exit 0; fi
done
# pyenv keeps interpreters that are not on PATH unless selected.
root="${PYENV_ROOT:-$HOME/.pyenv}"
for p in "$root"/versions/3.12*/bin/python "$root"/versions/3.13*/bin/python; do
  if [ -x "$p" ] && ok "$p"; then echo "$p"; exit 0; fi
done
echo "error: jaxmps needs Python >= 3.12 and none was found (tried \$PYTHON, python3.13, python3.12, python3, $root/versions/3.1[23]*)." >&2
echo "Install one (e.g. 'pyenv install 3.12', or your distribution's python3.12 package) or set PYTHON=/path/to/python3.12." >&2
exit 1
