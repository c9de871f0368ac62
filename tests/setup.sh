#!/usr/bin/env bash
# What the tests need beyond the Rust toolchain, installed when missing (README's test command
# and CI run it): the official ROBOTIS SDK (the conformance test), Mitsuba 3 (the renderer test
# of the RGL .bsdf and Mitsuba XML exports), Debian's Chromium and ChromeDriver (the dashboard
# test). Tests whose tool is missing fail with this script's name as the hint.
set -euo pipefail
python3 -m pip install -q dynamixel-sdk==4.1.0 mitsuba==3.9.1
if ! [ -x /usr/bin/chromium ] || ! [ -x /usr/bin/chromedriver ]; then
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -q
  $SUDO env DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends \
    chromium chromium-driver
fi
