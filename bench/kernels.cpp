// ccap-bench-kernels: Google Benchmark microbenchmarks of the hot kernels on a 960x540 synthetic
// shot (the "easy" preset): distance field, mean-shift prefilter, centre search, one solve
// iteration, one snapped segment. ccap-bench runs this and puts the numbers in docs/benchmarks.md.
#include <algorithm>
#include <memory>

#include <benchmark/benchmark.h>
#include <opencv2/core/utility.hpp>

#include <opencv2/ccap/edges.hpp>
#include <opencv2/ccap/pretrack.hpp>
#include <opencv2/ccap/shot.hpp>
#include <opencv2/ccap/snap.hpp>
#include <opencv2/ccap/solver.hpp>
#include <opencv2/ccap/synth.hpp>

using namespace cv::ccap;

namespace {

//! One shot in memory, built once: plates, edges, fields, the shot and the true centres.
struct Fixture {
    SynthShot synth;
    Shot shot;
    std::vector<cv::Mat> edges, fields;
    Centres centres;
    cv::Mat grey;  // snapGrey of the middle frame

    Fixture() {
        SynthParams p = synthPreset("easy");
        p.seed = 7;
        synth = generateShot(p);
        shot = makeShot(synth.labels(), "memory", synth.plates.front().size());
        EdgeParams ep;
        ep.prefilter = Prefilter::None;
        for (const cv::Mat& plate : synth.plates) {
            edges.push_back(detectEdges(plate, ep));
            fields.push_back(l1DistanceField(edges.back()));
        }
        for (const Part& part : shot.rig.parts()) centres.partNames.push_back(part.name);
        for (int f = shot.firstFrame + 1; f < shot.lastFrame; ++f) {
            std::vector<PartCentre> v;
            for (const cv::Point2d& c : synth.truth.at(f).centres) {
                PartCentre pc;
                pc.xy = pc.pretracked = c;
                v.push_back(pc);
            }
            centres.frames[f] = v;
        }
        grey = snapGrey(plate(middle()));
    }
    int middle() const { return (shot.firstFrame + shot.lastFrame) / 2; }
    const cv::Mat& plate(int f) const { return synth.plates[size_t(f - shot.firstFrame)]; }
    const cv::Mat& field(int f) const { return fields[size_t(f - shot.firstFrame)]; }
};

const Fixture& fixture() {
    static const Fixture fx;
    return fx;
}

void BM_DistanceField(benchmark::State& state) {
    const Fixture& fx = fixture();
    const cv::Mat& e = fx.edges[size_t(fx.middle() - fx.shot.firstFrame)];
    for (auto _ : state) benchmark::DoNotOptimize(l1DistanceField(e));
    state.SetLabel("960x540 L1 field of a Canny map");
}

void BM_CannyNoPrefilter(benchmark::State& state) {
    const Fixture& fx = fixture();
    EdgeParams ep;
    ep.prefilter = Prefilter::None;
    for (auto _ : state) benchmark::DoNotOptimize(detectEdges(fx.plate(fx.middle()), ep));
    state.SetLabel("960x540");
}

void BM_MeanShiftPrefilter(benchmark::State& state) {
    const Fixture& fx = fixture();
    EdgeParams ep;  // the default prefilter (the paper's mean shift)
    for (auto _ : state) benchmark::DoNotOptimize(prefilterFrame(fx.plate(fx.middle()), ep));
    state.SetLabel("960x540, default EdgeParams");
}

// Algorithm 1 colouring of the largest part from the first key, then the paper's window search.
void BM_CentreSearch(benchmark::State& state) {
    const Fixture& fx = fixture();
    const Rig& rig = fx.shot.rig;
    int best = 0;
    double bestArea = 0;
    for (int j = 0; j < rig.numParts(); ++j) {
        const double a = std::abs(signedArea(partPolygon(rig.parts()[size_t(j)], fx.shot.keyPositions.at(fx.shot.firstFrame))));
        if (a > bestArea) bestArea = a, best = j;
    }
    const Part& part = rig.parts()[size_t(best)];
    const int f = fx.middle();
    const auto src = partPolygon(part, fx.shot.keyPositions.at(fx.shot.firstFrame));
    const auto dst = partPolygon(part, fx.shot.interpolate(f));
    PretrackParams pp;
    const int radius = pp.windowFor(fx.shot.imageSize) / 2;
    for (auto _ : state) {
        ColouredPolygon cp = affineColour(fx.plate(fx.shot.firstFrame), src, dst);
        benchmark::DoNotOptimize(searchCentre(fx.plate(f), cp, cp.centre, radius));
    }
    state.SetLabel("part '" + part.name + "', window " + std::to_string(2 * radius + 1) + " px");
}

// Problem construction plus one Levenberg-Marquardt iteration of the paper's energy, 12 frames.
void BM_SolveIteration(benchmark::State& state) {
    const Fixture& fx = fixture();
    SolveOptions opt = paperOptions();
    opt.maxIterations = 1;
    SolveInputs in;
    in.shot = &fx.shot;
    in.centres = &fx.centres;
    in.fields = [&fx](int f) { return fx.field(f); };
    for (auto _ : state) benchmark::DoNotOptimize(solveShot(in, opt));
    state.SetLabel(std::to_string(fx.shot.rig.numPoints()) + " points x " + std::to_string(fx.shot.numFrames() - 2) +
                   " frames, paper energy");
}

// The median-length segment of the middle frame, snapped from its true end points.
void BM_SnapSegment(benchmark::State& state) {
    const Fixture& fx = fixture();
    const Positions& xy = fx.synth.truth.at(fx.middle()).points;
    std::vector<std::pair<double, int>> len;
    const auto& segs = fx.shot.rig.segments();
    for (size_t k = 0; k < segs.size(); ++k) len.push_back({cv::norm(xy[size_t(segs[k].a)] - xy[size_t(segs[k].b)]), int(k)});
    std::sort(len.begin(), len.end());
    const Segment& s = segs[size_t(len[len.size() / 2].second)];
    cv::Ptr<Snapper> snapper = Snapper::create();
    for (auto _ : state) benchmark::DoNotOptimize(snapper->snap(fx.grey, xy[size_t(s.a)], xy[size_t(s.b)]));
    state.SetLabel("chord " + std::to_string(static_cast<int>(len[len.size() / 2].first)) + " px, default SnapParams");
}

}  // namespace

BENCHMARK(BM_DistanceField)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_CannyNoPrefilter)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_MeanShiftPrefilter)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_CentreSearch)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_SolveIteration)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_SnapSegment)->Unit(benchmark::kMillisecond);

int main(int argc, char** argv) {
    cv::setNumThreads(1);  // kernels single-threaded: they measure work, not the machine's load
    benchmark::Initialize(&argc, argv);
    if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
    benchmark::RunSpecifiedBenchmarks();
    benchmark::Shutdown();
    return 0;
}
