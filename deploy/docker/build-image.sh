#!/usr/bin/env bash
# Build the anicov image (deploy/Dockerfile) with no network during `docker build`.
#
#   deploy/docker/build-image.sh [--base IMAGE] [--tag NAME:TAG] [--python PY]
#                                [--refresh] [--force-base]
#
#   --base IMAGE   base image with Python 3.11 (default anicov-base:bookworm, which
#                  build-base.sh makes from Debian packages first; with a registry,
#                  e.g. python:3.11-slim)
#   --tag NAME:TAG the image to build (default anicov:latest); repeatable: every tag
#                  is applied by the same `docker build` (the tests add a tag of their
#                  own, so a concurrent build that moves anicov:latest cannot take the
#                  image they test away from under them)
#   --python PY    host Python 3.11 that builds the wheels (default .venv/bin/python,
#                  else python3)
#   --refresh      resolve dependencies against PyPI again, even if the wheel cache
#                  already satisfies them (picks up new releases)
#   --force-base   rebuild the Debian base from scratch (build-base.sh --force)
#
# Steps: (1) the base image; (2) on the host, `pip wheel` of the project and all its
# dependencies into deploy/docker/wheelhouse/{deps,project}: offline from the wheel cache
# (${ANICOV_CACHE_DIR:-${XDG_CACHE_HOME:-~/.cache}/anicov}/wheels) when it has
# everything, from PyPI otherwise; (3) `docker build --network none`.
set -euo pipefail

HERE=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
REPO=$(cd "$HERE/../.." && pwd)
DEFAULT_BASE="anicov-base:bookworm"
BASE="$DEFAULT_BASE"
TAGS=()
PY=""
REFRESH=0
FORCE_BASE=()

usage() { sed -n '2,24p' "$0" | sed 's/^# \{0,1\}//'; }

while (($#)); do
    case "$1" in
        --base) BASE="$2"; shift ;;
        --tag) TAGS+=("$2"); shift ;;
        --python) PY="$2"; shift ;;
        --refresh) REFRESH=1 ;;
        --force-base) FORCE_BASE=(--force) ;;
        -h | --help) usage; exit 0 ;;
        *) echo "build-image.sh: unknown argument: $1" >&2; usage >&2; exit 2 ;;
    esac
    shift
done

log() { printf '[build-image] %s\n' "$*" >&2; }
die() { printf '[build-image] error: %s\n' "$*" >&2; exit 1; }
step_start() { STEP_T0=$SECONDS; log "$*"; }
step_done() { log "  done in $((SECONDS - STEP_T0)) s"; }

if [[ -z "$PY" ]]; then
    if [[ -x "$REPO/.venv/bin/python" ]]; then PY="$REPO/.venv/bin/python"; else PY=python3; fi
fi
CACHE_DIR="${ANICOV_CACHE_DIR:-${XDG_CACHE_HOME:-$HOME/.cache}/anicov}"
# The image gets the versions CI tested (constraints.txt), whichever pip call resolves them.
export PIP_CONSTRAINT="$REPO/constraints.txt"
WHEEL_CACHE="$CACHE_DIR/wheels"
WHEELHOUSE="$HERE/wheelhouse"
mkdir -p "$WHEEL_CACHE" "$WHEELHOUSE"

docker info >/dev/null 2>&1 || die "no Docker engine answers (docker info failed)"
# One build at a time: the wheelhouse is shared by every build from this checkout.
exec 9>"$CACHE_DIR/build-image.lock"
flock 9
T0=$SECONDS

# (1) The base image.
if [[ "$BASE" == "$DEFAULT_BASE" ]]; then
    step_start "base image $BASE"
    "$HERE/build-base.sh" --tag "$BASE" "${FORCE_BASE[@]}"
    step_done
fi

# Host-built wheels only fit the image's Python if the minor versions agree (cp311).
host_py=$("$PY" -c 'import sys; print("%d.%d" % sys.version_info[:2])') ||
    die "cannot run the host Python $PY (pass --python)"
image_py=$(docker run --rm --network none --entrypoint python3 "$BASE" \
    -c 'import sys; print("%d.%d" % sys.version_info[:2])') ||
    die "cannot run python3 in base image $BASE"
[[ "$host_py" == "$image_py" ]] ||
    die "host Python $host_py ($PY) builds wheels for Python $host_py, but $BASE has Python $image_py"

# (2) Wheels. pip builds the project from a clean copy of the working tree (tracked and
# untracked-but-not-ignored files): setuptools would otherwise reuse ./build/lib, where
# modules deleted from the source can linger and end up in the wheel.
step_start "wheels with $PY (Python $host_py)"
WORK=$(mktemp -d)
trap 'rm -rf "$WORK" "$WHEELHOUSE.new"' EXIT
SRC="$WORK/src"
mkdir -p "$SRC"
if git -C "$REPO" rev-parse --is-inside-work-tree >/dev/null 2>&1; then
    # --ignore-failed-read: files deleted from the tree but still in the index.
    git -C "$REPO" ls-files -z --cached --others --exclude-standard |
        tar -C "$REPO" --null -T - --ignore-failed-read -c 2>/dev/null | tar -C "$SRC" -x
else
    tar -C "$REPO" --exclude=.venv --exclude=build --exclude=dist --exclude='*.egg-info' \
        --exclude="deploy/docker/wheelhouse" -c . | tar -C "$SRC" -x
