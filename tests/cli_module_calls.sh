#!/usr/bin/env bash
# The file-level call graphs of the mechanics and the electrical module
# (tools/check_module_calls.py, nm over BUILD/src/{mech,electric}/*.o) are acyclic on this
# tree, and the check fails on two objects calling each
# other, naming the cycle.
# usage: tests/cli_module_calls.sh BUILD/nervesim
set -u
BIN=$1
BUILD=$(cd "$(dirname "$BIN")" && pwd)
ROOT=$(cd "$(dirname "$0")/.." && pwd)
PY=${PYTHON:-/usr/bin/python3}
CHECK="$ROOT/tools/check_module_calls.py"
pass=0; fail=0
ok() { echo "ok   $1"; pass=$((pass + 1)); }
no() { echo "FAIL $1"; fail=$((fail + 1)); }
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT

if out=$("$PY" "$CHECK" "$BUILD" 2>&1); then ok "module call graphs acyclic: $(tr '\n' ' ' <<<"$out")"; else no "call graph: $out"; fi

# two tiny objects that call each other form a cycle the check must report
printf '%s\n' 'int pong(int);' 'int ping(int n) { return n ? pong(n - 1) : 0; }' >"$tmp/ping.c"
printf '%s\n' 'int ping(int);' 'int pong(int n) { return n ? ping(n - 1) : 1; }' >"$tmp/pong.c"
printf '%s\n' 'int ping(int);' 'int leaf(void) { return ping(3); }' >"$tmp/leaf.c"
for f in ping pong leaf; do gcc -c -O0 "$tmp/$f.c" -o "$tmp/$f.o"; done
out=$("$PY" "$CHECK" "$tmp/leaf.o" "$tmp/ping.o" "$tmp/pong.o" 2>&1)
if [ $? -eq 1 ] && grep -q 'cycle: ping -> pong -> ping' <<<"$out" && grep -q 'ping calls pong: pong' <<<"$out"; then
  ok "two objects calling each other fail the check"
else no "cycle not caught: $out"; fi

# and a chain without a loop passes
out=$("$PY" "$CHECK" "$tmp/leaf.o" "$tmp/ping.o" 2>&1)
if [ $? -eq 0 ]; then ok "a chain without a loop passes"; else no "false cycle: $out"; fi

echo "[==========] $((pass + fail)) test(s) run."
echo "[  PASSED  ] $pass test(s)."
[ $fail -gt 0 ] && echo "[  FAILED  ] $fail test(s), listed above."
[ $fail -eq 0 ]
