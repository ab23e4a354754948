#!/usr/bin/env bash
# One idempotent set-up step of the workspace; `make demo`, `make test` and `make setup` run it.
#
#   scripts/setup.sh [--force]
#
# 1. creates the project venv (.venv, or $GEAR_VENV) from python3.11 if it is missing;
# 2. installs the pinned Python and ROS 2 Jazzy wheels: requirements/requirements.txt under
#    requirements/constraints.txt;
# 3. generates gear_msgs with rosidl (CMake + a C++ compiler) and installs it into the venv prefix
#    (scripts/install_gear_msgs.py);
# 4. installs gear_sim and gear_analysis into the venv (editable, see docs/setup.md) and
#    their ament index markers.
# Each stage keeps a stamp (a SHA-256 over its inputs and this script) in $VENV/.gear_setup/;
# a stage whose stamp matches is skipped, so a second run with nothing changed takes about a
# second. It never deletes the venv: several people may be using it while it runs.
set -euo pipefail

REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${GEAR_VENV:-$REPO/.venv}"
PYTHON="${PYTHON:-python3.11}"
STAMPS="$VENV/.gear_setup"
FORCE=0
START_S=$(date +%s.%N)

for arg in "$@"; do
    case "$arg" in
        --force) FORCE=1 ;;
        -h|--help) sed -n '2,15p' "${BASH_SOURCE[0]}" | sed 's/^# \{0,1\}//'; exit 0 ;;
        *) echo "setup: unknown argument '$arg' (try --help)" >&2; exit 2 ;;
    esac
done

say() { echo "setup: $*"; }
die() { echo "setup: ERROR: $*" >&2; exit 1; }

elapsed() { awk -v a="$START_S" -v b="$(date +%s.%N)" 'BEGIN { printf "%.1f", b - a }'; }

# --- system tools: a missing one is a clear message saying what to install -----------------------
missing=()
command -v cmake >/dev/null 2>&1 || missing+=("cmake (apt-get install cmake)")
if ! command -v c++ >/dev/null 2>&1 && ! command -v g++ >/dev/null 2>&1; then
    missing+=("a C++ compiler (apt-get install g++)")
fi
command -v make >/dev/null 2>&1 || missing+=("make (apt-get install make)")
if [ ! -x "$VENV/bin/python" ] && ! command -v "$PYTHON" >/dev/null 2>&1; then
    missing+=("$PYTHON (apt-get install python3.11 python3.11-venv, or pyenv install 3.11)")
fi
if [ "${#missing[@]}" -gt 0 ]; then
    echo "setup: ERROR: missing system tools; please install:" >&2
    printf '  - %s\n' "${missing[@]}" >&2
    echo "  (e.g. on Debian/Ubuntu: sudo apt-get install cmake g++ make python3.11-venv)" >&2
    exit 1
fi

# --- one set-up at a time per venv (make test in two shells, or two people) ----------------------
LOCK="${TMPDIR:-/tmp}/gear-setup-$(printf '%s' "$VENV" | sha256sum | cut -c1-16).lock"
if command -v flock >/dev/null 2>&1; then
    exec 9>"$LOCK"
    if ! flock -n 9; then
        say "another set-up of $VENV is running; waiting for it"
        flock 9
    fi
fi

# --- the venv ------------------------------------------------------------------------------------
if [ ! -x "$VENV/bin/python" ]; then
    if [ -e "$VENV" ]; then
        die "$VENV exists but has no bin/python; it is not a venv. Move it away and rerun."
    fi
    version="$("$PYTHON" -c 'import sys; print("%d.%d" % sys.version_info[:2])')"
    [ "$version" = "3.11" ] || die "$PYTHON is Python $version; the ros-jazzy wheels need 3.11"
    say "creating $VENV with $(command -v "$PYTHON") (Python $version)"
    "$PYTHON" -m venv "$VENV" \
        || die "'$PYTHON -m venv' failed; install the venv module (apt-get install python3.11-venv)"
fi
VPY="$VENV/bin/python"
"$VPY" -c 'import sys; assert sys.version_info[:2] == (3, 11)' 2>/dev/null \
    || die "$VENV is not a Python 3.11 venv; the ros-jazzy wheels are cp311"
mkdir -p "$STAMPS"

# Stamp of a stage: SHA-256 over its input files (sorted, by content and name) and this script.
stage_hash() {
    local files=("$@")
    {
        sha256sum < "${BASH_SOURCE[0]}"  # content only: the path depends on how it was called
        "$VPY" -c 'import sys; print(sys.version)'
        echo "$VENV"
        for f in "${files[@]}"; do
            if [ -e "$f" ]; then sha256sum "$f" | sed "s|$REPO/||"; else echo "absent $f"; fi
        done
    } | sha256sum | cut -d' ' -f1
}
stage_is_current() {  # name hash
    [ "$FORCE" -eq 0 ] && [ -f "$STAMPS/$1" ] && [ "$(cat "$STAMPS/$1")" = "$2" ]
}
mark_done() { printf '%s\n' "$2" > "$STAMPS/$1.tmp" && mv "$STAMPS/$1.tmp" "$STAMPS/$1"; }

