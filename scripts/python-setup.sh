#!/usr/bin/env bash
# Python environment of the vobench package: a venv at <repo>/.venv-py with pinned versions and
# the package installed editable (pip install -e ./python), so edits under python/src take
# effect without reinstalling.
#
#   scripts/python-setup.sh          create or update the venv (idempotent: the venv is rebuilt
#                                    only when missing or when the pins below changed)
#   scripts/python-setup.sh test     the same, then pytest python/tests -q in it, with VOBENCH
#                                    defaulting to <repo>/target/release/vobench
#
# Environment: PYTHON (the interpreter to build the venv with, default python3), VOBENCH.
set -euo pipefail

die() { echo "python-setup: error: $*" >&2; exit 1; }

repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$repo/.venv-py"
stamp="$venv/.vobench-pins"
python="${PYTHON:-python3}"

# Pins: every one has a cp311 manylinux x86_64 wheel (checked on Debian 12, Python 3.11).
# opencv-python-headless 4.6.0.66 is the system OpenCV's version (the Rust side links 4.6) and
# is built against numpy 1.x, hence numpy < 2; matplotlib 3.9.2 has wheels for numpy 1.26.
pins=(
  "numpy==1.26.4"
  "pandas==2.2.3"
  "matplotlib==3.9.2"
  "opencv-python-headless==4.6.0.66"
  "pytest==8.3.3"
  "nbclient==0.10.0"
  "nbformat==5.10.4"
  "ipykernel==6.29.5"
)

mode="${1:-setup}"
case "$mode" in
  setup|test) ;;
  -h|--help) sed -n '2,11p' "$0"; exit 0 ;;
  *) die "unknown argument '$mode' (expected nothing or 'test')" ;;
esac

command -v "$python" >/dev/null || die "$python not found (set PYTHON to a Python >= 3.9)"
"$python" -c 'import sys; sys.exit(sys.version_info < (3, 9))' \
  || die "$python is $("$python" -V 2>&1); the package needs Python >= 3.9"

want="$(printf '%s\n' "python=$("$python" -c 'import sys; print(sys.version.split()[0])')" "${pins[@]}")"
if [[ -x "$venv/bin/python" && -f "$stamp" && "$(cat "$stamp")" == "$want" ]]; then
  echo "python-setup: $venv is up to date (pins unchanged)"
else
  if [[ -e "$venv" ]]; then
    echo "python-setup: pins changed or venv incomplete: rebuilding $venv"
    rm -rf "$venv"
  else
    echo "python-setup: creating $venv"
  fi
  "$python" -m venv "$venv" || die "could not create the venv at $venv ($python -m venv; on Debian: apt-get install python3-venv)"
  # Keep the venv out of git without touching the repository's .gitignore.
  echo '*' > "$venv/.gitignore"
  "$venv/bin/python" -m pip install --quiet --upgrade pip \
    || die "could not upgrade pip in $venv (is PyPI reachable?)"
  echo "python-setup: installing ${pins[*]}"
  "$venv/bin/python" -m pip install --quiet --only-binary=:all: "${pins[@]}" \
    || die "pip could not install the pins (no network to PyPI, or no wheel for this Python/platform)"
  "$venv/bin/python" -m ipykernel install --sys-prefix --name python3 >/dev/null \
    || die "could not register the ipykernel 'python3' in the venv"
  printf '%s\n' "$want" > "$stamp"
fi

# The package itself, editable; quick, so done every time (picks up pyproject changes).
echo "python-setup: pip install -e $repo/python"
"$venv/bin/python" -m pip install --quiet --no-deps -e "$repo/python[plot,test]" \
  || die "pip install -e ./python failed"
"$venv/bin/python" -c 'import vobench, numpy, pandas, cv2, matplotlib; print(
  "python-setup: ok: vobench", vobench.__version__, "numpy", numpy.__version__,
  "pandas", pandas.__version__, "cv2", cv2.__version__, "matplotlib", matplotlib.__version__)' \
  || die "the venv's imports fail (see above)"

if [[ "$mode" == test ]]; then
  export VOBENCH="${VOBENCH:-$repo/target/release/vobench}"
  [[ -x "$VOBENCH" ]] || echo "python-setup: warning: $VOBENCH is not an executable: the CLI tests will skip" >&2
  echo "python-setup: pytest python/tests -q (VOBENCH=$VOBENCH)"
  cd "$repo"
  exec "$venv/bin/python" -m pytest python/tests -q
fi
