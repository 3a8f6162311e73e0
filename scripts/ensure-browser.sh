#!/usr/bin/env bash
# The report test needs a real browser: install Debian's chromium when it is missing.
# CI and the developers' machines run as root with apt; elsewhere the browser test skips itself.
set -u
command -v chromium >/dev/null 2>&1 && exit 0
if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
  echo "installing chromium for the report's browser test"
  apt-get update -qq >/dev/null 2>&1
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null 2>&1 \
    || echo "chromium could not be installed; the browser test will be skipped"
fi
exit 0
