#!/usr/bin/env bash
# Builds local stand-ins for the Dockerfile's two base images on a machine that reaches Debian's
# mirror and crates.io but not Docker Hub (as lgrhp's development machine):
#   debian:bookworm-slim  <- debootstrap --variant=minbase bookworm
#   rust:1-bookworm       <- the same + gcc, libc6-dev, ca-certificates, this machine's stable
#                            Rust toolchain (laid out as in the official image: RUSTUP_HOME=
#                            /usr/local/rustup, CARGO_HOME=/usr/local/cargo) and this machine's
#                            extra CA certificates (/usr/local/share/ca-certificates/*.crt, for a
#                            TLS-intercepting proxy in front of crates.io)
# Then: docker build --network host -t lgrhp .
# Needs root, debootstrap (apt-get install debootstrap) and a running Docker engine.
set -euo pipefail
work=${WORK:-/tmp/lgrhp-base-images}
mirror=${MIRROR:-http://deb.debian.org/debian}
toolchain=${RUSTUP_HOME:-$HOME/.rustup}/toolchains/stable-x86_64-unknown-linux-gnu
cargo_bin=${CARGO_HOME:-$HOME/.cargo}/bin
[ -d "$toolchain" ] || { echo "no stable toolchain at $toolchain" >&2; exit 1; }
mkdir -p "$work"

if [ ! -x "$work/slim/bin/bash" ]; then
    debootstrap --variant=minbase bookworm "$work/slim" "$mirror"
fi
tar -C "$work/slim" -c . | docker import - debian:bookworm-slim

rm -rf "$work/rust" && cp -a "$work/slim" "$work/rust"
cp /etc/resolv.conf "$work/rust/etc/resolv.conf"
chroot "$work/rust" /bin/bash -c 'apt-get update -qq && DEBIAN_FRONTEND=noninteractive \
    apt-get install -y -qq --no-install-recommends gcc libc6-dev ca-certificates >/dev/null && apt-get clean'
if compgen -G "/usr/local/share/ca-certificates/*.crt" >/dev/null; then
    cp /usr/local/share/ca-certificates/*.crt "$work/rust/usr/local/share/ca-certificates/"
    chroot "$work/rust" update-ca-certificates >/dev/null
fi
mkdir -p "$work/rust/usr/local/rustup/toolchains" "$work/rust/usr/local/cargo/bin"
cp -a "$toolchain" "$work/rust/usr/local/rustup/toolchains/"
printf 'default_toolchain = "stable-x86_64-unknown-linux-gnu"\nversion = "12"\n' \
    > "$work/rust/usr/local/rustup/settings.toml"
for b in cargo rustc rustdoc rustup; do cp -a "$cargo_bin/$b" "$work/rust/usr/local/cargo/bin/"; done
tar -C "$work/rust" -c . | docker import \
    -c 'ENV RUSTUP_HOME=/usr/local/rustup' -c 'ENV CARGO_HOME=/usr/local/cargo' \
    -c 'ENV PATH=/usr/local/cargo/bin:/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin' \
    - rust:1-bookworm
docker run --rm rust:1-bookworm cargo --version
