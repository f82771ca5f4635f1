#!/usr/bin/env bash
# The README's first command on a machine without the libraries: `make deps X` must install
# first and then build X with the flags of what it installed (the Makefile once looked the
# flags up while reading itself, before deps ran, and failed the first time). Stand-ins on
# PATH: pkg-config finds nothing until the stand-in apt-get has "installed" the packages.
# usage: tests/cli_setup.sh BUILD/nervesim
set -u
ROOT=$(cd "$(dirname "$0")/.." && pwd)
pass=0; fail=0
ok() { echo "ok   $1"; pass=$((pass + 1)); }
no() { echo "FAIL $1"; fail=$((fail + 1)); }
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
mkdir -p "$tmp/bin"
cat >"$tmp/bin/pkg-config" <<EOS
#!/bin/sh
[ -f "$tmp/installed" ] || exit 1
exec /usr/bin/pkg-config "\$@"
EOS
cat >"$tmp/bin/apt-get" <<EOS
#!/bin/sh
echo "stand-in apt-get \$*"; touch "$tmp/installed"
EOS
chmod +x "$tmp/bin/pkg-config" "$tmp/bin/apt-get"
mk() { PATH="$tmp/bin:$PATH" make -C "$ROOT" --no-print-directory BUILD="$tmp/build" "$@"; }

# without the libraries: a clear message naming them and the remedy, non-zero exit
out=$(mk -j2 "$tmp/build/src/io.o" 2>&1)
if [ $? -ne 0 ] && grep -q "missing libraries (pkg-config): hdf5-serial gsl inih cmocka" <<<"$out" \
   && grep -q "make deps" <<<"$out"; then ok "missing libraries named with the remedy"
else no "missing libraries: $out"; fi

# deps and a build in one invocation (io.c includes hdf5.h: it needs the HDF5 flags)
if [ "$(id -u)" = 0 ]; then
  rm -rf "$tmp/build"
  out=$(mk -j2 deps "$tmp/build/src/io.o" 2>&1)
  if [ $? -eq 0 ] && [ -f "$tmp/build/src/io.o" ] && grep -q "stand-in apt-get install" <<<"$out"; then
    ok "make deps X installs, then builds X with the new flags, in one invocation"
  else no "make deps X: $out"; fi
else
  echo "skip make deps X (not root)"
fi

# deps as non-root: refused with a message, non-zero exit
if [ "$(id -u)" = 0 ] && id nobody >/dev/null 2>&1; then
  out=$(su nobody -s /bin/sh -c "cd '$ROOT' && make --no-print-directory deps BUILD='$tmp/nb'" 2>&1)
  if [ $? -ne 0 ] && grep -q "needs root" <<<"$out"; then ok "make deps as non-root fails and says why"
  else no "make deps as non-root: $out"; fi
fi

echo "[==========] $((pass + fail)) test(s) run."
echo "[  PASSED  ] $pass test(s)."
[ $fail -gt 0 ] && echo "[  FAILED  ] $fail test(s), listed above."
[ $fail -eq 0 ]
