#!/usr/bin/env bash
# Install torch, at the version pinned in constraints.txt, into the active Python environment; the CPU build unless
# told otherwise. The public index (PyPI) serves the CUDA build on Linux, with a dozen nvidia-* packages (GBs), so
# the CPU build is asked for by name: torch==X+cpu on Linux x86_64 and Windows, where PyTorch labels it so; on macOS
# and Linux aarch64 every wheel of PyTorch's CPU index is a CPU build.
#
# SB3_CFP_TORCH_INDEX chooses where torch comes from:
#   auto        (default) cpu when PyTorch's CPU index answers within 5 seconds, else pip-config
#   cpu         PyTorch's CPU wheel index, https://download.pytorch.org/whl/cpu
#   pip-config  only what pip is configured with (`pip config list`: index-url, extra-index-url, find-links), e.g.
#               a local CPU wheel on a machine that reaches no index
#   <url>       that index, taking its build as it comes, e.g. a CUDA index of https://pytorch.org/get-started/locally
#   skip        keep the torch that is installed (a CUDA build installed by hand, say)
# Usage: bash scripts/install_torch.sh   (inside the virtual environment; scripts/setup.sh calls it)
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
CPU_INDEX="https://download.pytorch.org/whl/cpu"
choice="${SB3_CFP_TORCH_INDEX:-auto}"
version="$(sed -n 's/^torch==\([^ ;#]*\).*/\1/p' "$ROOT/constraints.txt")"
if [ -z "$version" ]; then
  echo "install_torch.sh: constraints.txt pins no torch version (expected a line torch==X)" >&2
  exit 1
fi

cpu_spec() {
  case "$(python -c 'import platform, sys; print(sys.platform, platform.machine().lower())')" in
    "linux x86_64" | "linux amd64" | win32*) echo "torch==$version+cpu" ;;
    *) echo "torch==$version" ;;
  esac
}

if [ "$choice" = "auto" ]; then
  if python -c "import urllib.request; urllib.request.urlopen('$CPU_INDEX/torch/', timeout=5)" 2>/dev/null; then
    choice="cpu"
  else
    choice="pip-config"
  fi
fi
case "$choice" in
  skip)
    python -c "import torch; print('install_torch.sh: keeping torch', torch.__version__)"
    exit 0
    ;;
  cpu) spec="$(cpu_spec)" args=(--index-url "$CPU_INDEX") ;;
  pip-config) spec="$(cpu_spec)" args=() ;;
  http://* | https://* | file://*) spec="torch==$version" args=(--index-url "$choice") ;;
  *)
    echo "install_torch.sh: SB3_CFP_TORCH_INDEX=$choice is none of auto, cpu, pip-config, skip or an index URL" >&2
    exit 1
    ;;
esac
echo "install_torch.sh: $spec from ${args[1]:-the pip configuration} (SB3_CFP_TORCH_INDEX=$choice)"
if ! python -m pip install --quiet ${args[@]+"${args[@]}"} "$spec"; then
  echo "install_torch.sh: pip found no $spec there; SB3_CFP_TORCH_INDEX=cpu takes PyTorch's CPU index," \
    "SB3_CFP_TORCH_INDEX=<url> another one" >&2
  exit 1
fi
