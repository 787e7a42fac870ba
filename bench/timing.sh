#!/bin/bash
# Whole-process timing of `shapecorr match` against pyFM's quickstart pipeline (peer_fmap.py),
# one pair after another. Run on an idle machine. Needs the peers' venv
# (bench/setup-peers.sh; or set SHAPECORR_PEERS_VENV).
set -e
cd "$(dirname "$0")/.."
cargo build --release -q
DATA=${1:-../shared/data}
[ -d "$DATA/TOSCA_Isometric_5k" ] || { echo "data absent: $DATA/TOSCA_Isometric_5k" >&2; exit 2; }
VENV=${SHAPECORR_PEERS_VENV:-$(bash bench/setup-peers.sh)}
D=$DATA/TOSCA_Isometric_5k/vtx_5k
F=$DATA/FAUST_5k/vtx_5k
OUT=$(mktemp -d)
for p in "$D cat0 cat1" "$D david0 david10" "$D horse0 horse6" "$F tr_reg_080 tr_reg_081" "$F tr_reg_085 tr_reg_096"; do
  set -- $p
  s=$(date +%s.%N)
  ./target/release/shapecorr match "$1/$2.off" "$1/$3.off" --out "$OUT/$2-$3" --quiet
  e=$(date +%s.%N)
  py=$("$VENV/bin/python" bench/peer_fmap.py "$1/$2.off" "$1/$3.off" "$OUT/$2-$3-pyfm.txt" 2>/dev/null | tail -1)
  echo "$2 -> $3: shapecorr $(echo "$e - $s" | bc) s, pyFM $py"
done
rm -rf "$OUT"
