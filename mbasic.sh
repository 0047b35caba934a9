#!/usr/bin/env bash
# mbasic.sh: the one entry point. Installs what the project needs (Debian 12), builds, runs.
#   ./mbasic.sh demo    the end-to-end demo (writes out/demo/)
#   ./mbasic.sh test    the whole test suite: Release build, the ASan+UBSan build, and each
#                       libFuzzer target for a bounded time when clang is there
#   ./mbasic.sh build   install and build only
# Environment: MBASIC_JOBS (parallel jobs, default: nproc), MBASIC_SKIP_SANITIZE=1 (test:
# skip the sanitizer pass), MBASIC_SKIP_INSTALL=1 (never call apt-get), MBASIC_FUZZ_SECONDS
# (per fuzz target, default 20; 0 skips fuzzing).
set -euo pipefail

root=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
cd "$root"
jobs=${MBASIC_JOBS:-$(nproc)}

log() { printf '[mbasic] %s\n' "$*" >&2; }

as_root() {
  if [ "$(id -u)" -eq 0 ]; then "$@"; else sudo "$@"; fi
}

# Installs the packages of debian-packages.txt that are missing; a warm machine calls no apt.
install_packages() {
  [ "${MBASIC_SKIP_INSTALL:-0}" = 1 ] && return 0
  local wanted missing=()
  wanted=$(sed -e 's/#.*//' debian-packages.txt | tr -s ' \t' '\n' | grep -v '^$')
  for p in $wanted; do
    if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q 'install ok installed'; then
      missing+=("$p")
    fi
  done
  [ ${#missing[@]} -eq 0 ] && return 0
  log "installing ${#missing[@]} Debian packages: ${missing[*]}"
  export DEBIAN_FRONTEND=noninteractive
  # tshark asks whether non-root users may capture; answer no, without a prompt.
  echo "wireshark-common wireshark-common/install-setuid boolean false" | as_root debconf-set-selections
  as_root apt-get update -q
  as_root apt-get install -y -q --no-install-recommends "${missing[@]}"
}

# configure_and_build DIR [cmake args...]
configure_and_build() {
  local dir=$1; shift
  cmake -S . -B "$dir" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo "$@" >/dev/null
  cmake --build "$dir" -j "$jobs"
}

run_tests() {
  configure_and_build build
  log "tests: Release build"
  (cd build && ctest --output-on-failure -j "$jobs" --timeout 900)
  if [ "${MBASIC_SKIP_SANITIZE:-0}" != 1 ]; then
    log "tests: ASan + UBSan build (build-asan/)"
    configure_and_build build-asan -DMBASIC_SANITIZE=ON
    (cd build-asan && ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 \
       UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
       ctest --output-on-failure -j "$jobs" --timeout 900 -LE bench)
  fi
  run_fuzzers
}

# Each libFuzzer target (clang, ASan+UBSan, halting on the first error) for a bounded time,
# starting from the committed corpus (copied: new inputs stay out of the tree).
run_fuzzers() {
  local seconds=${MBASIC_FUZZ_SECONDS:-20}
  [ "$seconds" = 0 ] && return 0
  if ! command -v clang++ >/dev/null; then
    log "fuzz: clang++ not found, fuzzers only replay their corpus (in ctest)"
    return 0
  fi
  CC=clang CXX=clang++ cmake -S . -B build-fuzz -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
    -DMBASIC_FUZZ=ON -DMBASIC_SANITIZE=ON >/dev/null
  local targets
  targets=$(ls tests/fuzz/corpus)
  # shellcheck disable=SC2086
  cmake --build build-fuzz -j "$jobs" --target $targets
  for t in $targets; do
    local work
    work=$(mktemp -d)
    cp tests/fuzz/corpus/"$t"/* "$work"/
    log "fuzz: $t for ${seconds}s"
    local rc=0
    (cd "$work" && "$root"/build-fuzz/bin/"$t" -max_total_time="$seconds" -print_final_stats=1 \
       "$work" >"$work.log" 2>&1) || rc=$?
    grep -E '^(Done|stat::number_of_executed_units)' "$work.log" || true
    if [ "$rc" != 0 ]; then
      tail -n 60 "$work.log"
      log "fuzz: $t failed (exit $rc); the input that failed is in $work"
      return 1
    fi
    rm -rf "$work" "$work.log"
  done
}

run_demo() {
  configure_and_build build
  mkdir -p out/demo
  log "demo: the end-to-end demo (the two daemons over loopback, side-by-side video) is not built yet;"
  log "demo: running what exists: the codec, the synthesizer, the synthetic camera and the analyzer"
  build/bin/mbasic-encoder --version
  build/bin/mbasic-decoder --version
  build/bin/mbasic-bench protocol --json > out/demo/protocol.json
  log "demo: wrote out/demo/protocol.json"
  # A one-line summary without extra tools: the default row's figures.
  sed -n '/"default"/,/}/p' out/demo/protocol.json | grep -E '"(payload_kbps|wire_kbps|max_err_px)"' \
    | tr -d ' ,' | sed 's/^/[mbasic] demo: 0.25 px, 1 s key interval: /' >&2
  grep -E '"codec_us_per_frame"' out/demo/protocol.json | tr -d ' ,' | sed 's/^/[mbasic] demo: /' >&2
  # The synthesizer alone: the paper's expressions, rendered headless.
  for e in neutral smile laugh fear sad anger disgust surprise; do
    build/bin/mbasic-decoder --render-expression "$e" --pose yaw=15,pitch=-3 --out "out/demo/$e.png"
  done
  build/bin/mbasic-decoder --render-expression smile --mode wireframe --muscles --points --out out/demo/smile_wireframe.png
  build/bin/mbasic-decoder --render-expression smile --mode flat --out out/demo/smile_flat.png
  build/bin/mbasic-decoder --render-expression laugh --pose yaw=25 --video out/demo/laugh.avi --frames 60
  # The encoder's synthetic camera: frames as a person would be seen, with their truth.
  build/bin/mbasic-encoder --source synthetic:talk --cluttered --noise 3 --frames 8 --dump out/demo/camera
  # The analyzer on that camera: one JSON line of 22 points a frame, and the frames drawn.
  build/bin/mbasic-encoder --source synthetic:talk --cluttered --noise 3 --frames 30 --analyze --json \
    --draw out/demo/analyzed > out/demo/analyzed.jsonl
  log "demo: wrote out/demo/analyzed.jsonl and out/demo/analyzed/ (points found by the analyzer)"
}

cmd=${1:-}
case "$cmd" in
  demo) install_packages; run_demo ;;
  test) install_packages; run_tests ;;
  build) install_packages; configure_and_build build ;;
  *) echo "usage: $0 demo|test|build" >&2; exit 2 ;;
esac
