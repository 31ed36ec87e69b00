#!/usr/bin/env bash
# Check that tether_planner builds and installs as an ament_python package with
# colcon, the way `colcon build` does it on a ROS 2 Jazzy machine, so that
# `ros2 run tether_planner planner_node` would find its executables.
#
# colcon (colcon-core, colcon-python-setup-py, colcon-ros) goes into its own venv
# under build/colcon-venv with setuptools pinned to Ubuntu 24.04's (Jazzy's)
# version.  The package is built from a copy of the source tree under build/,
# so nothing outside build/ is written.  Environment overrides:
#   PYTHON             interpreter used to create the venv      (python3)
#   COLCON_VENV        where colcon is installed                (build/colcon-venv)
#   COLCON_SETUPTOOLS  setuptools requirement for the build     (setuptools==68.1.2)
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"

PKG=tether_planner
PYTHON="${PYTHON:-python3}"
BUILD="$ROOT/build"
COLCON_VENV="${COLCON_VENV:-$BUILD/colcon-venv}"
COLCON_SETUPTOOLS="${COLCON_SETUPTOOLS:-setuptools==68.1.2}"
REQUIREMENTS=(colcon-core colcon-python-setup-py colcon-ros "$COLCON_SETUPTOOLS")
SRC_COPY="$BUILD/colcon-src"
BUILD_BASE="$BUILD/colcon"
INSTALL_BASE="$BUILD/colcon-install"
LOG_BASE="$BUILD/colcon-log"

export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export PIP_DISABLE_PIP_VERSION_CHECK=1

say() { printf 'colcon_check: %s\n' "$*"; }
rel() { printf '%s' "${1#"$ROOT"/}"; }
fail() { printf 'colcon_check: FAIL: %s\n' "$*" >&2; exit 1; }

start=$SECONDS

# --- 1. colcon in its own venv (installed once; re-done if the list changes)
stamp="$COLCON_VENV/.colcon-check.stamp"
wanted="${REQUIREMENTS[*]}"
if [[ ! -x "$COLCON_VENV/bin/colcon" || ! -f "$stamp" || "$(cat "$stamp")" != "$wanted" ]]; then
    say "installing ${wanted} into ${COLCON_VENV#"$ROOT"/}"
    mkdir -p "$BUILD"
    [[ -x "$COLCON_VENV/bin/python" ]] || "$PYTHON" -m venv "$COLCON_VENV"
    pip_log="$BUILD/colcon-venv-pip.log"
    if ! "$COLCON_VENV/bin/python" -m pip install "${REQUIREMENTS[@]}" > "$pip_log" 2>&1; then
        tail -n 30 "$pip_log" >&2
        fail "could not install colcon into $COLCON_VENV (log: ${pip_log#"$ROOT"/})"
    fi
    printf '%s' "$wanted" > "$stamp"
fi
COLCON="$COLCON_VENV/bin/colcon"
say "$("$COLCON_VENV/bin/python" -c 'import setuptools, colcon_core, sys; print(f"python {sys.version.split()[0]}, setuptools {setuptools.__version__}, colcon-core {colcon_core.__version__}")')"

# --- 2. a pristine copy of the package (colcon must not see .venv or build/,
#        and the source tree must not be written)
rm -rf "$SRC_COPY" "$BUILD_BASE" "$INSTALL_BASE" "$LOG_BASE"
mkdir -p "$SRC_COPY/$PKG"
tar -C "$ROOT" \
    --exclude=./.git --exclude=./.venv --exclude=./build --exclude=./install \
    --exclude=./log --exclude=./out --exclude=__pycache__ --exclude='*.egg-info' \
    --exclude=.pytest_cache --exclude=.hypothesis \
    -cf - . | tar -C "$SRC_COPY/$PKG" -xf -

# --- 3. colcon build (its full output goes to build/colcon-build.log)
say "colcon build --base-paths . --build-base build/colcon --install-base build/colcon-install"
build_log="$BUILD/colcon-build.log"
if ! (
    cd "$SRC_COPY"
    "$COLCON" --log-base "$LOG_BASE" build \
        --base-paths . \
        --build-base "$BUILD_BASE" \
        --install-base "$INSTALL_BASE"
) > "$build_log" 2>&1; then
    tail -n 40 "$build_log" >&2
    fail "colcon build failed (full output: $(rel "$build_log"))"
fi
grep -E '^(Finished|Summary)' "$build_log" | sed 's/^/colcon_check: colcon: /' || true

# --- 4. what `ros2 run` / `ros2 pkg` would need
prefix="$INSTALL_BASE/$PKG"
errors=0
check() {  # check <description> <test args...>
    local what="$1"; shift
    if test "$@"; then
        say "ok   $what"
    else
        say "MISSING $what"
        errors=$((errors + 1))
    fi
}

for exe in planner_node winch_sim_node tether-plan tether-demo; do
    check "executable $(rel "$prefix/lib/$PKG/$exe")" -x "$prefix/lib/$PKG/$exe"
done
check "$(rel "$prefix/share/$PKG/package.xml")" -f "$prefix/share/$PKG/package.xml"
check "ament index marker $(rel "$prefix/share/ament_index/resource_index/packages/$PKG")" \
    -f "$prefix/share/ament_index/resource_index/packages/$PKG"
shopt -s nullglob
for cfg in config/*.yaml; do
    check "config $(rel "$prefix/share/$PKG/$cfg")" -f "$prefix/share/$PKG/$cfg"
done
site=("$prefix"/lib/python3*/site-packages)
if [[ ${#site[@]} -ne 1 ]]; then
    say "MISSING site-packages under $(rel "$prefix/lib")"
    errors=$((errors + 1))
else
    # Every Python source file of the installed packages must be installed
    # (a subpackage without __init__.py would silently be left out).
    n=0
    while IFS= read -r -d '' py; do
        n=$((n + 1))
        [[ -f "${site[0]}/$py" ]] || { say "MISSING installed module $py"; errors=$((errors + 1)); }
    done < <(find tether_planner msg_adapters -name '*.py' -not -path '*/__pycache__/*' -print0 2>/dev/null)
    say "ok   $n module files checked in $(rel "${site[0]}")"
fi
if [[ -d "$prefix/bin" ]] && compgen -G "$prefix/bin/*" > /dev/null; then
    say "note: scripts also in $(rel "$prefix/bin"): $(ls "$prefix/bin" | tr '\n' ' ')"
fi

if [[ $errors -ne 0 ]]; then
    fail "$errors check(s) failed"
fi
say "passed in $((SECONDS - start)) s"
