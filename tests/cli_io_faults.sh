#!/usr/bin/env bash
# I/O faults: an unwritable output directory and a full disk (a file-size limit makes every
# write past it fail with EFBIG, as ENOSPC would) give a clear error, exit 3, and leave no
# output that looks complete; an earlier output survives a failed overwrite with --force.
# The test hook NERVESIM_IO_FAIL (io.h) fails a chosen dataset write, flush, fsync, rename or
# create with ENOSPC, EDQUOT, EIO, EROFS or EACCES: the message names the file, the step and
# the system's reason ("disk full" for ENOSPC/EDQUOT), no .tmp is left, and an earlier output
# and its .xdmf sidecar are untouched.
set -u
NS=$(realpath "${1:-build/nervesim}")
ROOT=$(pwd)
T=$(mktemp -d /tmp/ns_io_XXXXXX)
trap 'chmod -R u+w "$T"; rm -rf "$T"' EXIT
pass=0; fail=0
ok() { echo "[       OK ] $1"; pass=$((pass + 1)); }
bad() { echo "[  FAILED  ] $1: $2"; fail=$((fail + 1)); }
S=("$ROOT/scenes/bundle_electrical.ini" --set scene.t_end_ms=2 --set grid.cells_per_diameter=6
   --set grid.hz_um=1 --quiet)

msg=$("$NS" run "${S[@]}" -o "$T/no/such/dir/x.h5" 2>&1); rc=$?
if [ $rc -eq 3 ] && grep -q "no/such/dir" <<<"$msg" && [ -z "$(find "$T" -name '*.h5*')" ]; then
  ok missing_directory_refused; else bad missing_directory_refused "rc=$rc $msg"; fi

mkdir "$T/ro" && chmod a-w "$T/ro"
if [ "$(id -u)" != 0 ]; then  # root writes through permissions: only meaningful for users
  msg=$("$NS" run "${S[@]}" -o "$T/ro/x.h5" 2>&1); rc=$?
  [ $rc -eq 3 ] && grep -q "ro/x.h5" <<<"$msg" && [ -z "$(ls "$T/ro")" ] && ok readonly_directory_refused \
    || bad readonly_directory_refused "rc=$rc $msg"
fi

# a full disk: 64 KiB is far less than the output (about 0.5 MiB)
msg=$(ulimit -f 64; trap '' XFSZ; "$NS" run "${S[@]}" -o "$T/full.h5" 2>&1); rc=$?
if [ $rc -eq 3 ] && grep -q "full.h5.tmp: .* failed: file too large .*(File too large)" <<<"$msg" && [ ! -e "$T/full.h5" ] && [ ! -e "$T/full.h5.tmp" ]; then
  ok disk_full_no_output; else bad disk_full_no_output "rc=$rc $msg; $(ls "$T")"; fi

# a dataset larger than HDF5's buffers fails in the write itself, not at the commit: the message
# names the file and the dataset (it was the empty "nervesim: " for the t = 0 snapshot and for
# the /profiles written after the run)
msg=$(ulimit -f 64; trap '' XFSZ; "$NS" run "$ROOT/scenes/bundle_electrical.ini" --set scene.t_end_ms=0.2 \
      --set grid.hz_um=1 --set output.snapshot_interval_ms=0.1 --quiet -o "$T/snap.h5" 2>&1); rc=$?
if [ $rc -eq 3 ] && grep -q "snap.h5.tmp: writing dataset /fields/000000/V_mV" <<<"$msg" && [ ! -e "$T/snap.h5" ]; then
  ok disk_full_snapshot_names_dataset; else bad disk_full_snapshot_names_dataset "rc=$rc $msg"; fi
msg=$(ulimit -f 64; trap '' XFSZ; "$NS" run "${S[@]}" --set scene.t_end_ms=10 --set output.probe_interval_ms=0.01 \
      -o "$T/prof.h5" 2>&1); rc=$?
if [ $rc -eq 3 ] && grep -q "prof.h5.tmp: writing dataset /profiles/f1/V_mV" <<<"$msg" && [ ! -e "$T/prof.h5" ]; then
  ok disk_full_profiles_names_dataset; else bad disk_full_profiles_names_dataset "rc=$rc $msg"; fi

