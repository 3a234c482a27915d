#!/usr/bin/env bash
# Wall time of the same seeded `train --local` run in another commit and in this tree,
# alternating (who goes first swaps every pair), then whether every episode's metrics agree.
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
    echo "pair $i $side $(run "$tree" "$out/$side-$i") s"
  done
done
"$py" - "$out" "$pairs" <<'EOF'
import json, sys
out, pairs = sys.argv[1], int(sys.argv[2])
timing = ("time", "per_s", "wall", "minutes")
def rows(path):
    return [{k: v for k, v in json.loads(line).items() if not any(t in k for t in timing)}
            for line in open(f"{path}/metrics.jsonl")]
same = all(rows(f"{out}/old-{i}") == rows(f"{out}/new-{i}") for i in range(1, pairs + 1))
print("every episode's metrics identical:", same)
EOF
