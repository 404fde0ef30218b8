#!/usr/bin/env bash
# Makes tests/data/kilolib/tx-edges.csv and rx-decodes.csv from a kilolib checkout (not run by
# CI: no network there).
#
#   tests/data/kilolib/make-captures.sh PATH/TO/kilolib
#
# Builds kilolib.a there (its own Makefile, avr-gcc), builds kl_tx.c (this directory) against
# it in a temporary directory, and runs it in simavr through simavr-kilobot: after RUN it sends
# the messages of messages.txt in order, and the example `capture-kilolib-tx` records PB0's
# edges. Then it builds kl_rx.c the same way and our firmware's `send-messages` build with the
# messages of messages.txt that kilolib passes to a program (types below 0x80; it acts on system
# messages itself), links our IR LED to kilolib's comparator in simavr (example
# `capture-kilolib-rx`) and records what kilolib decoded. kilolib's code is not copied here;
# only the recordings are.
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
avr-gcc -mmcu=atmega328p -O2 -DF_CPU=8000000 -funsigned-char -fpack-struct -fshort-enums \
  -I"$kilolib" "$here/kl_rx.c" "$kilolib/build/kilolib.a" -o "$work/kl_rx.elf"
grep -v '^#' "$here/messages.txt" | while read -r line; do
  set -- $line
  if [ $# -eq 10 ] && [ $((16#${10})) -lt 128 ]; then echo "$line"; fi
done > "$work/rx-messages.txt"
FIRMWARE_FEATURES=send-messages QS_TX_MESSAGES="$work/rx-messages.txt" \
  FIRMWARE_TARGET_DIR="$root/target/kilobot-variants/cargo" \
  scripts/build-firmware.sh "$work/fw" >/dev/null
cargo run --release -q -p simavr-kilobot --example capture-kilolib-rx -- \
  "$work/kl_rx.elf" "$work/fw/firmware-kilobot.elf" "$(wc -l < "$work/rx-messages.txt")" \
  "$here/rx-decodes.csv"
echo "wrote $here/rx-decodes.csv"
