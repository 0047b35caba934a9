// Google Benchmark micro timings of the protocol codec (label bench in ctest):
//   build/bin/codec_microbench [--benchmark_filter=...]
#include <benchmark/benchmark.h>

#include "face_tracks.hpp"
#include "mbasic/protocol/frame_codec.hpp"
#include "mbasic/protocol/secure.hpp"

namespace {

using namespace mbasic;

const std::vector<testing::TrackFrame>& track() {
  static const auto t = [] {
    testing::TrackSettings s;
    s.seconds = 10.0;
    return testing::make_face_tracks(s);
  }();
  return t;
}

void BM_EncodeDecodeFrame(benchmark::State& state) {
  const auto& t = track();
  auto enc = protocol::FrameEncoder::create({}).value();
  protocol::FrameDecoder dec;
  std::size_t i = 0;
  for (auto _ : state) {
    const auto& f = t[i++ % t.size()];
    auto e = enc.encode(protocol::Frame{f.points, f.timestamp_90k});
    auto d = dec.decode(e->bytes);
    benchmark::DoNotOptimize(d);
  }
}
BENCHMARK(BM_EncodeDecodeFrame);

void BM_EncodeFrame(benchmark::State& state) {
  const auto& t = track();
  auto enc = protocol::FrameEncoder::create({}).value();
  std::size_t i = 0;
  for (auto _ : state) {
    const auto& f = t[i++ % t.size()];
    auto e = enc.encode(protocol::Frame{f.points, f.timestamp_90k});
    benchmark::DoNotOptimize(e);
  }
}
BENCHMARK(BM_EncodeFrame);

void BM_DecodeFrame(benchmark::State& state) {
  // The stream encoded once; decoding restarts at the first key frame when it wraps.
  const auto& t = track();
  auto enc = protocol::FrameEncoder::create({}).value();
  std::vector<std::vector<std::uint8_t>> packets;
  for (const auto& f : t) packets.push_back(enc.encode(protocol::Frame{f.points, f.timestamp_90k})->bytes);
  protocol::FrameDecoder dec;
  std::size_t i = 0;
  for (auto _ : state) {
    auto d = dec.decode(packets[i++ % packets.size()]);
    benchmark::DoNotOptimize(d);
  }
}
BENCHMARK(BM_DecodeFrame);

void BM_SealOpen(benchmark::State& state) {
  protocol::Key key{};
  protocol::PacketSealer sealer(key, 1, 0);
  protocol::PacketOpener opener(key, 1);
  const std::vector<std::uint8_t> payload(22, 0x5A);
  for (auto _ : state) {
    auto d = sealer.seal(payload, 0, false);
    auto p = opener.open(*d);
    benchmark::DoNotOptimize(p);
  }
}
BENCHMARK(BM_SealOpen);

}  // namespace

BENCHMARK_MAIN();
