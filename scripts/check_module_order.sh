#!/usr/bin/env bash
# The one-way module order of docs/architecture.md, checked on every #include "folder/file.h" of
# the libraries: each folder may include only itself and the folders listed after it. A new
# include that climbs back up (say recon/cylindrical including recon/rectilinear, or render/
# including recon/) fails this check, run by CTest as `module_order`.
set -euo pipefail
cd "$(dirname "$0")/.."

declare -A allowed=(
  [render/util]="render/util"
  [render]="render render/util"
  [recon/grid]="recon/grid render render/util"
  [recon/mapping]="recon/mapping recon/grid render render/util"
  [recon/hierarchy]="recon/hierarchy recon/grid render render/util"
  [recon/rectilinear]="recon/rectilinear recon/hierarchy recon/grid render render/util"
  [recon/cylindrical]="recon/cylindrical recon/hierarchy recon/mapping recon/grid render render/util"
  [recon/resample]="recon/resample recon/grid render render/util"
  [recon/splat]="recon/splat recon/grid render render/util"
  [recon/measure]="recon/measure recon/grid render render/util"
  [recon/slice]="recon/slice recon/grid render render/util"
  [recon/methods]="recon/methods recon/rectilinear recon/cylindrical recon/resample recon/splat recon/hierarchy recon/mapping recon/grid render render/util"
  [acquisition]="acquisition recon/grid render/util"
  [app/pipeline]="app/pipeline acquisition recon/methods recon/cylindrical recon/resample recon/mapping recon/grid render render/util"
  [app/workstation/core]="app/workstation/core app/pipeline app/cli acquisition recon/methods recon/cylindrical recon/mapping recon/grid render render/util"
  [app/workstation/ui]="app/workstation/ui app/workstation/core app/pipeline recon/measure recon/mapping recon/grid render render/util"
)

status=0
for folder in "${!allowed[@]}"; do
  for file in "$folder"/*.h "$folder"/*.cpp; do
    [ -e "$file" ] || continue
    while IFS= read -r line; do
      target=$(sed -E 's/^#include "(.*)\/[^/]*\.h".*/\1/' <<<"$line")
      ok=0
      for a in ${allowed[$folder]}; do [ "$target" = "$a" ] && ok=1; done
      if [ $ok -eq 0 ]; then
        echo "$file: includes $target/, which $folder/ may not (allowed: ${allowed[$folder]})"
        status=1
      fi
    done < <(grep -E '^#include "[a-z_]+/[a-z_/]*\.h"' "$file" || true)
  done
done
[ $status -eq 0 ] && echo "module order: every include goes one way"
exit $status
