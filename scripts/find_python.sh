#!/usr/bin/env bash
# Print the path of a working Python 3.12 interpreter, or fail with a message.
#
# Order of search:
#   1. $PYTHON, if set. If it does not run or is not 3.12, say so on stderr
#      and fall through to the next steps (an explicit but wrong PYTHON is a
#      warning, not an error, so that a stale variable never blocks a build).
#   2. python3.12 on PATH, if it actually runs (a pyenv shim on PATH fails
#      unless a 3.12 version is selected, so "exists" is not enough).
#   3. pyenv: each installed version whose name starts with 3.12, resolved
#      with `PYENV_VERSION=<v> pyenv which python3.12`.
# Exit status 1 if none of these gives a working Python 3.12.
set -u

is_py312() {
    # True if "$1" runs and reports version 3.12.
    "$1" -c 'import sys; sys.exit(0 if sys.version_info[:2] == (3, 12) else 1)' \
        >/dev/null 2>&1
}

resolve() {
    # Absolute path of an interpreter given as a path or a command name.
    local p
    p=$(command -v "$1" 2>/dev/null) || return 1
    case "$p" in
        /*) echo "$p" ;;
        *) echo "$(cd "$(dirname "$p")" && pwd)/$(basename "$p")" ;;
    esac
}

if [ -n "${PYTHON:-}" ]; then
    cand=$(resolve "$PYTHON")
    if [ -n "$cand" ] && is_py312 "$cand"; then
        echo "$cand"
        exit 0
    fi
    echo "find_python.sh: PYTHON=$PYTHON is not a working Python 3.12; looking elsewhere" >&2
fi

cand=$(resolve python3.12)
if [ -n "$cand" ] && is_py312 "$cand"; then
    echo "$cand"
    exit 0
fi

if command -v pyenv >/dev/null 2>&1; then
    for v in $(pyenv versions --bare 2>/dev/null); do
        case "$v" in
            3.12*)
                cand=$(PYENV_VERSION="$v" pyenv which python3.12 2>/dev/null)
                if [ -n "$cand" ] && is_py312 "$cand"; then
                    echo "$cand"
                    exit 0
                fi
                ;;
        esac
    done
fi

echo "find_python.sh: no working Python 3.12 found (tried \$PYTHON, python3.12 on PATH, pyenv 3.12.*)." >&2
echo "find_python.sh: install Python 3.12 or set PYTHON=/path/to/python3.12." >&2
exit 1
