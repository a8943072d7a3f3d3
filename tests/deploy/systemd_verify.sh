#!/usr/bin/env bash
# ctest `deploy.systemd_verify`: deploy/systemd/flexistickers.service passes `systemd-analyze
# verify` with no message at all (verify exits 0 on unknown keys and bad values, only printing
# them), and its exposure level (`systemd-analyze security --offline`, 0.0 safest .. 10.0) stays at
# most THRESHOLD tenths (default 25: 2.5, in "OK"; the unit scores 1.4).
#
#   systemd_verify.sh SOURCE_DIR [THRESHOLD]
#
# verify checks that ExecStart's executable exists, and this machine has no /usr/bin/flexistickers
# (the .deb's). So it runs on a scratch root (--root): the system's own unit files (for the
# targets the unit names), the unit under etc/systemd/system, and an executable stub at the
# ExecStart path. Exit 77 (skip) without systemd-analyze (apt-get install systemd).
set -u
src=${1:?source dir}
threshold=${2:-25}
unit=$src/deploy/systemd/flexistickers.service
name=${unit##*/}
if ! command -v systemd-analyze >/dev/null 2>&1; then
  echo "SKIP: systemd-analyze is not installed (apt-get install systemd)"
  exit 77
fi
[ -f "$unit" ] || { echo "FAIL: $unit is missing"; exit 1; }

root=$(mktemp -d)
trap 'rm -rf "$root"' EXIT
system_units=
for d in /usr/lib/systemd/system /lib/systemd/system; do
  [ -f "$d/multi-user.target" ] && { system_units=$d; break; }
done
[ -n "$system_units" ] || { echo "SKIP: no system unit files (multi-user.target) to verify against"; exit 77; }
mkdir -p "$root/usr/lib/systemd" "$root/etc/systemd/system"
cp -a "$system_units" "$root/usr/lib/systemd/system"
ln -s usr/lib "$root/lib"
cp "$unit" "$root/etc/systemd/system/$name"
exec_path=$(sed -n 's/^ExecStart=[-@:+!]*\([^[:space:]]*\).*/\1/p' "$unit" | tail -n1)
case $exec_path in
  /*) ;;
  *) echo "FAIL: ExecStart is not an absolute path: '$exec_path'"; exit 1 ;;
esac
mkdir -p "$root$(dirname "$exec_path")"
printf '#!/bin/sh\nexit 0\n' >"$root$exec_path"
chmod 0755 "$root$exec_path"

passed=0 failed=0
out=$(systemd-analyze verify --root="$root" "$name" 2>&1)
rc=$?
if [ $rc -ne 0 ] || [ -n "$out" ]; then
  echo "FAIL: systemd-analyze verify $name (exit $rc):"
  printf '%s\n' "$out" | sed "s|$root||g; s/^/        /"
  failed=$((failed + 1))
else
  echo "ok:   systemd-analyze verify $name: no message"
  passed=$((passed + 1))
fi

sec=$(systemd-analyze security --offline=yes --threshold="$threshold" "$unit" 2>&1)
rc=$?
overall=$(printf '%s\n' "$sec" | grep -a "Overall exposure level" | sed 's/^[^A-Za-z]*//')
if [ $rc -ne 0 ] || [ -z "$overall" ]; then
  echo "FAIL: systemd-analyze security: ${overall:-no score} over the threshold $threshold tenths (exit $rc); exposed:"
  printf '%s\n' "$sec" | grep -a "✗" | head -40 | sed 's/^/        /'
  failed=$((failed + 1))
else
  echo "ok:   systemd-analyze security: $overall (threshold: $threshold tenths)"
  passed=$((passed + 1))
fi

echo "$passed passed, $failed failed"
[ $failed -eq 0 ]
