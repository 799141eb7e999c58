# Sourced by scripts/simulate and scripts/test: makes sure .venv in the checkout exists and holds
# this package (editable) with its test extra, installing on first use and after pyproject changes.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="$ROOT/.venv"

find_python() {
  local candidate
  for candidate in "${PYTHON:-}" python3.12 python3.11 python3.10 python3; do
    [ -n "$candidate" ] || continue
    command -v "$candidate" >/dev/null 2>&1 || continue
    if "$candidate" -c 'import sys; sys.exit(not ((3, 10) <= sys.version_info[:2] <= (3, 12)))' 2>/dev/null; then
      echo "$candidate"; return 0
    fi
  done
  echo "drake-sa needs Python 3.10, 3.11 or 3.12 (set PYTHON=/path/to/python)" >&2
  return 1
}

stamp="$VENV/.drake-sa-installed"
want="$(cat "$ROOT/pyproject.toml" | cksum)"
if [ ! -x "$VENV/bin/python" ] || [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
  if [ ! -x "$VENV/bin/python" ]; then
    py="$(find_python)"
    echo "Creating $VENV with $py ..." >&2
    "$py" -m venv "$VENV"
  fi
  echo "Installing drake-sa into $VENV (first run only) ..." >&2
  log="$VENV/install.log"
  # pip 21.3 is the first to install a pyproject package editable; Python 3.10.0's is older.
  # A newer one is left alone: upgrading it costs the first run seconds.
  pip_new_enough='import pip, sys; sys.exit(tuple(map(int, pip.__version__.split(".")[:2])) < (21, 3))'
  if ! { { "$VENV/bin/python" -c "$pip_new_enough" || "$VENV/bin/python" -m pip install --upgrade pip; } &&
         "$VENV/bin/python" -m pip install -e "$ROOT[test]"; } >"$log" 2>&1; then
    tail -n 30 "$log" >&2
    echo "Installing drake-sa failed; the full log is $log" >&2
    exit 1
  fi
  echo "$want" > "$stamp"
fi
