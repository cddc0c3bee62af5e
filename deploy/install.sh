#!/usr/bin/env bash
# Install the NeRFoot gateway (edge daemon + drivers, no torch) as a systemd service.
#   sudo deploy/install.sh [--config deploy/edge-single-camera.toml]
#   DESTDIR=/tmp/stage deploy/install.sh    # into a staging root: no root, no user, no systemctl
# Every dependency is installed at the version deploy/gateway-constraints.txt pins (the set
# CI tests; `make constraints` renews it). Idempotent: re-running reinstalls the package and
# the units; a site's config, zenoh files and keys are never overwritten.
# Under DESTDIR nothing is chowned and systemd is not told; the virtual environment's
# scripts name the staged path, so the tree runs where it was staged (tests, image checks).
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$(dirname "$here")"
config_example="$here/edge-single-camera.toml"
while [[ $# -gt 0 ]]; do
    case "$1" in
        --config)
            config_example="${2:?install.sh: --config needs a file}"
            shift 2
            ;;
        *)
            echo "install.sh: unknown option $1 (the only one is --config FILE)" >&2
            exit 2
            ;;
    esac
done
if [[ ! -f "$config_example" ]]; then
    echo "install.sh: --config: no file $config_example" >&2
    exit 2
fi
root="${DESTDIR:-}"
root="${root%/}"
prefix=/opt/nerfoot
python="${PYTHON:-python3}"

# owners: root:nerfoot for what the service reads, nerfoot for its state; none when staged
# (the staging root has no nerfoot user), the modes are the same either way
if [[ -n "$root" ]]; then
    readable=()
    private=()
    service=()
else
    if [[ $EUID -ne 0 ]]; then
        echo "install.sh: run as root (it creates a user, /opt/nerfoot and a systemd unit)," \
            "or set DESTDIR to stage it" >&2
        exit 2
    fi
    id nerfoot >/dev/null 2>&1 ||
        useradd --system --home-dir /var/lib/nerfoot --shell /usr/sbin/nologin nerfoot
    readable=(-o root -g nerfoot)
    private=(-o root -g root)
    service=(-o nerfoot -g nerfoot)
fi

install -d -m 755 "$root$prefix" "$root$prefix/share/docs" "$root/etc/systemd/system"
install -d -m 750 "${readable[@]}" "$root/etc/nerfoot" "$root/etc/nerfoot/zenoh" \
    "$root/etc/nerfoot/tls"
install -d -m 700 "${private[@]}" "$root/etc/nerfoot/keys"
install -d -m 755 "${service[@]}" "$root/var/lib/nerfoot"

# the gateway environment: the base package only (onnxruntime, zenoh, OpenCV...), no torch,
# each dependency at its pinned version
"$python" -m venv "$root$prefix/venv"
"$root$prefix/venv/bin/pip" install --quiet --constraint "$here/gateway-constraints.txt" "$repo"
install -m 644 "$repo/docs/edge.md" "$repo/docs/operations.md" "$repo/docs/drivers.md" \
    "$root$prefix/share/docs/"

if [[ ! -f "$root/etc/nerfoot/edge.toml" ]]; then
    install -m 640 "${readable[@]}" "$config_example" "$root/etc/nerfoot/edge.toml"
    echo "installed an example config: edit /etc/nerfoot/edge.toml, then:"
fi
# zenoh TLS and access-control examples the config names; an existing one is kept
for zconf in "$here"/zenoh/*.json5; do
    target="$root/etc/nerfoot/zenoh/$(basename "$zconf")"
    [[ -f "$target" ]] || install -m 640 "${readable[@]}" "$zconf" "$target"
done
# the HTTP bearer token (a key file: mode 600, reaches the daemon as a systemd credential)
if [[ ! -f "$root/etc/nerfoot/keys/http.token" ]]; then
    "$root$prefix/venv/bin/nerfoot" keygen --out "$root/etc/nerfoot/keys/http.token"
fi
install -m 644 "$here/nerfoot-edge.service" "$root/etc/systemd/system/nerfoot-edge.service"
# the robot-side receiver, for a robot computer that runs it (nerfoot-robot@<robot>)
install -m 644 "$here/nerfoot-robot@.service" "$root/etc/systemd/system/nerfoot-robot@.service"
if [[ -z "$root" ]]; then
    systemctl daemon-reload
fi

cat <<MSG
next steps:
  1. copy the model bundle to /var/lib/nerfoot/bundle (nerfoot-bundle from 'nerfoot train')
  2. per robot: nerfoot keygen --out /etc/nerfoot/keys/<robot>.key (same key on the robot), a
     LoadCredential=<robot>.key:/etc/nerfoot/keys/<robot>.key line in the unit (systemctl edit)
  3. the operator key: nerfoot keygen --operator --out /etc/nerfoot/keys/operator.key (the same
     key on each operator console: it signs goals, e-stop releases and bundle reloads)
  4. certificates in /etc/nerfoot/tls (deploy/zenoh/README.md), addresses in /etc/nerfoot/zenoh
  5. nerfoot edge check-config /etc/nerfoot/edge.toml   # every error with its key path
  6. systemctl enable --now nerfoot-edge; HTTP listens on 127.0.0.1 only:
       ssh -L 8080:127.0.0.1:8080 <gateway>, then open
       http://127.0.0.1:8080/?token=<the 64 hex digits of /etc/nerfoot/keys/http.token>
MSG
