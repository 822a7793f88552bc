#!/usr/bin/env bash
# A small network of hosts on this machine: one Linux network namespace per host, each with its
# own address on one Ethernet segment (a veth pair per host into a bridge, which lives in a
# namespace of its own so nothing of the machine's own network is touched), and the faults a
# real network has, applied to one host's link. Needs root, iproute2 and nftables.
#
#   hosts.sh up TAG N             hosts 1..N, host K at 10.77.0.K/24 (namespace <TAG>-hK)
#   hosts.sh down TAG             removes every namespace of TAG (and so its links)
#   hosts.sh exec TAG K CMD...    runs CMD on host K
#   hosts.sh addr K               prints host K's address
#   hosts.sh link TAG K up|down   takes host K's link down (a partition) or back up
#   hosts.sh loss TAG K PERCENT   drops PERCENT % of the packets host K receives (nftables numgen);
#                                 on every host, each path loses PERCENT % each way
#   hosts.sh rate TAG K RATE      limits host K's sending rate (tc tbf, e.g. 100mbit, 1gbit)
#   hosts.sh clear TAG K          removes host K's loss and rate limits
#   hosts.sh stats TAG K          prints "rx_bytes tx_bytes" of host K's link
set -euo pipefail

subnet=10.77.0
die() { echo "hosts.sh: $*" >&2; exit 2; }
host_ns() { echo "$1-h$2"; }
switch_ns() { echo "$1-sw"; }
in_host() { local tag="$1" k="$2"; shift 2; ip netns exec "$(host_ns "$tag" "$k")" "$@"; }
check_tag() { [[ "$1" =~ ^[a-z0-9]{1,8}$ ]] || die "TAG must be 1-8 lowercase letters or digits, not '$1'"; }
check_host() { [[ "$1" =~ ^[0-9]+$ ]] && [ "$1" -ge 1 ] && [ "$1" -le 250 ] || die "host number must be 1..250, not '$1'"; }

up() {
  local tag="$1" n="$2"
  check_tag "$tag"; check_host "$n"
  ip netns list | grep -q "^$(switch_ns "$tag")\b" && die "network $tag is already up (hosts.sh down $tag)"
  local sw; sw="$(switch_ns "$tag")"
  ip netns add "$sw"
  ip -n "$sw" link set lo up
  ip -n "$sw" link add br0 type bridge
  ip -n "$sw" link set br0 up
  for k in $(seq 1 "$n"); do
    local ns; ns="$(host_ns "$tag" "$k")"
    ip netns add "$ns"
    ip -n "$ns" link set lo up
    # Both ends are made in the host's namespace, then one end moves into the switch.
    ip -n "$ns" link add eth0 type veth peer name "p$k"
    ip -n "$ns" link set "p$k" netns "$sw"
    ip -n "$sw" link set "p$k" master br0
    ip -n "$sw" link set "p$k" up
    ip -n "$ns" addr add "$subnet.$k/24" dev eth0
    ip -n "$ns" link set eth0 up
    # Fast DDS sends multicast discovery too: give it a route on this link.
    ip -n "$ns" route add 224.0.0.0/4 dev eth0
  done
  # Wait until every host reaches host 1 (the bridge forwards once its ports are up).
  for k in $(seq 2 "$n"); do
    for _ in $(seq 50); do in_host "$tag" "$k" ping -c1 -W1 "$subnet.1" > /dev/null 2>&1 && break; sleep 0.1; done
  done
}

down() {
  local tag="$1"
  check_tag "$tag"
  for ns in $(ip netns list | awk '{print $1}' | grep -E "^$tag-(sw|h[0-9]+)$" || true); do
    ip netns pids "$ns" 2>/dev/null | xargs -r kill -KILL 2>/dev/null || true
    ip netns del "$ns"
  done
}

loss() {
  local tag="$1" k="$2" percent="$3"
  [[ "$percent" =~ ^[0-9]+$ ]] && [ "$percent" -le 100 ] || die "PERCENT must be 0..100, not '$percent'"
  in_host "$tag" "$k" nft delete table inet uwfault 2>/dev/null || true
  in_host "$tag" "$k" nft -f - <<EOF
table inet uwfault {
  chain in { type filter hook input priority 0; iifname "eth0" numgen random mod 100 < $percent drop; }
}
EOF
}

rate() {
  local tag="$1" k="$2" r="$3"
  [[ "$r" =~ ^[0-9]+(k|m|g)bit$ ]] || die "RATE must look like 100mbit or 1gbit, not '$r'"
  # A bucket of 1 ms at the rate (at least 64 KB, for 64 KB UDP fragments' bursts), 50 ms of queue.
  in_host "$tag" "$k" tc qdisc replace dev eth0 root tbf rate "$r" burst 256kb latency 50ms
}

clear_faults() {
  local tag="$1" k="$2"
  in_host "$tag" "$k" nft delete table inet uwfault 2>/dev/null || true
  in_host "$tag" "$k" tc qdisc del dev eth0 root 2>/dev/null || true
}

cmd="${1:-}"
shift || true
case "$cmd" in
  up) [ $# -eq 2 ] || die "usage: hosts.sh up TAG N"; up "$1" "$2" ;;
  down) [ $# -eq 1 ] || die "usage: hosts.sh down TAG"; down "$1" ;;
  exec) [ $# -ge 3 ] || die "usage: hosts.sh exec TAG K CMD..."; check_host "$2"; in_host "$@" ;;
  addr) [ $# -eq 1 ] || die "usage: hosts.sh addr K"; check_host "$1"; echo "$subnet.$1" ;;
  link)
    [ $# -eq 3 ] && [[ "$3" =~ ^(up|down)$ ]] || die "usage: hosts.sh link TAG K up|down"
    ip -n "$(switch_ns "$1")" link set "p$2" "$3" ;;
  loss) [ $# -eq 3 ] || die "usage: hosts.sh loss TAG K PERCENT"; loss "$@" ;;
  rate) [ $# -eq 3 ] || die "usage: hosts.sh rate TAG K RATE"; rate "$@" ;;
  clear) [ $# -eq 2 ] || die "usage: hosts.sh clear TAG K"; clear_faults "$@" ;;
  stats)
    [ $# -eq 2 ] || die "usage: hosts.sh stats TAG K"
    echo "$(in_host "$1" "$2" cat /sys/class/net/eth0/statistics/rx_bytes) $(in_host "$1" "$2" cat /sys/class/net/eth0/statistics/tx_bytes)" ;;
  *) die "usage: hosts.sh up|down|exec|addr|link|loss|rate|clear|stats ..." ;;
esac
