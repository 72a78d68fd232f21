#!/usr/bin/env bash
# System packages kbrec needs beyond Python: Debian's libusb-1.0-0 (open3d loads it) and, optionally, Java (HermiT).
set -eu

if ! ldconfig -p 2>/dev/null | grep -q 'libusb-1.0.so.0'; then
    if [ "$(id -u)" = "0" ] && command -v apt-get >/dev/null 2>&1; then
        echo "kbrec setup: installing Debian's libusb-1.0-0 (needed by open3d)"
        export DEBIAN_FRONTEND=noninteractive
        apt-get update -qq
        apt-get install -y -qq libusb-1.0-0 >/dev/null
    else
        echo "kbrec setup: open3d needs the system library libusb-1.0. Install it, then run make again:" >&2
        echo "    sudo apt-get install -y libusb-1.0-0" >&2
        exit 1
    fi
fi

if ! command -v java >/dev/null 2>&1; then
    echo "kbrec setup: note: no 'java' found; kbrec will use the pure-Python owlrl reasoner instead of HermiT." >&2
    echo "    For HermiT install Java 17 or newer, e.g.: sudo apt-get install -y openjdk-17-jre-headless" >&2
fi
