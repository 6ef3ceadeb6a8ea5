#!/usr/bin/env bash
# Fails, listing the files, when a C++ file of the repository is not
# formatted as .clang-format says (fix with: clang-format -i FILE).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
bad=()
while IFS= read -r f; do
  if ! clang-format --dry-run --Werror "$f" > /dev/null 2>&1; then bad+=("$f"); fi
done < <(git ls-files '*.cpp' '*.hpp' '*.h' '*.cpp.in' '*.hpp.in')
if [ ${#bad[@]} -gt 0 ]; then
  echo "check-format: ${#bad[@]} file(s) not formatted by .clang-format:"
  printf '  %s\n' "${bad[@]}"
  exit 1
fi
echo "check-format: every C++ file is formatted"
