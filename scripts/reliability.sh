#!/usr/bin/env bash
# The reliability loops of docs/RESULTS.md ("Reliability"): a small run
# disturbed many times at random points (kill -9, SIGINT, SIGTERM, two
# SIGINTs, a full disk at each write, corrupted checkpoints, cut logs,
# two writers, kill -9 of compare), each followed by the rerun a user
# would make. A case survives when the rerun ends with the rows of the
# undisturbed run (timing columns aside), or, where the damage cannot be
# undone, when posa refuses with a message naming the file.
# Then single cases of input a user gives by mistake (a config directory,
# a key twice, another run's checkpoint, nested composites, a NaN from a
# Python task, ...), each of which must be honoured or refused in one
# line naming the problem; the Python ones need the package beside the
# binary (BUILD/python for BUILD/bin/posa).
#   scripts/reliability.sh POSA_BINARY [REPEATS]
# REPEATS 0 runs the single cases alone.
set -uo pipefail
posa="$1"
n="${2:-50}"
python_dir="$(cd "$(dirname "$posa")/.." && pwd)/python"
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
[ "$n" -eq 0 ] && single_cases_only=1 || single_cases_only=0

if [ "$single_cases_only" -eq 0 ]; then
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
fi

# Single cases. refused CASE NEEDLE CMD...: CMD fails with one line holding
# NEEDLE (CLI11's "Run with --help" aside).
ok=0; cases=0
refused() {
  local what="$1" needle="$2"; shift 2
  local out="$work/case.out"
  cases=$((cases + 1))
  "$@" > "$out" 2>&1 && { echo "  not refused: $what"; return; }
  grep -v "^Run with --help" "$out" | grep -v '^$' > "$out.own"
  if [ "$(wc -l < "$out.own")" -le 1 ] && grep -q -F -- "$needle" "$out.own"; then ok=$((ok + 1))
  else echo "  not one line naming it: $what: $(head -c 300 "$out")"; fi
}
# honoured CASE CHECK CMD...: CMD succeeds and the shell test CHECK holds.
honoured() {
  local what="$1" check="$2"; shift 2
  cases=$((cases + 1))
  if "$@" > "$work/case.out" 2>&1 && eval "$check"; then ok=$((ok + 1))
  else echo "  not honoured: $what: $(head -c 300 "$work/case.out")"; fi
}
c="$work/cases"; mkdir -p "$c/emptydir"
small="--env Quadratic-m4-k2 --envs 2 --threads 1 --steps-per-iteration 256 --minibatches 4 --epochs 2 --quiet"
printf 'steps = 2048.5\n' > "$c/fraction.toml"
printf 'steps = 2048\nsteps = 4096\n' > "$c/twice.toml"
refused "--config of an empty directory" "is a directory, not a settings file" \
  "$posa" train $small --config "$c/emptydir" --out "$c/r1"
refused "a fractional integer in a config file" "steps: '2048.5' is not an integer" \
  "$posa" train $small --config "$c/fraction.toml" --out "$c/r2"
refused "a key twice in a config file" "is set a second time" \
  "$posa" train $small --config "$c/twice.toml" --out "$c/r3"
cp -r "$work/clean" "$c/other"
"$posa" train --env Hopper-v4 --envs 1 --threads 1 --steps-per-iteration 256 --minibatches 4 \
  --epochs 1 --steps 256 --quiet --out "$c/hopper" > /dev/null 2>&1
cp "$c/hopper/checkpoint.posa" "$c/other/checkpoint.posa"
refused "posa eval of another run's checkpoint" "is not the run of" "$posa" eval --run "$c/other"
refused "posa export of another run's checkpoint" "is not the run of" \
  "$posa" export --run "$c/other" --out "$c/p.h"
refused "nested composites past 64 copies" "holds 4096 copies" \
  "$posa" train --env 64x-64x-Hopper-v4 --quiet --out "$c/r4"
