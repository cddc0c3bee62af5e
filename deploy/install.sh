#!/usr/bin/env bash
# Install the NeRFoot gateway (edge daemon + drivers, no torch) as a systemd service.
#   sudo deploy/install.sh [--config deploy/edge-single-camera.toml]
# Idempotent: re-running upgrades the package and keeps an existing /etc/nerfoot/edge.toml.
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$(dirname "$here")"
config_example="$here/edge-single-camera.toml"
if [[ "${1:-}" == "--config" ]]; then
    config_example="$2"
fi
prefix=/opt/nerfoot
python="${PYTHON:-python3}"

if [[ $EUID -ne 0 ]]; then
    echo "install.sh: run as root (it creates a user, /opt/nerfoot and a systemd unit)" >&2
    exit 2
fi

id nerfoot >/dev/null 2>&1 || useradd --system --home-dir /var/lib/nerfoot --shell /usr/sbin/nologin nerfoot
install -d -m 755 "$prefix" "$prefix/share/docs"
install -d -m 750 -o root -g nerfoot /etc/nerfoot
install -d -m 700 -o root -g root /etc/nerfoot/keys
install -d -m 750 -o root -g nerfoot /etc/nerfoot/zenoh /etc/nerfoot/tls
install -d -m 755 -o nerfoot -g nerfoot /var/lib/nerfoot

# the gateway environment: the base package only (onnxruntime, zenoh, OpenCV...), no torch
"$python" -m venv "$prefix/venv"
"$prefix/venv/bin/pip" install --quiet --upgrade pip
"$prefix/venv/bin/pip" install --quiet "$repo"
install -m 644 "$repo/docs/edge.md" "$repo/docs/drivers.md" "$prefix/share/docs/"

if [[ ! -f /etc/nerfoot/edge.toml ]]; then
    install -m 640 -o root -g nerfoot "$config_example" /etc/nerfoot/edge.toml
    echo "installed an example config: edit /etc/nerfoot/edge.toml, then:"
fi
# zenoh TLS and access-control examples the config names; an existing one is kept
for zconf in "$here"/zenoh/*.json5; do
    target="/etc/nerfoot/zenoh/$(basename "$zconf")"
    [[ -f "$target" ]] || install -m 640 -o root -g nerfoot "$zconf" "$target"
done
# the HTTP bearer token (a key file: mode 600, reaches the daemon as a systemd credential)
if [[ ! -f /etc/nerfoot/keys/http.token ]]; then
    "$prefix/venv/bin/nerfoot" keygen --out /etc/nerfoot/keys/http.token
fi
install -m 644 "$here/nerfoot-edge.service" /etc/systemd/system/nerfoot-edge.service
# the robot-side receiver, for a robot computer that runs it (nerfoot-robot@<robot>)
install -m 644 "$here/nerfoot-robot@.service" /etc/systemd/system/nerfoot-robot@.service
systemctl daemon-reload

cat <<MSG
next steps:
  1. copy the model bundle to /var/lib/nerfoot/bundle (nerfoot-bundle/1 from 'nerfoot train')
  2. per robot: nerfoot keygen --out /etc/nerfoot/keys/<robot>.key (same key on the robot), a
     LoadCredential=<robot>.key:/etc/nerfoot/keys/<robot>.key line in the unit (systemctl edit)
  3. the operator key: nerfoot keygen --operator --out /etc/nerfoot/keys/operator.key (the same
     key on each operator console: it signs goals and e-stop releases)
  4. certificates in /etc/nerfoot/tls (deploy/zenoh/README.md), addresses in /etc/nerfoot/zenoh
  5. nerfoot edge check-config /etc/nerfoot/edge.toml   # every error with its key path
  6. systemctl enable --now nerfoot-edge; HTTP listens on 127.0.0.1 only:
       ssh -L 8080:127.0.0.1:8080 <gateway>, then open
       http://127.0.0.1:8080/?token=<the 64 hex digits of /etc/nerfoot/keys/http.token>
MSG
