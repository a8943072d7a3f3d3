#!/usr/bin/env bash
# Whole-process timings of `flexistickers` (issue 15, "a binary that starts at once"): `--help`,
# `map` on the 24.5K-face mug and `texture` of it (the one of the three that needs the image
# module), each run as a pipeline would run it: one process per asset. Also prints how many shared
# libraries each executable maps at start (ldd) and for `--help` (the dynamic loader's own count).
#
#   bash bench/startup.sh [FLEXISTICKERS ...]     (default: build/flexistickers)
#
# Several executables (e.g. an older build) are measured side by side in the same hyperfine runs.
# Needs hyperfine (apt-get install -y hyperfine). The mug is ../shared/data/meshes/mug/mug.obj
# (24,544 faces) with 8 constraints made up here (vertices on its front, projected orthographically
# into its 1024x1024 texture, which serves as the photo); without the shared data, the demo mug
# (`flexistickers demo --scene mug`, 25,856 faces) is used instead. Results: README.md, "Start-up".
set -euo pipefail
cd "$(dirname "$0")/.."

command -v hyperfine >/dev/null || { echo "startup.sh: hyperfine is not installed (apt-get install -y hyperfine)" >&2; exit 1; }
exes=("$@")
[ ${#exes[@]} -gt 0 ] || exes=(build/flexistickers)
for e in "${exes[@]}"; do
  [ -x "$e" ] || { echo "startup.sh: $e is not an executable" >&2; exit 1; }
done

work=$(mktemp -d /tmp/flexi_startup_XXXXXX)
trap 'rm -rf "$work"' EXIT

mug=../shared/data/meshes/mug/mug.obj
if [ -f "$mug" ]; then
  mesh=$mug
  photo=../shared/data/meshes/mug/mug.png
  constraints=$work/constraints.json
  # 8 vertices spread over the front (z > 3) of the Y-up mug, x and y scaled into the texture.
  awk 'BEGIN { n = 0; k = 0 }
       /^v / { if ($4 > 3.0) { id[k] = n; x[k] = $2; y[k] = $3; k++ } n++ }
       END { printf "{\"mode\": \"affine\", \"constraints\": [";
             for (i = 0; i < 8; i++) { j = int((i + 0.5) * k / 8);
               printf "%s{\"mesh\": {\"vertex\": %d}, \"image\": [%.3f, %.3f]}", (i ? ", " : ""), id[j],
                      (x[j] + 4.5) * 80, (7.5 - y[j]) * 120 }
             print "]}" }' "$mug" >"$constraints"
else
  echo "startup.sh: $mug not found, using the demo mug" >&2
  "${exes[0]}" demo --scene mug --out "$work/demo" 2>/dev/null
  mesh=$work/demo/model.obj
  photo=$work/demo/photo.png
  constraints=$work/demo/constraints.json
fi

echo "== shared libraries: ldd; mapped by --help (LD_DEBUG=files); the loader's own start-up time"
for e in "${exes[@]}"; do
  mapped=$(LD_DEBUG=files "$e" --help 2>&1 >/dev/null | grep -c 'generating link map' || true)
  cycles=$(LD_DEBUG=statistics "$e" --help 2>&1 >/dev/null | sed -n 's/.*total startup time in dynamic loader: *//p' | head -1)
  echo "$e: ldd $(ldd "$e" | wc -l), --help maps $mapped, dynamic loader $cycles"
done

names=()
cmds() {  # hyperfine arguments for one command line (with EXE replaced) per executable
  local line=$1 tag=$2
  for e in "${exes[@]}"; do
    printf '%s\0%s\0' -n "$tag $e"
    printf '%s\0' "${line//EXE/$e}"
  done
}

run() {
  local tag=$1 line=$2 runs=$3
  local args=()
  while IFS= read -r -d '' a; do args+=("$a"); done < <(cmds "$line" "$tag")
  echo
  echo "== $tag"
  hyperfine -N --warmup 2 --runs "$runs" --export-json "$work/$tag.json" "${args[@]}" 2>&1 | grep -v '^ *$' || true
  # hyperfine prints means; the medians, and the CPU time (user + system, mean), which a loaded
  # machine inflates less than the wall time:
  jq -r '.results[] | "median \(.median * 1000 | floor) ms, user+sys \((.user + .system) * 1000 | floor) ms  \(.command)"' \
    "$work/$tag.json" 2>/dev/null || true
}

run help "EXE --help" 30
run map "EXE map --quiet --mesh $mesh --constraints $constraints --out $work/mapping.json" 15
run texture "EXE texture --quiet --mesh $mesh --image $photo --constraints $constraints --renderer cpu --out $work/model.glb" 8