cp -r "$work/clean" "$c/ckdir"; rm "$c/ckdir/checkpoint.posa"; mkdir "$c/ckdir/checkpoint.posa"
refused "a checkpoint that is a directory" "is a directory, not a file" "$posa" eval --run "$c/ckdir"
refused "a plugin that is a directory" "is a directory, not a shared library" \
  "$posa" envs --env-plugin "$c/emptydir"
refused "a plugin that is /dev/null" "is not a regular file" "$posa" envs --env-plugin /dev/null
honoured "a bare boolean flag" "grep -q '\"tensorboard\": true' '$c/r5/config.json'" \
  "$posa" train $small --steps 256 --tensorboard --out "$c/r5"
"$posa" train $small --seed 7 --eval-every 5 --eval-episodes 2 --steps 9984 --out "$c/ev" > /dev/null 2>&1
cp "$c/ev/eval.csv" "$c/ev.full"; head -n -1 "$c/ev.full" > "$c/ev/eval.csv"
honoured "an evaluation cut off at the run's last iteration" "cmp -s '$c/ev/eval.csv' '$c/ev.full'" \
  "$posa" train --resume "$c/ev" --quiet
honoured "a long first iteration is told" "grep -q 'is still running after' '$work/case.out'" \
  env POSA_FIRST_NOTICE_SECONDS=0.05 "$posa" train --env Hopper-v4 --envs 1 --threads 1 \
  --policy-hidden 512,512 --steps 2048 --out "$c/r6"
if [ -d "$python_dir/posa" ] && [ -x /usr/bin/python3 ]; then
  # The script's exception as one line, as a user reads its message.
  py() {
    PYTHONPATH="$python_dir" /usr/bin/python3 -W ignore -c "import sys
try:
    exec(sys.argv[1])
except Exception as e:
    print(f'{type(e).__name__}: {e}')
    sys.exit(1)" "$1"
  }
  bandit='import numpy as np, posa
class Bandit:
    def __init__(self):
        self.observation_space = posa.Box(-1, 1, (2,)); self.action_space = posa.Box(-1, 1, (2,))
    def reset(self, seed=None, options=None): return np.zeros(2), {}
    def step(self, a): return np.zeros(2), -float(np.sum(a * a)), True, False, {}
small = dict(envs=2, threads=1, steps_per_iteration=256, minibatches=4, epochs=2)
'
  honoured "posa.train(resume=DIR, steps=N) extends the run" "true" py "$bandit
posa.train('Quadratic-m4-k2', steps=512, out='$c/p1', **small)
assert len(posa.train(resume='$c/p1', steps=1024).progress['iteration']) == 4"
  refused "posa.train(resume=DIR) with a changed setting" "learning_rate 0.01 differs" py "$bandit
posa.train(resume='$c/p1', steps=2048, learning_rate=1e-2)"
  honoured "posa.load of a Python environment's run acts" "true" py "$bandit
posa.train(Bandit, steps=512, out='$c/p2', **small)
assert posa.load('$c/p2').act(np.zeros(2)).shape == (2,)
assert posa.load('$c/p2', env=Bandit).evaluate(episodes=2)['episodes'] == 2"
  honoured "an unpicklable environment trains from its class" "true" py "$bandit
class Unpicklable(Bandit):
    def __init__(self): super().__init__(); self.f = open('/dev/null')
posa.train(Unpicklable, steps=512, out='$c/p3', **small)"
  refused "a NaN observation from a Python environment" "returned a non-finite observation[0]" py "$bandit
class Nan(Bandit):
    def step(self, a): return np.array([np.nan, 0.0]), 0.0, False, False, {}
posa.train(Nan(), steps=512, out='$c/p4', **small)"
  refused "a text reward from a Python environment" "returned a reward of type str" py "$bandit
class Text(Bandit):
    def step(self, a): return np.zeros(2), 'x', True, False, {}
posa.train(Text(), steps=512, out='$c/p5', **small)"
  refused "posa.make_vec past 4,096 environments" "num_envs must be 1..4096" py "import posa
posa.make_vec('Hopper-v4', 100000)"
fi
report "single cases of a mistaken input: honoured, or refused in one line naming it" $ok $cases
