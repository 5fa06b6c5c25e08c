#!/usr/bin/env bash
# Build the base image `anicov-base:bookworm` from Debian's packages, with no registry.
#
#   deploy/docker/build-base.sh [--force] [--tag NAME:TAG] [--mirror URL]
#
# debootstrap (variant minbase) of Debian bookworm, then python3, python3-venv,
# ca-certificates and passwd (useradd) from the apt mirror this machine already uses,
# and `docker import` of the root filesystem. bookworm ships Python 3.11, the version the
# project's wheels are built for on the host.
#
# Two caches, checked in this order (both keyed by the recipe below):
#   1. the image itself: if TAG exists and carries this recipe's label, nothing is done;
#   2. the rootfs tarball under ${ANICOV_CACHE_DIR:-${XDG_CACHE_HOME:-~/.cache}/anicov}:
#      a pruned Docker re-imports it in seconds instead of re-running debootstrap.
# --force ignores both (e.g. to pick up Debian security updates).
#
# Needs root (debootstrap, chroot) and a Docker engine. Idempotent; concurrent runs
# serialise on a lock file in the cache directory.
set -euo pipefail

RELEASE=bookworm
TAG="anicov-base:${RELEASE}"
FORCE=0
MIRROR=""
# What goes into the rootfs. Changing this list (or RECIPE_VERSION, for changes of the
# steps below) changes the recipe hash, so stale caches are never reused.
PACKAGES=(python3 python3-venv ca-certificates passwd)
RECIPE_VERSION=1

usage() { sed -n '2,18p' "$0" | sed 's/^# \{0,1\}//'; }

while (($#)); do
    case "$1" in
        --force) FORCE=1 ;;
        --tag) TAG="$2"; shift ;;
        --mirror) MIRROR="$2"; shift ;;
        -h | --help) usage; exit 0 ;;
        *) echo "build-base.sh: unknown argument: $1" >&2; usage >&2; exit 2 ;;
    esac
    shift
done

log() { printf '[build-base] %s\n' "$*" >&2; }
die() { printf '[build-base] error: %s\n' "$*" >&2; exit 1; }

RECIPE=$(printf '%s\n' "$RELEASE" "${PACKAGES[@]}" "$RECIPE_VERSION" | sha256sum | cut -c1-12)
CACHE_DIR="${ANICOV_CACHE_DIR:-${XDG_CACHE_HOME:-$HOME/.cache}/anicov}"
TARBALL="$CACHE_DIR/rootfs-${RELEASE}-${RECIPE}.tar.gz"
mkdir -p "$CACHE_DIR"

docker info >/dev/null 2>&1 || die "no Docker engine answers (docker info failed)"

# One build at a time per cache directory (two test sessions may start together).
exec 9>"$CACHE_DIR/build-base.lock"
flock 9

image_recipe() { docker image inspect -f '{{index .Config.Labels "anicov.base.recipe"}}' "$1" 2>/dev/null || true; }

if ((!FORCE)) && [[ "$(image_recipe "$TAG")" == "$RECIPE" ]]; then
    log "$TAG is up to date (recipe $RECIPE): cached, nothing to do"
    exit 0
fi

