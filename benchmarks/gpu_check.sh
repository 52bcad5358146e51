#!/usr/bin/env bash
# A short check for a machine with a CUDA GPU (about 5 minutes): updates/s of all eight variants in fp32 and bf16,
# and the wall time of a 10k-update CFP warm-up at paper sizes. Needs a CUDA build of torch.
# Usage: bash benchmarks/gpu_check.sh [OUT_DIR]   (JSON files are written to OUT_DIR, default benchmarks/measurements/gpu)
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
OUT="${1:-benchmarks/measurements/gpu}"
mkdir -p "$OUT"
python -c "import torch; assert torch.cuda.is_available(), 'no CUDA device'; print(torch.cuda.get_device_name(0))"
python -m pytest -q -p no:cacheprovider tests/test_precision.py tests/test_buffers.py -k "device or bf16" \
  || echo "note: some checks failed on this device (see above)"
python benchmarks/updates_per_second.py --device cuda --threads 1 --modes fp32 bf16 --windows 3 --window-seconds 3 \
  --out "$OUT/updates_per_second.json"
python benchmarks/warmup_time.py --device cuda --steps 10000 --out "$OUT/warmup_10k_fp32.json"
python benchmarks/warmup_time.py --device cuda --steps 10000 --precision bf16 --out "$OUT/warmup_10k_bf16.json"
