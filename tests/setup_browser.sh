#!/bin/sh
# Install Debian's chromium for the report-rendering test when it is missing and we may
# (root with apt-get). Never fails: without chromium that one test skips with a reason.
command -v chromium >/dev/null 2>&1 && exit 0
if [ "$(id -u)" = "0" ] && command -v apt-get >/dev/null 2>&1; then
    (apt-get update -qq && apt-get install -y -qq chromium) >/dev/null 2>&1 \
        || echo "setup_browser: could not install chromium; the browser test will skip"
else
    echo "setup_browser: chromium missing (apt-get install chromium); the browser test will skip"
fi
exit 0
