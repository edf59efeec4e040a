#!/bin/sh
# stf against the libigl + SciPy peer (bench/peer_extract.py) on one sequence, side by
# side in one run, with wall and CPU (user + system) times and peak resident sets:
#   bench/compare.sh SEQ_DIR [STF_BINARY] [ROUNDS]
# Each round runs stf ROUNDS_STF times (default 3) and the peer once, in turn, so that a
# shared machine's slow spells fall on both; the last lines give each one's median wall
# time over all its runs and their ratio. ROUNDS defaults to 1. Before each timed run the
# sequence's files are read once, untimed, so that neither program pays for reading them
# from the disk where the page cache has given them up (a VM's balloon takes it back
# within minutes).
set -eu
seq="$1"
stf="${2:-target/release/stf}"
rounds="${3:-1}"
per_round="${ROUNDS_STF:-3}"
here="$(dirname "$0")"
times=$(mktemp)
trap 'rm -f "$times"' EXIT
run() {
  who="$1"
  shift
  cat "$seq"/* >/dev/null 2>&1 || true
  log=$(mktemp)
  /usr/bin/time -f "%e %U %S %M" "$@" >/dev/null 2>"$log"
  set -- $(tail -n 1 "$log")
  rm -f "$log"
  echo "$who $1" >>"$times"
  printf '%-5s %6s s wall, %6s s CPU, %7s kB peak RSS\n' "$who" "$1" \
    "$(echo "$2 $3" | awk '{printf "%.2f", $1 + $2}')" "$4"
}
r=0
while [ "$r" -lt "$rounds" ]; do
  k=0
  while [ "$k" -lt "$per_round" ]; do
    run stf "$stf" --backend cpu extract "$seq"
    k=$((k + 1))
  done
  run peer python3 "$here/peer_extract.py" "$seq"
  r=$((r + 1))
done
median() {
  grep "^$1 " "$times" | cut -d' ' -f2 | sort -g |
    awk '{v[NR] = $1} END {if (NR % 2) print v[(NR + 1) / 2]; else printf "%.3f\n", (v[NR / 2] + v[NR / 2 + 1]) / 2}'
}
s=$(median stf)
p=$(median peer)
echo "median wall: stf $s s, peer $p s, ratio $(echo "$p $s" | awk '{printf "%.1f", $1 / $2}')x"
