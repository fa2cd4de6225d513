#!/usr/bin/env bash
# Install the rasauv daemon on a vehicle computer: user, directories, venv, tables, systemd unit.
#
#   sudo deploy/install.sh [--dry-run] [--prefix DIR] [--python PYTHON] [--jobs N] [--no-tables] SOURCE
#
# SOURCE is a built wheel (rasauv-*.whl) or a checkout of the repository (a directory with
# pyproject.toml). Run it again to upgrade: every step is idempotent (an existing user, directory,
# venv, intact table or edited config file is kept; the package and the unit are replaced).
#
#   --dry-run      print each step and command, change nothing (no root needed)
#   --prefix DIR   put the files under DIR instead of / (for a dry run's listing or a test tree;
#                  the user is still the host's, and systemctl is left alone)
#   --python PY    the interpreter the venv is made with (>= 3.11; default: python3)
#   --jobs N       worker processes for the table build (default: every core)
#   --no-tables    do not build the look-up tables (the daemon then builds them at its first start)
#
# What it makes (paths under the prefix):
#   user rasauv (system, no login, no home of its own)
#   /etc/rasauv            root:rasauv 0750  the vehicle configs: vehicle-<id>.toml (see config/daemon/)
#   /var/lib/rasauv        rasauv 0750       state; tables/ holds the built look-up tables ($RASAUV_TABLES)
#   /var/log/rasauv        rasauv 0750       MCAP flight logs
#   /opt/rasauv/venv       root 0755         the package and its dependencies (read-only to the daemon)
#   /etc/systemd/system/rasauv@.service      the unit; one instance per vehicle id
set -euo pipefail

readonly SERVICE_USER=rasauv
readonly TABLE_NAME=remus100
SCRIPT_DIR=$(cd -- "$(dirname -- "${BASH_SOURCE[0]}")" && pwd)
readonly SCRIPT_DIR

DRY_RUN=0
PREFIX=/
PYTHON=python3
JOBS=$(nproc 2>/dev/null || echo 2)
BUILD_TABLES=1
SOURCE=

die() {
    printf 'install.sh: %s\n' "$*" >&2
    exit 2
}

usage() {
    sed -n '2,/^set -euo/{/^set -euo/d;s/^# \{0,1\}//;p}' "${BASH_SOURCE[0]}"
}

step() {
    printf '== %s\n' "$*"
}

# Run a command, or with --dry-run print it (shell-quoted, so it can be copied).
run() {
    if [[ $DRY_RUN -eq 1 ]]; then
        printf '+'
        printf ' %q' "$@"
        printf '\n'
    else
        "$@"
    fi
}

parse_args() {
    while [[ $# -gt 0 ]]; do
        case $1 in
            --dry-run) DRY_RUN=1 ;;
            --prefix) [[ $# -ge 2 ]] || die "--prefix needs a directory"; PREFIX=$2; shift ;;
            --python) [[ $# -ge 2 ]] || die "--python needs an interpreter"; PYTHON=$2; shift ;;
            --jobs) [[ $# -ge 2 && $2 =~ ^[1-9][0-9]*$ ]] || die "--jobs needs a positive integer"; JOBS=$2; shift ;;
            --no-tables) BUILD_TABLES=0 ;;
            -h | --help) usage; exit 0 ;;
            -*) die "unknown option $1 (see --help)" ;;
            *) [[ -z $SOURCE ]] || die "one SOURCE only, got '$SOURCE' and '$1'"; SOURCE=$1 ;;
        esac
        shift
    done
    [[ -n $SOURCE ]] || die "give a SOURCE: a wheel (rasauv-*.whl) or a checkout directory (see --help)"
}

check_source() {
    if [[ -d $SOURCE ]]; then
        [[ -f $SOURCE/pyproject.toml ]] || die "$SOURCE: a directory without pyproject.toml is not a checkout of rasauv"
        SOURCE=$(cd -- "$SOURCE" && pwd)
        SOURCE_KIND=checkout
    elif [[ -f $SOURCE && $SOURCE == *.whl ]]; then
        SOURCE=$(cd -- "$(dirname -- "$SOURCE")" && pwd)/$(basename -- "$SOURCE")
        SOURCE_KIND=wheel
    else
        die "$SOURCE: expected a wheel file (*.whl) or a checkout directory"
    fi
}

check_host() {
    command -v "$PYTHON" >/dev/null || die "$PYTHON: no such interpreter (--python)"
    "$PYTHON" -c 'import sys; sys.exit(sys.version_info < (3, 11))' \
        || die "$PYTHON is $("$PYTHON" --version 2>&1); rasauv needs Python >= 3.11"
    if [[ $DRY_RUN -eq 0 ]]; then
        [[ $(id -u) -eq 0 ]] || die "run as root (or with --dry-run to see what it would do)"
        [[ -d $PREFIX ]] || die "--prefix $PREFIX: no such directory"
    fi
}

