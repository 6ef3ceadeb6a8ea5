#!/usr/bin/env bash
# Installs a built posa into a temporary prefix and moves the prefix (an
# installation depends neither on where it was put nor on the build and
# source trees), then uses it as a user would: the installed posa finds
# its models and trains; examples/custom_env builds against the installed
# CMake package, trains from its own main() and as a plugin of the
# installed posa, passes check-env and evaluates; cpack makes a .deb.
#   scripts/test-install.sh BUILD_DIR
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="$(cd "${1:?usage: test-install.sh BUILD_DIR}" && pwd)"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
step() { echo "== test-install: $*"; }

step "install and move the prefix"
cmake --install "$build" --prefix "$work/staged" > "$work/install.log"
mv "$work/staged" "$work/posa"
prefix="$work/posa"
posa="$prefix/bin/posa"
unset POSA_MODEL_DIR

step "the installed posa finds its own models"
"$posa" envs --env Hopper-v4 --json > "$work/hopper.json"
grep -q "\"model_xml\": \"$prefix/share/posa/models/hopper.xml\"" "$work/hopper.json" ||
  { cat "$work/hopper.json"; echo "test-install: models not found beside the executable"; exit 1; }
"$posa" train --env Hopper-v4 --steps 4096 --quiet --out "$work/hopper"
if grep -q -F "$root" "$posa"; then
  echo "test-install: the installed posa refers to the source tree $root"
  exit 1
fi

step "examples/custom_env against the installed package"
cmake -S "$root/examples/custom_env" -B "$work/example" -DCMAKE_PREFIX_PATH="$prefix" \
  > "$work/example-configure.log" || { cat "$work/example-configure.log"; exit 1; }
cmake --build "$work/example" -j "$(nproc)" > "$work/example-build.log" ||
  { cat "$work/example-build.log"; exit 1; }
"$work/example/train_reacher" 3

step "a program of one's own makes posa's MuJoCo tasks from the moved prefix"
mkdir -p "$work/consumer"
cat > "$work/consumer/CMakeLists.txt" <<'CMAKE'
cmake_minimum_required(VERSION 3.25)
project(posa_consumer LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 20)
find_package(posa CONFIG REQUIRED)
add_executable(make_hopper main.cpp)
target_link_libraries(make_hopper PRIVATE posa::posa)
CMAKE
cat > "$work/consumer/main.cpp" <<'CPP'
#include <cstdio>
#include <vector>
#include "posa/env/mujoco/mujoco_env.hpp"
#include "posa/env/registry.hpp"
int main() {
  auto env = posa::env::make_env("Hopper-v4");
  std::vector<double> obs(static_cast<size_t>(env->obs_dim()));
  env->reset(1, obs);
  std::printf("%s\n", posa::env::model_dir().c_str());
}
CPP
cmake -S "$work/consumer" -B "$work/consumer/build" -DCMAKE_PREFIX_PATH="$prefix" \
  > "$work/consumer-configure.log" || { cat "$work/consumer-configure.log"; exit 1; }
cmake --build "$work/consumer/build" > "$work/consumer-build.log" ||
  { cat "$work/consumer-build.log"; exit 1; }
[ "$("$work/consumer/build/make_hopper")" == "$prefix/share/posa/models" ] ||
  { echo "test-install: a program linking the installed posa does not find its models"; exit 1; }

plugin="$work/example/libreacher_plugin.so"
step "the example's plugin in the installed posa"
"$posa" check-env TwoLinkReacher-v0 --env-plugin "$plugin"
"$posa" train --env TwoLinkReacher-v0 --env-plugin "$plugin" --estimator asdg --steps 6144 --quiet \
  --out "$work/reacher"
"$posa" eval --run "$work/reacher" --episodes 2

step "cpack -G DEB"
(cd "$work" && cpack -G DEB --config "$build/CPackConfig.cmake" > "$work/cpack.log") ||
  { cat "$work/cpack.log"; exit 1; }
deb="$(ls "$work"/posa_*.deb)"
dpkg-deb -f "$deb" Depends > "$work/deb-depends.txt"
dpkg-deb -c "$deb" > "$work/deb-contents.txt"
for expected in "libmujoco-dev" "libeigen3-dev"; do
  grep -q "$expected" "$work/deb-depends.txt" || { echo "test-install: the .deb does not depend on $expected"; exit 1; }
done
for expected in "./usr/bin/posa$" "./usr/share/posa/models/hopper.xml$" "./usr/lib/.*cmake/posa/posaConfig.cmake$" \
                "./usr/include/posa/env/plugin.hpp$"; do
  grep -q "$expected" "$work/deb-contents.txt" || { echo "test-install: the .deb lacks $expected"; exit 1; }
done
echo "test-install: passed ($(basename "$deb"))"