fi
# The build backend's own requirements (setuptools, wheel) must be in the wheel cache too,
# or the offline attempt cannot build the project in pip's isolated build environment.
mapfile -t BUILD_REQUIRES < <("$PY" -c '
import sys, tomllib
with open(sys.argv[1], "rb") as f:
    print("\n".join(tomllib.load(f)["build-system"]["requires"]))' "$SRC/pyproject.toml")

# An unchanged tree (same files, same Python) reuses the last wheelhouse without running
# pip at all: the no-change rebuild is then a few seconds even on a loaded machine.
SOURCE_HASH=$( {
    echo "python $host_py"
    tar -C "$SRC" --sort=name --mtime=@0 --owner=0 --group=0 --numeric-owner -c .
} | sha256sum | cut -d' ' -f1)
if ((!REFRESH)) && [[ "$(cat "$WHEELHOUSE/source.sha256" 2>/dev/null)" == "$SOURCE_HASH" ]] &&
    compgen -G "$WHEELHOUSE/project/anicov-*.whl" >/dev/null; then
    log "  source unchanged since the last build: wheelhouse reused"
else
    PIP=("$PY" -m pip --disable-pip-version-check)
    # A fixed timestamp (1980-01-01, the zip epoch) makes the project's wheel byte-identical
    # when its files are, so an unchanged tree rebuilds from Docker's layer cache.
    export SOURCE_DATE_EPOCH=315532800
    rm -rf "$WHEELHOUSE.new"
    mkdir -p "$WHEELHOUSE.new/deps" "$WHEELHOUSE.new/project"
    offline_ok=0
    if ((!REFRESH)) &&
        "${PIP[@]}" wheel -q --no-index --find-links "$WHEEL_CACHE" -w "$WHEELHOUSE.new/deps" "$SRC" \
            >"$WORK/pip-offline.log" 2>&1; then
        offline_ok=1
        log "  resolved offline from the wheel cache $WHEEL_CACHE"
    fi
    if ((!offline_ok)); then
        ((REFRESH)) || log "  the wheel cache lacks something; fetching from PyPI"
        rm -rf "$WHEELHOUSE.new/deps"/*
        "${PIP[@]}" wheel -q -w "$WHEEL_CACHE" "${BUILD_REQUIRES[@]}"
        "${PIP[@]}" wheel -q --find-links "$WHEEL_CACHE" -w "$WHEELHOUSE.new/deps" "$SRC"
    fi
    mv "$WHEELHOUSE.new/deps"/anicov-*.whl "$WHEELHOUSE.new/project/"
    # Keep every dependency wheel for the next offline run (never the project's own wheel).
    cp -n "$WHEELHOUSE.new/deps"/*.whl "$WHEEL_CACHE/"
    # Swap in the new set: deps/ must hold exactly one resolved set (the Dockerfile installs
    # deps/*.whl as they are), so nothing of an earlier build may remain.
    rm -rf "$WHEELHOUSE/source.sha256" "$WHEELHOUSE/deps" "$WHEELHOUSE/project"
    mv "$WHEELHOUSE.new/deps" "$WHEELHOUSE.new/project" "$WHEELHOUSE/"
    log "  $(find "$WHEELHOUSE/deps" -name '*.whl' | wc -l) dependency wheels," \
        "$(du -sh "$WHEELHOUSE" | cut -f1) in $WHEELHOUSE"
    echo "$SOURCE_HASH" >"$WHEELHOUSE/source.sha256"
fi
step_done

# (3) The image. --network none proves the build needs nothing but its context.
# Without the buildx plugin the docker CLI falls back to the legacy builder; say so
# explicitly, so a DOCKER_BUILDKIT=1 in the environment does not turn that into an error.
# (--force-rm: the legacy builder otherwise keeps the containers of failed steps.)
BUILD_ENV=()
BUILD_OPTS=()
docker buildx version >/dev/null 2>&1 || { BUILD_ENV=(env DOCKER_BUILDKIT=0); BUILD_OPTS=(--force-rm); }
REVISION=$(git -C "$REPO" rev-parse HEAD 2>/dev/null || echo unknown)
git -C "$REPO" diff --quiet HEAD 2>/dev/null || REVISION="$REVISION-dirty"
((${#TAGS[@]})) || TAGS=(anicov:latest)
TAG="${TAGS[0]}"
TAG_ARGS=()
for t in "${TAGS[@]}"; do TAG_ARGS+=(-t "$t"); done
old_id=$(docker image inspect -f '{{.Id}}' "$TAG" 2>/dev/null || true)
step_start "docker build $TAG (BASE=$BASE, --network none)"
"${BUILD_ENV[@]}" docker build --network none "${BUILD_OPTS[@]}" \
    --build-arg "BASE=$BASE" \
    --label "org.opencontainers.image.revision=$REVISION" \
    --label "anicov.base=$BASE" \
    -f "$REPO/deploy/Dockerfile" "${TAG_ARGS[@]}" "$REPO" >"$CACHE_DIR/docker-build.log" 2>&1 ||
    { tail -n 40 "$CACHE_DIR/docker-build.log" >&2; die "docker build failed (log above; whole log: $CACHE_DIR/docker-build.log)"; }
step_done
# The image TAG pointed to before is now untagged; drop it unless something still uses
# it (a container, or another tag such as a test session's: then rmi refuses, fine).
new_id=$(docker image inspect -f '{{.Id}}' "$TAG")
if [[ -n "$old_id" && "$old_id" != "$new_id" ]]; then
    docker rmi "$old_id" >/dev/null 2>&1 || true
fi
size=$(docker image inspect -f '{{.Size}}' "$TAG" | awk '{printf "%.0f MB", $1 / 1e6}')
log "built ${TAGS[*]} ($size) in $((SECONDS - T0)) s"
