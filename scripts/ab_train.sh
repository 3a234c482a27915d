#!/usr/bin/env bash
# The same seeded `train --local` run in another commit and in this tree, alternating (who goes
# first swaps every pair): env-steps/s of each (env steps ÷ wall time, start-up included), the
# new ÷ old ratio per pair and its median, then whether every episode's metrics agree (they do
# when only speed changed; a preset change changes them).
#   bash scripts/ab_train.sh COMMIT [EPISODES=60] [PAIRS=2] [PRESET=small]
set -euo pipefail
cd "$(dirname "$0")/.."
commit=${1:?usage: scripts/ab_train.sh COMMIT [EPISODES] [PAIRS] [PRESET]}
episodes=${2:-60}; pairs=${3:-2}; preset=${4:-small}
py="$PWD/.venv/bin/python"
[ -x "$py" ] || { echo "no .venv here: run bash scripts/test.sh once first" >&2; exit 2; }
old=$(mktemp -d /tmp/ab-old-XXXXXX)
trap 'git worktree remove --force "$old" >/dev/null 2>&1 || true' EXIT
git worktree add --detach "$old" "$commit" >/dev/null
run() {  # run TREE OUT: one timed run of TREE's code (this venv), prints its wall seconds
  local start end
  start=$(date +%s.%N)
  (cd "$1" && PYTHONPATH="$1" "$py" -m mapf.cli train --local --preset "$preset" \
     --episodes "$episodes" --seed 0 --no-eval --out "$2" > "$2.log" 2>&1)
  end=$(date +%s.%N)
  echo "$end - $start" | bc
}
out=$(mktemp -d /tmp/ab-runs-XXXXXX)
for ((i = 1; i <= pairs; i++)); do
  if ((i % 2)); then order="old new"; else order="new old"; fi
  for side in $order; do
    tree=$([ "$side" = old ] && echo "$old" || echo "$PWD")
    wall=$(run "$tree" "$out/$side-$i")
    echo "$side-$i $wall" >> "$out/wall.txt"
    echo "pair $i $side $wall s"
  done
done
"$py" - "$out" "$pairs" <<'PY'
import json, statistics, sys
out, pairs = sys.argv[1], int(sys.argv[2])
timing = ("time", "per_s", "wall", "minutes")
wall = {run: float(s) for run, s in (line.split() for line in open(f"{out}/wall.txt"))}
def rows(run):
    return [json.loads(line) for line in open(f"{out}/{run}/metrics.jsonl")]
def rate(run):
    return rows(run)[-1]["env_steps"] / wall[run]
ratios = []
for i in range(1, pairs + 1):
    old, new = rate(f"old-{i}"), rate(f"new-{i}")
    ratios.append(new / old)
    print(f"pair {i}: old {old:.1f}, new {new:.1f} env-steps/s; new / old {new / old:.3f}")
print(f"new / old env-steps/s, median of {pairs} pairs: {statistics.median(ratios):.3f}")
def metrics(run):
    return [{k: v for k, v in r.items() if not any(t in k for t in timing)} for r in rows(run)]
same = all(metrics(f"old-{i}") == metrics(f"new-{i}") for i in range(1, pairs + 1))
print("every episode's metrics identical:", same)
PY
