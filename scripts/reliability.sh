#!/usr/bin/env bash
# The reliability loops of docs/RESULTS.md ("Reliability"): a small run
# disturbed many times at random points (kill -9, SIGINT, SIGTERM, two
# SIGINTs, a full disk at each write, corrupted checkpoints, cut logs,
# two writers, kill -9 of compare), each followed by the rerun a user
# would make. A case survives when the rerun ends with the rows of the
# undisturbed run (timing columns aside), or, where the damage cannot be
# undone, when posa refuses with a message naming the file.
#   scripts/reliability.sh POSA_BINARY [REPEATS]
set -uo pipefail
posa="$1"
n="${2:-50}"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
run="train --env Quadratic-m4-k2 --envs 2 --threads 1 --steps-per-iteration 256 --minibatches 4
     --epochs 8 --seed 7 --eval-every 5 --eval-episodes 2 --quiet --steps 10240"
RANDOM=2026

rows() { cut -d, -f1,2,5- "$1/progress.csv"; }
same_as_clean() {
  [ "$(rows "$1")" == "$(rows "$work/clean")" ] && cmp -s "$1/eval.csv" "$work/clean/eval.csv"
}
# The rerun after a disturbance: resume from the checkpoint if there is one.
rerun() {
  if [ -e "$1/checkpoint.posa" ]; then "$posa" train --resume "$1" > "$1.rerun" 2>&1
  else "$posa" $run --overwrite --out "$1" > "$1.rerun" 2>&1; fi
}
# Starts the run into $1, waits for $2 rows, then sends the signals $3...
disturb() {
  local d="$1" at="$2"; shift 2
  "$posa" $run --out "$d" > "$d.out" 2>&1 &
  local pid=$! i=0
  while [ "$(cat "$d/progress.csv" 2>/dev/null | wc -l)" -le "$at" ] && [ $i -lt 3000 ]; do
    sleep 0.005; i=$((i + 1))
  done
  for s in "$@"; do kill -s "$s" $pid 2> /dev/null; done
  wait $pid
}
report() { echo "$1: $2 of $3 survived"; }

"$posa" $run --out "$work/clean" > /dev/null 2>&1 || { echo "the clean run failed"; exit 1; }

for sig in KILL INT TERM "INT INT"; do
  ok=0
  for ((k = 0; k < n; k++)); do
    d="$work/sig$k"
    # shellcheck disable=SC2086
    disturb "$d" $((RANDOM % 39 + 1)) $sig
    rerun "$d" && same_as_clean "$d" && ok=$((ok + 1))
    rm -rf "$d" "$d".*
  done
  report "signal $sig at a random row, then the rerun" $ok $n
done

ok=0; writes=0
for ((w = 1; w < 200; w++)); do
  d="$work/full$w"
  POSA_FAIL_WRITE=$w "$posa" $run --out "$d" > "$d.out" 2>&1 && { rm -rf "$d" "$d".*; break; }
  writes=$w
  grep -q "cannot write $d/.*No space left on device" "$d.out" && rerun "$d" && same_as_clean "$d" &&
    ok=$((ok + 1))
  rm -rf "$d" "$d".*
done
report "a full disk at write N of the run (every N), then the rerun" $ok $writes

ok=0
size=$(stat -c %s "$work/clean/checkpoint.posa")
for ((k = 0; k < n; k++)); do
  d="$work/ck$k"; cp -r "$work/clean" "$d"
  at=$(( (RANDOM * 32768 + RANDOM) % size ))
  if ((k % 2 == 0)); then truncate -s "$at" "$d/checkpoint.posa"
  else printf '\xff' | dd of="$d/checkpoint.posa" bs=1 seek="$at" conv=notrunc status=none; fi
  "$posa" train --resume "$d" --steps 12800 > "$d.out" 2>&1
  [ $? -eq 1 ] && grep -q "checkpoint" "$d.out" && [ "$(wc -l < "$d.out")" -eq 1 ] && ok=$((ok + 1))
  rm -rf "$d" "$d".*
done
report "a checkpoint cut or with a byte changed at a random offset: resume refused, naming it" $ok $n

ok=0
size=$(stat -c %s "$work/clean/progress.csv")
for ((k = 0; k < n; k++)); do
  d="$work/log$k"; cp -r "$work/clean" "$d"
  truncate -s $(( (RANDOM * 32768 + RANDOM) % size )) "$d/progress.csv"
  before=$(md5sum < "$d/progress.csv")
  "$posa" train --resume "$d" --steps 12800 > "$d.out" 2>&1
  [ $? -eq 1 ] && grep -q "progress.csv" "$d.out" && [ "$(md5sum < "$d/progress.csv")" == "$before" ] &&
    ok=$((ok + 1))
  rm -rf "$d" "$d".*
done
report "progress.csv cut at a random offset: resume refused, naming it, the log unchanged" $ok $n

ok=0
for ((k = 0; k < n / 5; k++)); do
  d="$work/two$k"
  "$posa" $run --out "$d" > "$d.a" 2>&1 & a=$!
  "$posa" $run --out "$d" > "$d.b" 2>&1 & b=$!
  wait $a; ea=$?; wait $b; eb=$?
  [ $((ea + eb)) -eq 1 ] && grep -q "is being written by process" "$d.a" "$d.b" && same_as_clean "$d" &&
    ok=$((ok + 1))
  rm -rf "$d" "$d".*
done
report "two posa train into one directory at once: one runs, the other is refused" $ok $((n / 5))

printf 'envs = 2\nsteps-per-iteration = 256\nminibatches = 4\nepochs = 8\n' > "$work/run.toml"
cmp_args="compare --env Quadratic-m4-k2 --estimators ppo,asdg --seeds 1,2 --steps 10240 --jobs 2
          --train-config $work/run.toml"
"$posa" $cmp_args --out "$work/cmp-clean" > /dev/null 2>&1 || { echo "the clean compare failed"; exit 1; }
ok=0
for ((k = 0; k < n / 5; k++)); do
  d="$work/cmp$k"
  "$posa" $cmp_args --out "$d" > "$d.out" 2>&1 &
  pid=$!
  sleep "0.$((RANDOM % 10))$((RANDOM % 10))"
  kill -9 $pid; wait $pid
  "$posa" $cmp_args --out "$d" > "$d.rerun" 2>&1 &&
    cmp -s "$d/summary.json" "$work/cmp-clean/summary.json" &&
    ok=$((ok + 1))
  rm -rf "$d" "$d".*
done
report "kill -9 of posa compare at a random time, then the same command at once" $ok $((n / 5))