# The apt mirror this machine is configured with (deb822 .sources or one-line .list):
# the first URI serving "$RELEASE" itself, so we never hard-code a host.
find_mirror() {
    local f
    for f in /etc/apt/sources.list.d/*.sources; do
        [[ -f "$f" ]] || continue
        awk -v rel="$RELEASE" '
            /^[[:space:]]*$/ { if (uri != "" && ok) { print uri; exit } uri = ""; ok = 0; next }
            $1 == "URIs:"    { uri = $2 }
            $1 == "Suites:"  { for (i = 2; i <= NF; i++) if ($i == rel) ok = 1 }
            END              { if (uri != "" && ok) print uri }' "$f" | head -n1
    done
    for f in /etc/apt/sources.list /etc/apt/sources.list.d/*.list; do
        [[ -f "$f" ]] || continue
        awk -v rel="$RELEASE" '$1 == "deb" && $0 !~ /\[/ && $3 == rel { print $2 }' "$f"
    done
}

if ((!FORCE)) && [[ -s "$TARBALL" ]]; then
    log "reusing cached rootfs $TARBALL"
else
    [[ $EUID -eq 0 ]] || die "debootstrap needs root (or a cached $TARBALL)"
    if ! command -v debootstrap >/dev/null; then
        command -v apt-get >/dev/null || die "debootstrap is missing and there is no apt-get to install it"
        log "installing debootstrap with apt-get"
        apt-get install -y --no-install-recommends debootstrap >/dev/null
    fi
    [[ -n "$MIRROR" ]] || MIRROR=$(find_mirror | head -n1)
    [[ -n "$MIRROR" ]] || die "no apt source for $RELEASE found in /etc/apt; pass --mirror URL"
    log "debootstrap $RELEASE (minbase) from $MIRROR"

    WORK=$(mktemp -d "$CACHE_DIR/rootfs.XXXXXX")
    ROOT="$WORK/rootfs"
    cleanup() {
        # debootstrap and apt may leave /proc or /dev mounted inside on failure.
        local m
        for m in proc sys dev/pts dev; do
            if mountpoint -q "$ROOT/$m" 2>/dev/null; then umount -l "$ROOT/$m" || true; fi
        done
        rm -rf "$WORK"
    }
    trap cleanup EXIT

    debootstrap --variant=minbase "$RELEASE" "$ROOT" "$MIRROR" >"$WORK/debootstrap.log" 2>&1 ||
        { tail -n 30 "$WORK/debootstrap.log" >&2; die "debootstrap failed (log above)"; }

    # Like Debian's own slim images: no docs, man pages or translations (copyrights stay),
    # no recommends. Set before installing, so dpkg never unpacks them.
    cat >"$ROOT/etc/dpkg/dpkg.cfg.d/01-anicov-slim" <<'EOF'
path-exclude /usr/share/doc/*
path-include /usr/share/doc/*/copyright
path-exclude /usr/share/man/*
path-exclude /usr/share/info/*
path-exclude /usr/share/locale/*
path-exclude /usr/share/lintian/*
EOF
    printf 'APT::Install-Recommends "false";\nAPT::Install-Suggests "false";\n' \
        >"$ROOT/etc/apt/apt.conf.d/01-anicov-no-recommends"
    # The same apt sources as the host (updates and security included), when the host
    # runs this release; otherwise just the mirror debootstrap used.
    rm -f "$ROOT/etc/apt/sources.list"
    if grep -qs "^VERSION_CODENAME=$RELEASE\$" /etc/os-release && compgen -G '/etc/apt/sources.list.d/*.sources' >/dev/null; then
        cp /etc/apt/sources.list.d/*.sources "$ROOT/etc/apt/sources.list.d/"
    else
        echo "deb $MIRROR $RELEASE main" >"$ROOT/etc/apt/sources.list"
    fi
    cp /etc/resolv.conf "$ROOT/etc/resolv.conf"

    in_root() { chroot "$ROOT" env -i PATH=/usr/sbin:/usr/bin:/sbin:/bin DEBIAN_FRONTEND=noninteractive LANG=C.UTF-8 "$@"; }
    log "apt: upgrade, then install ${PACKAGES[*]}"
    {
        in_root apt-get update &&
            in_root apt-get -y dist-upgrade &&
            in_root apt-get -y install "${PACKAGES[@]}"
    } >"$WORK/apt.log" 2>&1 || { tail -n 30 "$WORK/apt.log" >&2; die "apt in the rootfs failed (log above)"; }
    in_root python3 -c 'import ensurepip, venv, ssl' || die "python3 in the rootfs lacks venv/ensurepip/ssl"

    # Keep it small: no package lists, no downloaded .debs, no logs, no files excluded above
    # that debootstrap itself installed before the dpkg config existed.
    in_root apt-get clean
    rm -rf "$ROOT"/var/lib/apt/lists/* "$ROOT"/var/cache/apt/*.bin "$ROOT"/var/cache/debconf/*-old \
        "$ROOT"/var/log/* "$ROOT"/tmp/* "$ROOT"/root/.cache
    find "$ROOT/usr/share/doc" -mindepth 1 -not -name copyright -not -type d -delete 2>/dev/null || true
    find "$ROOT/usr/share/doc" -mindepth 1 -type d -empty -delete 2>/dev/null || true
    rm -rf "$ROOT"/usr/share/man/* "$ROOT"/usr/share/info/* "$ROOT"/usr/share/locale/*
    : >"$ROOT/etc/resolv.conf" # Docker supplies its own at run time.
    : >"$ROOT/etc/hostname"

    # Write to a temporary name and rename, so an interrupted run leaves no half tarball.
    tar --numeric-owner --xattrs -C "$ROOT" -c . | gzip -1 >"$TARBALL.partial"
    mv "$TARBALL.partial" "$TARBALL"
    # Older recipes' tarballs are dead weight.
    find "$CACHE_DIR" -maxdepth 1 -name "rootfs-${RELEASE}-*.tar.gz" -not -name "$(basename "$TARBALL")" -delete
    log "rootfs cached: $TARBALL ($(du -h "$TARBALL" | cut -f1))"
fi

log "docker import -> $TAG"
docker import \
    --change 'ENV PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin' \
    --change 'ENV LANG=C.UTF-8' \
    --change "LABEL anicov.base.recipe=$RECIPE anicov.base.release=$RELEASE" \
    --change 'CMD ["python3"]' \
    --message "anicov base: debootstrap $RELEASE minbase + ${PACKAGES[*]} (recipe $RECIPE)" \
    "$TARBALL" "$TAG" >/dev/null
log "built $TAG ($(docker image inspect -f '{{.Size}}' "$TAG" | awk '{printf "%.0f MB", $1 / 1e6}'))"
