#!/usr/bin/env bash
# Regenerates specs/validate/two-ibr/ through the real pipeline: for each of the seed's two
# inverters, its private model -> gain-cert certify (expires 2036-01-01) -> sei-design design
# (paper rule; sigma = 0.3 for IBR 1, 0.23 for IBR 2, the seed's). The signing key is made
# in a temporary directory and discarded; only the public key, certificates and designs are
# kept. Run from the repository root after
#   cargo build --release -p gain-cert -p sei-design
set -euo pipefail
B="$PWD/target/release"
OUT=specs/validate/two-ibr
TMP=$(mktemp -d)
trap 'rm -rf "$TMP"' EXIT
mkdir -p "$OUT"
"$B/gain-cert" keygen --out "$TMP/keys" --name example-manufacturer
cp "$TMP/keys/example-manufacturer.pub" "$OUT/"
for spec in "ibr1 gfm-pogaku 0.3 K_iv=390" "ibr2 gfm-kiv78 0.23 K_iv=78"; do
    set -- $spec
    "$B/gain-cert" model --ibr "specs/ibr/$2.json" --out "$TMP/$1.model.json"
    (cd "$OUT" && "$B/gain-cert" certify --model "$TMP/$1.model.json" \
        --key "$TMP/keys/example-manufacturer.key" \
        --product "GFM droop inverter, $4 (seed's two-IBR system)" \
        --issued-at 2026-12-14T00:00:00Z --expires 2036-01-01 \
        --opening "$TMP/$1.opening.json" --out "$1.cert.json" &&
        "$B/sei-design" design --cert "$1.cert.json" --pub example-manufacturer.pub \
            --sigma "$3" --out "$1.design.json")
done
