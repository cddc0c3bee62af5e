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
install -d -m 755 -o nerfoot -g nerfoot /var/lib/nerfoot

# the gateway environment: the base package only (onnxruntime, zenoh, OpenCV...), no torch
"$python" -m venv "$prefix/venv"
"$prefix/venv/bin/pip" install --quiet --upgrade pip
"$prefix/venv/bin/pip" install --quiet "$repo"
install -m 644 "$repo/docs/edge.md" "$prefix/share/docs/edge.md"

if [[ ! -f /etc/nerfoot/edge.toml ]]; then
    install -m 640 -o root -g nerfoot "$config_example" /etc/nerfoot/edge.toml
    echo "installed an example config: edit /etc/nerfoot/edge.toml, then:"
fi
install -m 644 "$here/nerfoot-edge.service" /etc/systemd/system/nerfoot-edge.service
systemctl daemon-reload

cat <<MSG
next steps:
  1. copy the model bundle to /var/lib/nerfoot/bundle (nerfoot-bundle/1 from 'nerfoot train')
  2. per robot: nerfoot keygen --out /etc/nerfoot/keys/<robot>.key (same key on the robot), a
     LoadCredential=<robot>.key:/etc/nerfoot/keys/<robot>.key line in the unit (systemctl edit)
  3. nerfoot edge check-config /etc/nerfoot/edge.toml   # every error with its key path
  4. systemctl enable --now nerfoot-edge; live view on http://<gateway>:8080/
MSG
