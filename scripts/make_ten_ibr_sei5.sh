#!/usr/bin/env bash
# Regenerates specs/scenarios/ten-ibr-sei5/ through the real pipeline: IBR 5's model
# (K_iv = 10) -> gain-cert certify -> sei-design design (paper rule, sigma = 0.3).
# The signing key is generated in a temporary directory and discarded; only the public key,
# the certificate and the design are kept. Run from the repository root after
#   cargo build --release -p gain-cert -p sei-design
set -euo pipefail
B="$PWD/target/release"
OUT=specs/scenarios/ten-ibr-sei5
TMP=$(mktemp -d)
trap 'rm -rf "$TMP"' EXIT
"$B/gain-cert" keygen --out "$TMP/keys" --name example-manufacturer
"$B/gain-cert" model --ibr specs/ibr/gfm-kiv10.json --out "$TMP/ibr5.model.json"
cp "$TMP/keys/example-manufacturer.pub" "$OUT/"
cd "$OUT"
"$B/gain-cert" certify --model "$TMP/ibr5.model.json" --key "$TMP/keys/example-manufacturer.key" \
    --product "GFM droop inverter, K_iv = 10 (ten-IBR system, IBR 5)" \
    --issued-at 2026-12-14T00:00:00Z --opening "$TMP/ibr5.opening.json" --out ibr5.cert.json
"$B/sei-design" design --cert ibr5.cert.json --pub example-manufacturer.pub --sigma 0.3 --out ibr5.design.json
