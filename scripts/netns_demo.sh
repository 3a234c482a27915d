#!/usr/bin/env bash
# Three "machines" in network namespaces: train tiny over zenoh, cut one worker host's link, plug it back.
#
#   sudo bash scripts/netns_demo.sh            # needs root (ip netns), iproute2, the .venv
#   PHASE_S=60 sudo bash scripts/netns_demo.sh # seconds per phase (default 30)
#
# hub  (mapf-hub-<tag>): a bridge at <subnet>.1; router, replay, target_averager, env_worker
# a    (mapf-a-<tag>):   agent workers a1, a2 at <subnet>.2
# b    (mapf-b-<tag>):   agent worker b1 at <subnet>.3
# Phases: train with both hosts; `ip link set <a's port> down` at the hub; `... up` again.
# The averager's log line per θ⁻ round ("θ⁻ vN from a1, a2, b1") shows who contributed.
# Everything is killed and the namespaces deleted on exit (also on Ctrl-C).
set -euo pipefail
cd "$(dirname "$0")/.."

PY=${PY:-.venv/bin/python}
PHASE_S=${PHASE_S:-30}
SUBNET=${SUBNET:-10.231.$((RANDOM % 250)).}
TAG=${TAG:-$(printf '%04x' $((RANDOM % 65536)))}
RUN=netns-demo-$TAG
LOGS=$(mktemp -d /tmp/netns_demo.XXXXXX)
HUB=mapf-hub-$TAG A=mapf-a-$TAG B=mapf-b-$TAG
ROUTER=tcp/${SUBNET}1:7447

[ "$(id -u)" = 0 ] || { echo "netns_demo: needs root (ip netns add)" >&2; exit 2; }
[ -x "$PY" ] || { echo "netns_demo: no $PY (run bash scripts/test.sh once)" >&2; exit 2; }

cleanup() {
  trap - EXIT INT TERM
  echo "netns_demo: stopping; logs in $LOGS"
  local ns pids i
  for ns in "$HUB" "$A" "$B"; do
    # shellcheck disable=SC2046
    kill -TERM $(ip netns pids "$ns" 2>/dev/null) 2>/dev/null || true
  done
  for i in $(seq 50); do  # a service stops in under 5 s on SIGTERM
    pids=$(for ns in "$HUB" "$A" "$B"; do ip netns pids "$ns" 2>/dev/null; done)
    [ -z "$pids" ] && break
    sleep 0.2
  done
  for ns in "$HUB" "$A" "$B"; do
    # shellcheck disable=SC2046
    kill -KILL $(ip netns pids "$ns" 2>/dev/null) 2>/dev/null || true
    ip netns del "$ns" 2>/dev/null || true
  done
}
trap cleanup EXIT INT TERM

# ---- the network: a bridge in the hub, one veth per host plugged into it -------------------
ip netns add "$HUB"
ip -n "$HUB" link set lo up
ip -n "$HUB" link add br0 type bridge forward_delay 0
ip -n "$HUB" addr add "${SUBNET}1/24" dev br0
ip -n "$HUB" link set br0 up
n=2
for host in a b; do
  ns=mapf-$host-$TAG
  ip netns add "$ns"
  ip -n "$ns" link set lo up
  ip link add "vh$host$TAG" type veth peer name "vx$host$TAG"
  ip link set "vh$host$TAG" netns "$HUB"
  ip -n "$HUB" link set "vh$host$TAG" master br0 up
  ip link set "vx$host$TAG" netns "$ns"
  ip -n "$ns" addr add "${SUBNET}$n/24" dev "vx$host$TAG"
  ip -n "$ns" link set "vx$host$TAG" up
  n=$((n + 1))
done

# ---- the services, configured only by MAPF_* variables ----------------------------------
export MAPF_RUN=$RUN MAPF_PRESET=tiny MAPF_PRESET_OVERRIDES='{"target_every": 50}'
export MAPF_ZENOH__MODE=client MAPF_ZENOH__CONNECT=$ROUTER MAPF_METRICS_INTERVAL_S=1
export MAPF_TORCH_THREADS=1 OMP_NUM_THREADS=1 PYTHONUNBUFFERED=1

start() {  # start NS ID [VAR=VALUE...] -- PYTHON-ARGS...
  local ns=$1 id=$2 vars=()
  shift 2
  while [ "$1" != "--" ]; do vars+=("$1"); shift; done
  shift
  env MAPF_SERVICE_ID="$id" ${vars[@]+"${vars[@]}"} ip netns exec "$ns" "$PY" "$@" \
    >"$LOGS/$id.log" 2>&1 &
  disown
}

start "$HUB" router -- -m mapf.cli router --listen "$ROUTER"
sleep 2
start "$HUB" rep -- -m services.replay
start "$HUB" avg MAPF_ROUND_DEADLINE_S=2 -- -m services.target_averager
start "$A" a1 MAPF_SLOTS=4 -- -m services.agent_worker
start "$A" a2 MAPF_SLOTS=4 -- -m services.agent_worker
start "$B" b1 MAPF_SLOTS=4 -- -m services.agent_worker
sleep 10  # the workers come up first, so the first episode maps bodies onto every one
start "$HUB" env1 -- -m services.env_worker
echo "netns_demo: router $ROUTER; hub $HUB, host a $A (a1, a2), host b $B (b1); logs $LOGS"
touch "$LOGS/avg.log"
tail --pid=$$ -n +1 -F "$LOGS/avg.log" 2>/dev/null | grep --line-buffered "θ⁻" &

phase() { echo "==== $(date +%T) $*"; sleep "$PHASE_S"; }
phase "training with hosts a and b"
ip -n "$HUB" link set "vha$TAG" down
phase "host a's link is DOWN: its workers drop out after the ~10 s lease; b1 trains on"
ip -n "$HUB" link set "vha$TAG" up
phase "host a's link is UP again: a1 and a2 reconnect and rejoin the rounds"
