#!/bin/sh
# Build the `tessera` container image from the release binary, without any registry:
# stage the binary and every library `ldd` lists (with the dynamic loader) in root/, then
# `podman build` the FROM-scratch Containerfile beside this script.
#
#   deploy/container/build.sh [IMAGE-NAME]     (default: tessera)
set -eu
here=$(cd "$(dirname "$0")" && pwd)
repo=$(cd "$here/../.." && pwd)
image=${1:-tessera}
cargo build --release --manifest-path "$repo/Cargo.toml"
binary="$repo/target/release/tessera"
root="$here/root"
rm -rf "$root"
mkdir -p "$root/usr/local/bin" "$root/work" "$root/var/cache/tessera" "$root/var/lib/tessera" "$root/tmp"
cp "$binary" "$root/usr/local/bin/tessera"
# Line tables are for profiling here; the image does without them.
strip --strip-debug "$root/usr/local/bin/tessera" 2>/dev/null || true
# Every library the binary links, at the path the loader looks for it.
ldd "$binary" | awk '/=> \// { print $3 } /^\t\/.*ld-linux/ { print $1 }' | while read -r lib; do
    mkdir -p "$root$(dirname "$lib")"
    cp -L "$lib" "$root$lib"
done
# The kernel's host name is read from /proc (a container's own); /etc/hostname is the fallback.
mkdir -p "$root/etc"
printf 'root:x:0:0::/work:/nonexistent\n' > "$root/etc/passwd"
podman build --runtime runc -t "$image" -f "$here/Containerfile" "$here"
echo "built image $image ($(du -sh "$root" | cut -f1) of files)"
