#!/usr/bin/env bash
# The bad-input corpus: every tests/bad_scenes/*.ini must be refused by `run` with exit code 2
# (or its "; exit:" code) and a message containing its "; expect:" text, and no output (nor temporary) may appear.
set -u
NS=$(realpath "${1:-build/nervesim}")
T=$(mktemp -d /tmp/ns_bad_XXXXXX)
trap 'rm -rf "$T"' EXIT
pass=0; fail=0
for f in tests/bad_scenes/*.ini; do
  name=$(basename "$f" .ini)
  # CR and CRLF line ends (some files test them) read as lines here too
  expect=$(tr -d '\0' <"$f" | tr '\r' '\n' | head -1 | sed -n 's/^; expect: //p')
  want=$(tr '\r' '\n' <"$f" | sed -n 's/^; exit: //p' | head -1); want=${want:-2}
  msg=$("$NS" run "$f" -o "$T/$name.h5" --quiet 2>&1); rc=$?
  if [ $rc -eq "$want" ] && grep -qF -- "$expect" <<<"$msg" && [ -z "$(ls -A "$T")" ]; then
    echo "[       OK ] $name"; pass=$((pass + 1))
  else
    echo "[  FAILED  ] $name: rc=$rc, expected '$expect', got: $msg"; fail=$((fail + 1)); rm -f "$T"/*
  fi
done
echo "[==========] $((pass + fail)) test(s) run."
echo "[  PASSED  ] $pass test(s)."
[ $fail -gt 0 ] && echo "[  FAILED  ] $fail test(s), listed above."
[ $fail -eq 0 ]
