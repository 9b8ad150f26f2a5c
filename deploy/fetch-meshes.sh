#!/usr/bin/env bash
# Fetches the 23 real meshes of the quality harness (ptsil-bench-meshes, the mesh tests) from
# Debian's libcgal-demo package: usr/share/doc/libcgal-dev/data.tar.gz, data/meshes/<name>.off.
#
#   bash deploy/fetch-meshes.sh [DIR]     # DIR: $PTSIL_MESH_DIR, else <repo>/build/meshes
#
# Idempotent: does nothing when all 23 files are already in DIR. Downloads with apt-get download
# (apt-get update, as root or through sudo, only when that fails for lack of package lists).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
dir="${1:-${PTSIL_MESH_DIR:-$root/build/meshes}}"

MESHES=(
  bear diplodocus refined_elephant man homer dino cow triceratops femur knot1 anchor_dense
  turbine rotor_small couplingdown mannequin-devil cylinder_locally_refined horizons mushroom
  ALSTOM_TEST4 blobby_3cc polygon_mesh b9_mesh ChineseDragon-10kv
)

missing=0
for m in "${MESHES[@]}"; do
  [ -s "$dir/$m.off" ] || missing=$((missing + 1))
done
if [ "$missing" -eq 0 ]; then
  echo "fetch-meshes: all ${#MESHES[@]} meshes already in $dir"
  exit 0
fi

SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
echo "fetch-meshes: $missing of ${#MESHES[@]} meshes missing in $dir; downloading libcgal-demo"
if ! (cd "$tmp" && apt-get download -q libcgal-demo); then
  echo "fetch-meshes: download failed; updating the package lists and retrying"
  $SUDO apt-get update -q
  (cd "$tmp" && apt-get download -q libcgal-demo)
fi
deb="$(ls "$tmp"/libcgal-demo_*.deb)"
dpkg-deb -x "$deb" "$tmp/pkg"
archive="$tmp/pkg/usr/share/doc/libcgal-dev/data.tar.gz"
[ -f "$archive" ] || { echo "fetch-meshes: $deb has no ${archive#"$tmp/pkg/"}" >&2; exit 1; }
members=()
for m in "${MESHES[@]}"; do members+=("data/meshes/$m.off"); done
tar -xzf "$archive" -C "$tmp" "${members[@]}"
mkdir -p "$dir"
for m in "${MESHES[@]}"; do
  mv -f "$tmp/data/meshes/$m.off" "$dir/$m.off.part"
  mv -f "$dir/$m.off.part" "$dir/$m.off"
done
echo "fetch-meshes: ${#MESHES[@]} meshes in $dir"
