#!/bin/sh
# Fetches PyBullet's KUKA iiwa (pybullet_data/kuka_iiwa: model.urdf and the STL collision
# meshes) into DIR, the input of the fit_iiwa example. Needs pip and unzip; installs nothing.
#
#   ./fetch_meshes.sh /tmp/iiwa
#   cargo run --release -p veer-collision --example fit_iiwa -- /tmp/iiwa/model.urdf
set -eu
dir=${1:?usage: fetch_meshes.sh DIR}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
python3 -m pip download --quiet --no-deps --dest "$tmp" pybullet==3.2.7
unzip -q -o "$tmp"/pybullet-3.2.7-*.whl 'pybullet_data/kuka_iiwa/*' -d "$tmp/x"
mkdir -p "$dir"
cp -r "$tmp/x/pybullet_data/kuka_iiwa/." "$dir/"
sha256sum "$dir/model.urdf" "$dir"/meshes/link_*.stl
