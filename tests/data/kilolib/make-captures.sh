#!/usr/bin/env bash
# Makes tests/data/kilolib/tx-edges.csv from a kilolib checkout (not run by CI: no network there).
#
#   tests/data/kilolib/make-captures.sh PATH/TO/kilolib
#
# Builds kilolib.a there (its own Makefile, avr-gcc), builds kl_tx.c (this directory) against
# it in a temporary directory, and runs it in simavr through simavr-kilobot: after RUN it sends
# the messages of messages.txt in order, and the example `capture-kilolib-tx` records PB0's
# edges. kilolib's code is not copied here; only the recorded edges are.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../../.." && pwd)"
kilolib="$(cd "${1:?usage: make-captures.sh PATH/TO/kilolib}" && pwd)"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
make -C "$kilolib" build/kilolib.a >/dev/null
{
  echo "/* Generated from messages.txt by make-captures.sh. */"
  echo "#include <stdint.h>"
  n=$(grep -cv '^#' "$here/messages.txt")
  echo "#define MESSAGE_COUNT $n"
  echo "static const uint8_t MESSAGES[$n][10] = {"
  grep -v '^#' "$here/messages.txt" | while read -r line; do
    echo "  {$(for b in $line; do printf '0x%s, ' "$b"; done)},"
  done
  echo "};"
} > "$work/messages.h"
avr-gcc -mmcu=atmega328p -O2 -DF_CPU=8000000 -funsigned-char -fpack-struct -fshort-enums \
  -I"$kilolib" -I"$work" "$here/kl_tx.c" "$kilolib/build/kilolib.a" -o "$work/kl_tx.elf"
cd "$root"
cargo run --release -q -p simavr-kilobot --example capture-kilolib-tx -- \
  "$work/kl_tx.elf" "$here/messages.txt" "$here/tx-edges.csv"
echo "wrote $here/tx-edges.csv"
