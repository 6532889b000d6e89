// Snap kernels (Google Benchmark): one frame of the synthetic human, every segment snapped from
// the true control points, at 960x540, 1920x1080 and 3840x2160; the engines and features.
#include <map>

#include <benchmark/benchmark.h>

#include <opencv2/ccap/snap.hpp>
#include <opencv2/ccap/synth.hpp>
#include <opencv2/core/utility.hpp>

using namespace cv::ccap;

namespace {
struct Frame {
    cv::Mat grey;
    Positions xy;
    Rig rig;
};
const Frame& frameAt(int height) {
    static std::map<int, Frame> cache;
    auto it = cache.find(height);
    if (it != cache.end()) return it->second;
    SynthParams p = synthPreset("sample");
    p.height = height;
    p.width = height * 16 / 9;
    const SynthScene scene(p);
    GroundTruthFrame truth;
    Frame f;
    f.grey = snapGrey(scene.render(p.firstFrame + 5, &truth));
    f.xy = truth.points;
    f.rig = scene.rig();
    return cache.emplace(height, std::move(f)).first->second;
}

void snapFrameBench(benchmark::State& state, SnapParams params) {
    cv::setNumThreads(1);
    const Frame& f = frameAt(static_cast<int>(state.range(0)));
    const auto snapper = Snapper::create(params);
    for (auto _ : state) benchmark::DoNotOptimize(snapFrame(*snapper, f.grey, f.rig, f.xy));
    state.counters["segments"] = static_cast<double>(f.rig.segments().size());
}

void BM_SnapFrame_Default(benchmark::State& s) { snapFrameBench(s, {}); }
void BM_SnapFrame_Edge(benchmark::State& s) {
    SnapParams p;
    p.feature = SnapFeature::Edge;
    snapFrameBench(s, p);
}
void BM_SnapFrame_OpenCV(benchmark::State& s) {
    SnapParams p;
    p.engine = SnapEngine::OpenCV;
    snapFrameBench(s, p);
}
void BM_Mattes(benchmark::State& state) {
    const Frame& f = frameAt(static_cast<int>(state.range(0)));
    const SnappedFrame sf = snapFrame(*Snapper::create(), f.grey, f.rig, f.xy);
    for (auto _ : state) benchmark::DoNotOptimize(renderMattes(sf, f.rig, f.grey.size(), 4, CV_16F));
}
}  // namespace

BENCHMARK(BM_SnapFrame_Default)->Arg(540)->Arg(1080)->Arg(2160)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_SnapFrame_Edge)->Arg(1080)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_SnapFrame_OpenCV)->Arg(1080)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Mattes)->Arg(1080)->Unit(benchmark::kMillisecond);