# pip, minus one warning per package that this machine's pip config causes (an extra index
# folder that does not exist); real warnings and errors still show.
pip_install() {
    { "$VPY" -m pip install --disable-pip-version-check --no-input --progress-bar off -q "$@" \
        2>&1 1>&3 | sed '/is ignored: it is neither a file nor a directory/d' >&2; } 3>&1
}

did=()

# --- stage 1: pinned wheels ----------------------------------------------------------------------
pip_hash="$(stage_hash "$REPO/requirements/requirements.txt" "$REPO/requirements/constraints.txt")"
if ! stage_is_current pip "$pip_hash"; then
    say "installing pinned requirements (requirements/constraints.txt)"
    pip_install -r "$REPO/requirements/requirements.txt" -c "$REPO/requirements/constraints.txt" \
        || die "pip install failed (see above)"
    mark_done pip "$pip_hash"
    did+=(wheels)
fi

# --- stage 2: gear_msgs into the venv prefix -----------------------------------------------------
mapfile -t msg_files < <(find "$REPO/src/gear_msgs" -type f \
    \( -name '*.msg' -o -name '*.srv' -o -name '*.action' -o -name CMakeLists.txt \
       -o -name package.xml \) | LC_ALL=C sort)
msgs_hash="$(stage_hash "${msg_files[@]}" "$REPO/scripts/install_gear_msgs.py" \
    "$REPO/scripts/fix_rosidl_exports.py" "$STAMPS/pip")"
if ! stage_is_current msgs "$msgs_hash" || ! "$VPY" -c 'import gear_msgs.msg' 2>/dev/null; then
    say "building gear_msgs with rosidl into $VENV"
    "$VPY" "$REPO/scripts/install_gear_msgs.py"
    mark_done msgs "$msgs_hash"
    did+=(gear_msgs)
else
    # Cheap (14 files): repairs the export files if someone reinstalled a message wheel by hand.
    "$VPY" "$REPO/scripts/fix_rosidl_exports.py" >/dev/null
fi

# --- stage 3: gear_sim and gear_analysis ---------------------------------------------------------
PACKAGES=(gear_rig gear_sim gear_analysis)
pkg_files=()
for pkg in "${PACKAGES[@]}"; do
    pkg_files+=("$REPO/src/$pkg/setup.py" "$REPO/src/$pkg/setup.cfg" "$REPO/src/$pkg/package.xml"
                "$REPO/src/$pkg/resource/$pkg")
done
pkgs_hash="$(stage_hash "${pkg_files[@]}" "$REPO/scripts/link_data_files.py" "$STAMPS/pip")"
if ! stage_is_current pkgs "$pkgs_hash" || ! "$VPY" -c 'import gear_sim, gear_analysis' 2>/dev/null
then
    say "installing ${PACKAGES[*]} (editable) into $VENV"
    # --use-pep517: a PEP 660 editable wheel puts console scripts in $VENV/bin (the legacy
    # 'setup.py develop' would honour setup.cfg's script_dir and hide them in lib/<pkg>);
    # --no-build-isolation: build with the pinned setuptools/wheel, no extra download.
    pip_args=()
    for pkg in "${PACKAGES[@]}"; do pip_args+=(-e "$REPO/src/$pkg"); done
    pip_install --no-build-isolation --use-pep517 --no-deps "${pip_args[@]}" \
        || die "pip install of ${PACKAGES[*]} failed (see above)"
    # An editable install skips data_files (the ament index marker, share/<pkg>/package.xml):
    # link them into the prefix, as colcon or a non-editable install would install them.
    pkg_dirs=()
    for pkg in "${PACKAGES[@]}"; do pkg_dirs+=("$REPO/src/$pkg"); done
    "$VPY" "$REPO/scripts/link_data_files.py" "${pkg_dirs[@]}" >/dev/null
    # The venv is a ROS prefix: when nothing else set AMENT_PREFIX_PATH (no sourced ROS install),
    # let its own Python processes find packages through the ament index as a sourced install
    # would (ament_index_python.get_package_share_directory('gear_sim') and the like).
    site="$("$VPY" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')"
    printf '%s\n' "import os, sys; os.environ.setdefault('AMENT_PREFIX_PATH', sys.prefix)" \
        > "$site/gear_workspace_ament_prefix.pth"
    mark_done pkgs "$pkgs_hash"
    did+=("${PACKAGES[@]}")
fi

if [ "${#did[@]}" -eq 0 ]; then
    say "up to date ($VENV) in $(elapsed) s"
else
    say "done: ${did[*]} ($VENV) in $(elapsed) s"
fi
