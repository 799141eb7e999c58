# Sourced by scripts/simulate, scripts/test and the other scripts: makes sure .venv in the
# checkout exists and holds this package (editable) with its test extra, at the exact versions of
# uv.lock, installing on first use and again whenever pyproject.toml, uv.lock or the choice below
# changes.
#
#   DRAKE_SA_LATEST=1   resolve afresh: the newest releases pyproject.toml allows, not the lock
#   DRAKE_SA_EXTRAS=ray more extras beside `test` (comma-separated), e.g. ray for --backend ray
#   PYTHON=/path        the interpreter for a new .venv (3.10, 3.11 or 3.12)
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="$ROOT/.venv"
# uv installs the lock (its resolver is what wrote it); pinned so every machine reads the lock
# the same way. It is installed into the venv with the interpreter's own pip.
UV_VERSION=0.13.15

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

extras=(--extra test)
IFS=',' read -r -a more_extras <<< "${DRAKE_SA_EXTRAS:-}"
for extra in "${more_extras[@]}"; do
  [ -n "$extra" ] && extras+=(--extra "$extra")
done
mode="locked"
[ "${DRAKE_SA_LATEST:-0}" = "1" ] && mode="latest"

stamp="$VENV/.drake-sa-installed"
want="$(cat "$ROOT/pyproject.toml" "$ROOT/uv.lock" | cksum) $mode ${extras[*]}"
if [ ! -x "$VENV/bin/python" ] || [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
  if [ ! -x "$VENV/bin/python" ]; then
    py="$(find_python)"
    echo "Creating $VENV with $py ..." >&2
    "$py" -m venv "$VENV"
  fi
  echo "Installing drake-sa into $VENV ($mode versions; first run only) ..." >&2
  log="$VENV/install.log"
  export UV_PYTHON_DOWNLOADS=never UV_PROJECT_ENVIRONMENT="$VENV"
  has_uv="import importlib.metadata as m, sys; sys.exit(m.version('uv') != '$UV_VERSION')"
  install_uv() {
    "$VENV/bin/python" -c "$has_uv" 2>/dev/null ||
      "$VENV/bin/python" -m pip install --disable-pip-version-check "uv==$UV_VERSION"
  }
  if [ "$mode" = "locked" ]; then
    # --inexact: keep pip and uv themselves, which the lock does not list.
    install() { "$VENV/bin/uv" sync --project "$ROOT" --locked --inexact "${extras[@]}"; }
  else
    spec="$ROOT[$(IFS=,; echo "test${DRAKE_SA_EXTRAS:+,$DRAKE_SA_EXTRAS}")]"
    install() { "$VENV/bin/uv" pip install --python "$VENV/bin/python" --upgrade -e "$spec"; }
  fi
  if ! { install_uv && install; } >"$log" 2>&1; then
    tail -n 30 "$log" >&2
    echo "Installing drake-sa failed; the full log is $log" >&2
    exit 1
  fi
  echo "$want" > "$stamp"
fi
