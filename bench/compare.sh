#!/bin/sh
# stf against the libigl + SciPy peer (bench/peer_extract.py) on one sequence, side by
# side in one run, with wall times and peak resident sets:
#   bench/compare.sh SEQ_DIR [STF_BINARY]
set -eu
seq="$1"
stf="${2:-target/release/stf}"
here="$(dirname "$0")"
for who in stf peer; do
  log=$(mktemp)
  if [ "$who" = stf ]; then
    /usr/bin/time -f "%e s wall, %M kB peak RSS" "$stf" --backend cpu extract "$seq" >/dev/null 2>"$log"
  else
    /usr/bin/time -f "%e s wall, %M kB peak RSS" python3 "$here/peer_extract.py" "$seq" 2>"$log"
  fi
  printf '%-5s %s\n' "$who" "$(tail -n 1 "$log")"
  rm -f "$log"
done
