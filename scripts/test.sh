#!/usr/bin/env bash
# The project's whole test run, as CI runs it (.ci/run calls this):
#   1. .venv with the pinned Python clients from requirements-test.txt (skipped when current),
#   2. cargo fmt --check, clippy with -D warnings, cargo test --workspace --release,
#   3. the release binaries, then pytest tests/python against them (BALLOON_BIN_DIR).
# Idempotent. Needs Rust (cargo, rustfmt, clippy) and Python >= 3.11 with venv/pip.
# Environment: PYTHON (interpreter for the venv, default python3), CARGO_TARGET_DIR (honoured),
# extra arguments are passed to pytest (e.g. scripts/test.sh -k interop -x).
# `scripts/test.sh --venv-only` only sets up .venv (the Python clients, for docs/usage.md).
set -euo pipefail

cd "$(dirname "$0")/.."
root="$PWD"
venv="$root/.venv"
requirements="$root/requirements-test.txt"
python_bootstrap="${PYTHON:-python3}"
target_dir="${CARGO_TARGET_DIR:-$root/target}"
# The stamp pip's outcome is recorded in: sha256 of requirements-test.txt and the interpreter.
stamp="$venv/.requirements-test.stamp"

step() { printf '\n==> %s\n' "$*"; }

ensure_venv() {
    if [[ ! -x "$venv/bin/python" ]]; then
        step "creating $venv with $("$python_bootstrap" --version 2>&1)"
        "$python_bootstrap" -m venv "$venv"
    fi
    local want
    want="$(sha256sum "$requirements" | cut -d' ' -f1) $("$venv/bin/python" -c 'import sys; print(sys.version.split()[0])')"
    if [[ -f "$stamp" && "$(cat "$stamp")" == "$want" ]]; then
        echo "==> .venv is current ($want)"
        return
    fi
    step "pip install -r requirements-test.txt"
    local start=$SECONDS
    local pip=("$venv/bin/python" -m pip --disable-pip-version-check --no-input install --quiet)
    # Everything except MAVProxy with dependency resolution; MAVProxy on its own without
    # (see the comment in requirements-test.txt).
    # The split files live in the venv (ignored by git) next to the stamp.
    local with_deps="$venv/.requirements-with-deps.txt" no_deps="$venv/.requirements-no-deps.txt"
    grep -iv '^mavproxy==' "$requirements" >"$with_deps"
    grep -i '^mavproxy==' "$requirements" >"$no_deps"
    "${pip[@]}" -r "$with_deps"
    "${pip[@]}" --no-deps -r "$no_deps"
    echo "$want" >"$stamp"
    echo "==> pip done in $((SECONDS - start)) s"
}

ensure_venv
if [[ "${1:-}" == "--venv-only" ]]; then
    echo "==> .venv ready: $venv/bin (python, mavproxy.py, mavlogdump.py)"
    exit 0
fi

step "cargo fmt --check"
cargo fmt --all -- --check

step "cargo clippy --workspace --all-targets -- -D warnings"
cargo clippy --workspace --all-targets -- -D warnings

step "cargo test --workspace --release"
cargo test --workspace --release

step "cargo build --release --workspace"
cargo build --release --workspace

step "pytest tests/python (BALLOON_BIN_DIR=$target_dir/release)"
BALLOON_BIN_DIR="$target_dir/release" "$venv/bin/python" -m pytest tests/python "$@"