set_paths() {
    local root=${PREFIX%/}
    ETC_DIR=$root/etc/rasauv
    STATE_DIR=$root/var/lib/rasauv
    LOG_DIR=$root/var/log/rasauv
    TABLE_DIR=$STATE_DIR/tables
    OPT_DIR=$root/opt/rasauv
    VENV=$OPT_DIR/venv
    UNIT_DIR=$root/etc/systemd/system
}

make_user() {
    step "system user $SERVICE_USER"
    if getent passwd "$SERVICE_USER" >/dev/null; then
        printf 'user %s exists: kept\n' "$SERVICE_USER"
        return
    fi
    run useradd --system --user-group --home-dir /var/lib/rasauv --no-create-home \
        --shell /usr/sbin/nologin --comment "rasauv autonomy daemon" "$SERVICE_USER"
}

make_directories() {
    step "directories"
    run install -d -m 0755 -o root -g root "$OPT_DIR"
    run install -d -m 0750 -o root -g "$SERVICE_USER" "$ETC_DIR"
    run install -d -m 0750 -o "$SERVICE_USER" -g "$SERVICE_USER" "$STATE_DIR" "$LOG_DIR" "$TABLE_DIR"
}

install_package() {
    step "venv $VENV and the package from the $SOURCE_KIND $SOURCE"
    if [[ -x $VENV/bin/python ]]; then
        printf 'venv exists: kept\n'
    else
        run "$PYTHON" -m venv "$VENV"
    fi
    run "$VENV/bin/python" -m pip install --upgrade --no-input --disable-pip-version-check "$SOURCE"
}

install_config_files() {
    # The Zenoh and CAN files a vehicle config names; never over an operator's edited copy.
    step "shared config files in $ETC_DIR"
    if [[ $SOURCE_KIND != checkout ]]; then
        printf 'a wheel carries no config/ files: the package defaults are used\n'
        return
    fi
    local f
    for f in config/zenoh/peer.json5 config/can/rasauv.dbc; do
        if [[ -e $ETC_DIR/$(basename -- "$f") ]]; then
            printf '%s exists: kept\n' "$ETC_DIR/$(basename -- "$f")"
        else
            run install -m 0640 -o root -g "$SERVICE_USER" "$SOURCE/$f" "$ETC_DIR/"
        fi
    done
}

build_tables() {
    step "look-up tables in $TABLE_DIR/$TABLE_NAME"
    if [[ $BUILD_TABLES -eq 0 ]]; then
        printf 'skipped (--no-tables): the daemon builds them at its first start\n'
        return
    fi
    local spec=()
    if [[ $SOURCE_KIND == checkout ]]; then
        spec=("$SOURCE/tables/$TABLE_NAME.toml")
    fi
    if [[ $DRY_RUN -eq 0 && -x $VENV/bin/rasauv ]] \
        && "$VENV/bin/rasauv" tables verify "$TABLE_DIR/$TABLE_NAME" "${spec[@]/#/--spec=}" >/dev/null 2>&1; then
        printf 'tables intact and current: kept\n'
        return
    fi
    # Built on the target, from the spec: the arrays are not shipped (DESIGN: tables are data).
    run env RASAUV_TABLES="$TABLE_DIR" "$VENV/bin/rasauv" tables build "${spec[@]}" \
        --out "$TABLE_DIR/$TABLE_NAME" --jobs "$JOBS" --quiet
    run chown -R "$SERVICE_USER:$SERVICE_USER" "$TABLE_DIR"
}

install_unit() {
    step "systemd unit $UNIT_DIR/rasauv@.service"
    run install -d -m 0755 "$UNIT_DIR"
    run install -m 0644 "$SCRIPT_DIR/systemd/rasauv@.service" "$UNIT_DIR/rasauv@.service"
    if [[ ${PREFIX%/} != "" ]]; then
        printf 'systemctl daemon-reload skipped: the unit is under --prefix %s, not this system'"'"'s\n' "$PREFIX"
    elif [[ -d /run/systemd/system ]]; then
        run systemctl daemon-reload
    else
        printf 'systemctl daemon-reload skipped: systemd is not running here\n'
    fi
}

main() {
    parse_args "$@"
    check_source
    check_host
    set_paths
    if [[ $DRY_RUN -eq 1 ]]; then
        printf '# dry run: nothing is changed\n'
    fi
    make_user
    make_directories
    install_package
    install_config_files
    build_tables
    install_unit
    step "done"
    printf 'next: write %s/vehicle-<id>.toml (examples: config/daemon/), then: systemctl enable --now rasauv@<id>\n' \
        "$ETC_DIR"
}

main "$@"
