#!/bin/bash
# Probe of a local `flexistickers serve` for images without an HTTP client (debian:12-slim has no
# curl or wget, but bash is essential there): GET PATH (default /healthz) over bash's /dev/tcp and
# exit 0 only on an HTTP 200 status line. The Dockerfile's HEALTHCHECK runs it; so can anyone:
#   flexistickers-healthcheck [/healthz|/readyz]
# Where: FLEXI_PORT (default 8080) on FLEXI_HOST, with a wildcard address (0.0.0.0, ::, unset)
# probed on loopback. Gives up after 5 s on its own.
set -u
path=${1:-/healthz}
port=${FLEXI_PORT:-8080}
host=${FLEXI_HOST:-127.0.0.1}
host=${host#[}
host=${host%]}
case $host in
  0.0.0.0 | '') host=127.0.0.1 ;;
  :: | ::0) host=::1 ;;
esac
exec 3<>"/dev/tcp/$host/$port" || exit 1
printf 'GET %s HTTP/1.1\r\nHost: localhost\r\nUser-Agent: flexistickers-healthcheck\r\nConnection: close\r\n\r\n' "$path" >&3 ||
  exit 1
IFS=' ' read -r -t 5 _version status _reason <&3 || exit 1
exec 3<&-
[ "$status" = 200 ]