# an earlier complete output survives a --force rerun that fails on the full disk
"$NS" run "${S[@]}" -o "$T/keep.h5" >/dev/null 2>&1; sum0=$(md5sum <"$T/keep.h5")
msg=$(ulimit -f 64; trap '' XFSZ; "$NS" run "${S[@]}" --force -o "$T/keep.h5" 2>&1); rc=$?
if [ $rc -eq 3 ] && [ "$(md5sum <"$T/keep.h5")" = "$sum0" ] && [ ! -e "$T/keep.h5.tmp" ]; then
  ok earlier_output_survives_failed_force; else bad earlier_output_survives_failed_force "rc=$rc $msg"; fi

# the hook: NAME SPEC GREP [--force]: against a fresh path, then over an earlier output
mkdir "$T/h"
"$NS" run "${S[@]}" -o "$T/h/old.h5" >/dev/null 2>&1 || bad hook_reference "exit $?"
sums0=$(md5sum "$T/h/old.h5" "$T/h/old.xdmf")
hook() {
  local name=$1 spec=$2 pat=$3 msg rc
  msg=$(NERVESIM_IO_FAIL=$spec "$NS" run "${S[@]}" -o "$T/h/new.h5" 2>&1); rc=$?
  if [ $rc -eq 3 ] && grep -q -- "$pat" <<<"$msg" && grep -q "h/new.h5 was not written" <<<"$msg" \
     && [ -z "$(ls "$T/h" | grep -v '^old\.')" ]; then ok "${name}_fresh"
  else bad "${name}_fresh" "rc=$rc $msg; $(ls "$T/h")"; fi
  msg=$(NERVESIM_IO_FAIL=$spec "$NS" run "${S[@]}" -o "$T/h/old.h5" --force 2>&1); rc=$?
  if [ $rc -eq 3 ] && grep -q -- "$pat" <<<"$msg" && grep -q "earlier file there is unchanged" <<<"$msg" \
     && [ "$(md5sum "$T/h/old.h5" "$T/h/old.xdmf")" = "$sums0" ] && [ "$(ls "$T/h" | wc -l)" -eq 2 ]; then
    ok "${name}_keeps_earlier"
  else bad "${name}_keeps_earlier" "rc=$rc $msg; $(ls "$T/h")"; fi
}
hook write_disk_full write:3 "h/[a-z]*\\.h5\\.tmp: writing dataset /probes/f1/V_mV (41 values) failed: disk full (No space left on device)"
hook last_write_disk_full write:40 "\.h5\.tmp: writing dataset /[A-Za-z/_0-9]* ([0-9]* values) failed: disk full"
hook flush_quota commit@EDQUOT "\.h5\.tmp: flushing it to disk failed: disk full: the disk quota is used up"
hook fsync_eio fsync@EIO "\.h5\.tmp: fsync failed: Input/output error; the partial file was removed"
hook rename_erofs rename@EROFS "\.h5\.tmp: renaming it into place failed: Read-only file system"
hook create_eacces create@EACCES "\.h5\.tmp: cannot create the file: Permission denied"

# a periodic checkpoint that cannot be written: a warning naming it and why, the run goes on
msg=$(NERVESIM_IO_FAIL=commit "$NS" run "${S[@]}" --checkpoint-every-ms 0.5 -o "$T/h/ck.h5" 2>&1); rc=$?
if [ $rc -eq 0 ] && grep -q "warning: no checkpoint at t = 0.5 ms: .*h/ck.ckpt.h5.tmp: flushing it to disk failed: disk full" <<<"$msg" \
   && [ -f "$T/h/ck.h5" ] && [ -z "$(ls "$T/h" | grep ckpt)" ]; then
  ok checkpoint_disk_full_warns; else bad checkpoint_disk_full_warns "rc=$rc $msg; $(ls "$T/h")"; fi

echo "[==========] $((pass + fail)) test(s) run."
echo "[  PASSED  ] $pass test(s)."
[ $fail -gt 0 ] && echo "[  FAILED  ] $fail test(s), listed above."
[ $fail -eq 0 ]
