#!/usr/bin/env bash
# The balancer configurations of deploy/ pass their own checkers:
#   deploy/haproxy/haproxy.cfg     haproxy -c (zero-warning mode: a warning fails too)
#   deploy/nginx/flexistickers.conf nginx -t, included in a minimal nginx.conf under a temporary
#                                   prefix (pid, logs and temp paths there, nothing of /etc/nginx)
#
#   check_balancers.sh REPO_ROOT     exit 0 both pass, 1 one fails, 77 neither program is installed
# (apt-get install haproxy nginx-light; tools/install_deps.sh installs both).
set -euo pipefail
root=${1:?usage: check_balancers.sh REPO_ROOT}
haproxy_bin=$(command -v haproxy || ls /usr/sbin/haproxy 2>/dev/null || true)
nginx_bin=$(command -v nginx || ls /usr/sbin/nginx 2>/dev/null || true)
if [ -z "$haproxy_bin" ] && [ -z "$nginx_bin" ]; then
  echo "check_balancers.sh: neither haproxy nor nginx is installed -- skipped" >&2
  exit 77
fi
rc=0
if [ -n "$haproxy_bin" ]; then
  if "$haproxy_bin" -dW -c -f "$root/deploy/haproxy/haproxy.cfg"; then
    echo "haproxy: deploy/haproxy/haproxy.cfg is valid"
  else
    echo "haproxy: deploy/haproxy/haproxy.cfg FAILS its check" >&2
    rc=1
  fi
else
  echo "check_balancers.sh: no haproxy: its check is missing (apt-get install haproxy)" >&2
  rc=1
fi
if [ -n "$nginx_bin" ]; then
  prefix=$(mktemp -d "${TMPDIR:-/tmp}/flexi_nginx.XXXXXX")
  trap 'rm -rf "$prefix"' EXIT
  mkdir -p "$prefix/logs" "$prefix/temp"
  cat > "$prefix/nginx.conf" <<CONF
pid $prefix/nginx.pid;
error_log $prefix/logs/error.log;
events {}
http {
    access_log off;
    client_body_temp_path $prefix/temp/body;
    proxy_temp_path $prefix/temp/proxy;
    fastcgi_temp_path $prefix/temp/fastcgi;
    uwsgi_temp_path $prefix/temp/uwsgi;
    scgi_temp_path $prefix/temp/scgi;
    include $root/deploy/nginx/flexistickers.conf;
}
CONF
  if "$nginx_bin" -t -q -p "$prefix" -c "$prefix/nginx.conf"; then
    echo "nginx: deploy/nginx/flexistickers.conf is valid"
  else
    echo "nginx: deploy/nginx/flexistickers.conf FAILS its check" >&2
    rc=1
  fi
else
  echo "check_balancers.sh: no nginx: its check is missing (apt-get install nginx-light)" >&2
  rc=1
fi
exit "$rc"
