// ccap-edit's drawing (Google Benchmark): one window picture (plate resampled into the view, the rig's
// overlays, status line, timeline) of the synthetic human at 1920x1080 and 3840x2160, fitted and
// zoomed 4x, and one step of a point drag (the edit plus the picture): what keeps a 4K plate fluid.
#include <filesystem>
#include <map>
#include <memory>

#include <benchmark/benchmark.h>

#include <opencv2/ccap/edit.hpp>
#include <opencv2/ccap/sequence.hpp>
#include <opencv2/ccap/synth.hpp>
#include <opencv2/core/utility.hpp>

using namespace cv::ccap;
namespace fs = std::filesystem;

namespace {

struct Session {
    std::string dir;
    std::unique_ptr<EditDocument> doc;
    std::unique_ptr<EditController> controller;
};

// Two plates of the human on disk, its rig labelled on the first key by the editing model itself.
Session& sessionAt(int height) {
    static std::map<int, Session> cache;
    auto it = cache.find(height);
    if (it != cache.end()) return it->second;
    SynthParams p = synthPreset("sample");
    p.height = height;
    p.width = height * 16 / 9;
    const SynthScene scene(p);
    Session s;
    s.dir = (fs::temp_directory_path() / ("ccap-bench-edit-" + std::to_string(height))).string();
    fs::create_directories(s.dir);
    GroundTruthFrame truth;
    for (int f = 1; f <= 2; ++f) writeImageAtomic(s.dir + "/plate." + std::to_string(1000 + f) + ".png", scene.render(p.firstFrame + 5, &truth));
    s.doc = std::make_unique<EditDocument>(EditDocument::fromPlates(s.dir + "/plate.####.png", 1001, 1002, s.dir + "/RIG.json"));
    for (const auto& xy : truth.points) s.doc->addPoint(1001, xy);
    for (const Part& part : scene.rig().parts()) s.doc->addPart(part.points, part.name);
    s.controller = std::make_unique<EditController>(
        *s.doc, EditController::Services{[dir = s.dir](int f) { return PlateSequence(dir + "/plate.####.png", 1001, 1002).readWorking(f); }, {}, {}, {}},
        cv::Size(1600, 900 + EditView::kStatusHeight + EditView::kTimelineHeight));
    return cache.emplace(height, std::move(s)).first->second;
}

void BM_EditRender(benchmark::State& state) {
    cv::setNumThreads(1);
    Session& s = sessionAt(static_cast<int>(state.range(0)));
    EditView& v = s.controller->view();
    v.fit();
    if (state.range(1) > 1) v.zoomAt(cv::Point2d(800, 450 + EditView::kStatusHeight), static_cast<double>(state.range(1)));
    s.controller->render();  // the plate read once, then cached
    for (auto _ : state) benchmark::DoNotOptimize(s.controller->render());
    state.counters["points"] = s.doc->numPoints();
}

void BM_EditDragStep(benchmark::State& state) {
    cv::setNumThreads(1);
    Session& s = sessionAt(static_cast<int>(state.range(0)));
    EditView& v = s.controller->view();
    v.fit();
    const cv::Point2d at = v.toScreen(s.doc->positionsAt(1001)[0]);
    const cv::Point grab(cvRound(at.x), cvRound(at.y));
    s.controller->mouse(EditController::LeftDown, grab);
    int step = 0;
    for (auto _ : state) {
        s.controller->mouse(EditController::Move, grab + cv::Point(step % 7, step % 5));
        benchmark::DoNotOptimize(s.controller->render());
        ++step;
    }
    s.controller->mouse(EditController::LeftUp, grab);
}

}  // namespace

BENCHMARK(BM_EditRender)->Args({1080, 1})->Args({1080, 4})->Args({2160, 1})->Args({2160, 4})->Unit(benchmark::kMillisecond);
BENCHMARK(BM_EditDragStep)->Arg(1080)->Arg(2160)->Unit(benchmark::kMillisecond);
