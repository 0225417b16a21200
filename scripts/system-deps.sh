#!/usr/bin/env bash
# Install the Debian packages vergecal needs, when they are missing.
#   scripts/system-deps.sh          check, and install what is missing (as root, with apt-get)
# Not root: prints the exact apt-get command to run and exits 1.
set -euo pipefail

# libusb-1.0-0 libegl1 libgl1 libx11-6 : open3d's Python module links them (ldd of its .so files)
# arduino-*, gcc-avr, avr-libc : compile the firmware sketch for the Nano (hw/firmware)
# simavr, libsimavr-dev, libelf-dev, pkg-config : run that firmware, UART on a pty (vergecal-avr)
# g++ : the firmware's protocol core compiled and tested on the host
# postgresql : the calib_store tests also run on a throwaway PostgreSQL cluster (initdb, pg_ctl)
# nodejs npm : build and test the dashboard (frontend/: vite 8 wants Node.js >= 20.19, which this
#   machine's nodejs is; a NodeSource nodejs provides npm itself, so npm counts as installed then)
# chromium : the dashboard's end-to-end tests (tests/frontend/, Playwright with /usr/bin/chromium)
# (arduino-mk depends on Debian's Arduino IDE, so the first install also brings a Java runtime:
#  a few hundred packages, a minute or two)
PACKAGES=(
  libusb-1.0-0 libegl1 libgl1 libx11-6
  arduino-mk arduino-core-avr gcc-avr avr-libc
  simavr libsimavr-dev libelf-dev pkg-config
  g++ make
  postgresql
  nodejs npm chromium
)

installed() {  # the package itself, or an installed package that provides it (no grep -q:
  local provided  # with pipefail its early exit can fail the pipeline upstream)
  [ "$(dpkg-query -W -f='${Status}' "$1" 2>/dev/null)" = "install ok installed" ] && return 0
  provided=$(dpkg-query -W -f='${Status}|${Provides}\n' 2>/dev/null | sed -n 's/^install ok installed|//p')
  tr ',' '\n' <<<"$provided" | sed 's/ *(.*//; s/^ *//' | grep -x -- "$1" >/dev/null
}

missing=()
for pkg in "${PACKAGES[@]}"; do
  installed "$pkg" || missing+=("$pkg")
done
[ ${#missing[@]} -eq 0 ] && exit 0

if [ "$(id -u)" -ne 0 ]; then
  echo "vergecal needs these Debian packages: ${missing[*]}" >&2
  echo "install them with:  sudo apt-get update && sudo apt-get install -y ${missing[*]}" >&2
  exit 1
fi
echo "installing Debian packages: ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
apt-get update -q >/dev/null || { echo "apt-get update failed" >&2; exit 1; }
apt-get install -y -q --no-install-recommends "${missing[@]}" >/dev/null
