#!/usr/bin/env bash
# Prints a folder on a RAM disk for temporary files and MLflow SQLite stores, created, or nothing
# when there is none: the first of $TACTILEGCN_RAMDISK (an empty value: none) or /dev/shm that
# is a writable folder with 2 GiB free, plus tactilegcn-$1-<uid>.
#   tmp=$(bash scripts/ramdisk.sh tests)
# Why: SQLite syncs the disk at every commit. On the 2-core CI machine a new MLflow store took
# 7.1 s on its disk against 1.5 s in /dev/shm, 50 logged values 1.38 s against 0.24 s
# (benchmarks/sqlite_store.py), and restoring results/' 243 runs 122 s against 82 s.
set -euo pipefail
root=${TACTILEGCN_RAMDISK-/dev/shm}
[[ -n "$root" && -d "$root" && -w "$root" ]] || exit 0
free_kib=$(df -Pk "$root" | awk 'NR == 2 {print $4}')
(( free_kib > 2 * 1024 * 1024 )) || exit 0
dir="$root/tactilegcn-${1:?usage: ramdisk.sh NAME}-$(id -u)"
mkdir -p "$dir"
echo "$dir"
