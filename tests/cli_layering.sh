#!/usr/bin/env bash
# The kernel layering check (tools/check_layering.sh) passes on this tree, and fails when a
# kernel includes a module header or calls a function outside its allow-list.
# usage: tests/cli_layering.sh BUILD/nervesim
set -u
BIN=$1
BUILD=$(cd "$(dirname "$BIN")" && pwd)
ROOT=$(cd "$(dirname "$0")/.." && pwd)
CHECK="$ROOT/tools/check_layering.sh"
pass=0; fail=0
ok() { echo "ok   $1"; pass=$((pass + 1)); }
no() { echo "FAIL $1"; fail=$((fail + 1)); }
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT

if out=$(bash "$CHECK" "$BUILD" 2>&1); then ok "layering holds on this tree"; else no "layering: $out"; fi

# a kernel that includes a module header is refused, with the file and the header named
mkdir -p "$tmp/src/kernels" "$tmp/src/include/nervesim/kernels"
cp "$ROOT"/kernels/*.c "$ROOT"/kernels/*.h "$tmp/src/kernels/"
cp "$ROOT"/include/nervesim/kernels/*.h "$tmp/src/include/nervesim/kernels/"
sed -i '0,/#include "nervesim\/kernels\/couple.h"/s//#include "nervesim\/kernels\/couple.h"\n#include "nervesim\/mech.h"/' "$tmp/src/kernels/couple.c"
out=$(LAYERING_ROOT="$tmp/src" bash "$CHECK" "$BUILD" 2>&1)
if [ $? -ne 0 ] && grep -q 'kernels/couple.c includes "nervesim/mech.h"' <<<"$out"; then
  ok "a kernel including a module header fails the check"
else no "module header include not caught: $out"; fi

# a kernel object calling a module function (ns_alloc_double) or stdio is refused
mkdir -p "$tmp/b/kernels"
printf '%s\n' '#include <stdio.h>' 'double *ns_alloc_double(long n);' \
  'double k(double x) { printf("%g", x); return *ns_alloc_double(1) + x; }' >"$tmp/bad.c"
gcc -c -O1 "$tmp/bad.c" -o "$tmp/b/kernels/bad.o"
cp "$BUILD"/kernels/*.o "$tmp/b/kernels/"
out=$(bash "$CHECK" "$tmp/b" 2>&1)
if [ $? -ne 0 ] && grep -q 'bad.o calls ns_alloc_double' <<<"$out" && grep -q 'bad.o calls printf' <<<"$out"; then
  ok "a kernel object calling a module function or printf fails the check"
else no "forbidden calls not caught: $out"; fi

echo "[==========] $((pass + fail)) test(s) run."
echo "[  PASSED  ] $pass test(s)."
[ $fail -gt 0 ] && echo "[  FAILED  ] $fail test(s), listed above."
[ $fail -eq 0 ]
