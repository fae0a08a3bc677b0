#!/usr/bin/env bash
# Blind cell search against srsRAN 4G's `cell_search` example on the same captures (issue 3).
#
# Usage: bench/compare_srsran.sh CELL_SEARCH [TRIALS] [SNRS...]
#   CELL_SEARCH  path to srsRAN 4G's lib/examples/cell_search, built by you in a temporary folder
#                (cmake -DENABLE_UHD=ON for its RF plugin list, which holds the "file" device;
#                nothing of srsRAN is part of this repository)
#   TRIALS       captures per SNR point (default 40); SNRS: per-RE SNRs in dB (default 5 0 -2 -4 -6 -8)
#
# Each capture: `cellnav synth`, one cell, 6 PRB at 1.92 Msps (cell_search's own rate, so its file device
# needs no resampling), 2 ports, a PCI, SFN and start from the trial's seed, carrier offset within
# +-5 kHz (inside cell_search's range), 1 s long because cell_search scans N_ID_2 = 0, 1, 2 one after
# another over 10 frames each and then reads frames until its MIB decodes. cellnav acquires from the
# first 40 ms (`--max-ms 40`) of the same file. Found = the true PCI with a CRC-passing MIB; wrong = any
# other PCI reported. Needs python3. Set CELLNAV to a cellnav binary (default target/release/cellnav).
set -euo pipefail
cs=${1:?usage: bench/compare_srsran.sh CELL_SEARCH [TRIALS] [SNRS...]}
trials=${2:-40}
shift $(( $# >= 2 ? 2 : 1 ))
snrs=${*:-5 0 -2 -4 -6 -8}
cellnav=${CELLNAV:-target/release/cellnav}
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
for snr in $snrs; do
  for i in $(seq 1 "$trials"); do
    seed=$(( i * 7919 + ${snr#-} * 104729 ))
    pci=$(( (seed * 31) % 504 )); cfo=$(( (seed * 17) % 10001 - 5000 ))
    sfn=$(( seed % 1024 )); off=$(( (seed * 13) % 19200 ))
    "$cellnav" synth --out "$dir/c" --cell "pci=$pci,n_rb=6,ports=2,cfo=$cfo,sfn=$sfn" --snr-db "$snr" \
      --duration-ms 1000 --rate 1.92e6 --datatype cf32 --seed "$seed" --start-offset "$off" --log error >/dev/null
    srs=$(timeout 60 "$cs" -b 1 -s 300 -e 301 -d file -a "rx_file=$dir/c.sigmf-data,base_srate=1920000" 2>/dev/null \
      | sed -n 's/^Found CELL ID \([0-9]*\)\..*/\1/p' | tr '\n' ' ' || true)
    ours=$("$cellnav" acquire "$dir/c.sigmf-data" --json --max-ms 40 --log error \
      | python3 -c 'import json,sys; print(" ".join(str(c["pci"]) + ("m" if (c.get("mib") or {}).get("crc_ok") else "") for c in json.load(sys.stdin)["cells"]))')
    echo "$snr $pci | $srs | $ours"
  done
done | python3 -c '
import sys, collections
r = collections.defaultdict(lambda: [0, 0, 0, 0, 0, 0])
for line in sys.stdin:
    head, srs, ours = line.split("|")
    snr, pci = head.split()
    s = r[float(snr)]; s[0] += 1
    ids = srs.split(); s[1] += pci in ids; s[2] += sum(x != pci for x in ids)
    cells = ours.split(); s[3] += (pci in cells or pci + "m" in cells); s[4] += (pci + "m") in cells
    s[5] += sum(c.rstrip("m") != pci for c in cells)
print("| per-RE SNR [dB] | srsRAN cell_search (1 s): found with MIB / wrong | cellnav (40 ms): found / with MIB / wrong |")
print("|---|---|---|")
for snr in sorted(r, reverse=True):
    n, sf, sw, of, om, ow = r[snr]
    print(f"| {snr:g} | {sf}/{n} / {sw} | {of}/{n} / {om}/{n} / {ow} |")
'
