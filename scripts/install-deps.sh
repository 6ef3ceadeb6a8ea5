#!/usr/bin/env bash
# Installs, with apt-get, the Debian 12 packages posa's build needs that are
# missing, and does nothing when all are present. Idempotent; run as root
# (or with sudo available).
set -euo pipefail

packages=(
  build-essential cmake
  clang-format       # the formatting check of CI (scripts/check-format.sh)
  libeigen3-dev      # linear algebra
  libmujoco-dev      # physics (MuJoCo 2.2.2)
  libcli11-dev       # command line
  nlohmann-json3-dev # run metadata and results
  libgtest-dev       # tests
  libbenchmark-dev   # microbenchmarks
  gnuplot-nox        # learning-curve plots (PNG terminal)
  ffmpeg libegl1 libegl-mesa0 libgl1 libopengl0 libgl1-mesa-dri libosmesa6 # videos: encoder, headless GL
  libopenmpi-dev openmpi-bin # distributed training (mpirun)
  python3-dev pybind11-dev python3-pybind11 python3-numpy # the Python package
  python3-pytest python3-setuptools python3-wheel python3-pip python3-venv # its tests and pip install
  python3-torch      # the PyTorch example (examples/python/torch_vpg.py)
)

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#packages[@]} packages present"
  exit 0
fi

echo "install-deps: installing ${missing[*]}"
sudo_cmd=()
if [ "$(id -u)" -ne 0 ]; then sudo_cmd=(sudo); fi
export DEBIAN_FRONTEND=noninteractive
"${sudo_cmd[@]}" apt-get update -qq
"${sudo_cmd[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}"
