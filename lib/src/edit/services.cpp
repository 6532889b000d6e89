// What the editor reads and runs: plates, distance fields, the re-solve and the solve a save writes.
#include <opencv2/ccap/edit.hpp>

#include <filesystem>
#include <memory>
#include <mutex>

#include <opencv2/ccap/edges.hpp>
#include <opencv2/ccap/sequence.hpp>

namespace fs = std::filesystem;

namespace cv {
namespace ccap {

namespace {

// Plates and fields read once per frame and kept: a re-solve after each pin reads none again.
struct SharedInputs {
    std::unique_ptr<PlateSequence> plates;
    std::string fieldsDir;
    cv::Size size;
    std::map<int, cv::Mat> plateCache, fieldCache;
    std::mutex mutex;

    cv::Mat plate(int frame) {
        std::lock_guard<std::mutex> lock(mutex);
        auto it = plateCache.find(frame);
        if (it != plateCache.end()) return it->second;
        return plateCache[frame] = plates->readWorking(frame);
    }
    cv::Mat field(int frame) {
        std::lock_guard<std::mutex> lock(mutex);
        auto it = fieldCache.find(frame);
        if (it != fieldCache.end()) return it->second;
        return fieldCache[frame] = readDistanceField(distanceFieldPath(fieldsDir, frame), size);
    }
};

Solved solutionAsInit(const EditDocument& doc) {
    Solved init;
    for (const auto& [f, xy] : doc.state().solution) init.frames[f].xy = xy;
    return init;
}

SolveInputs inputsFor(const EditDocument& doc, const Shot& shot, const std::shared_ptr<SharedInputs>& in) {
    SolveInputs s;
    s.shot = &shot;
    s.centers = doc.state().hasCenters ? &doc.state().centers : nullptr;
    s.fields = [in](int f) { return in->field(f); };
    const SolveOptions& o = doc.solveOptions();
    if (o.mode == EnergyMode::Improved && (o.appearanceWeight > 0 || o.flowWeight > 0))
        s.plates = [in](int f) { return in->plate(f); };
    s.pins = doc.state().pins;
    return s;
}

}  // namespace

EditController::Services editServices(const EditDocument& doc) {
    auto in = std::make_shared<SharedInputs>();
    in->plates = std::make_unique<PlateSequence>(doc.platesPattern(), doc.state().firstFrame, doc.state().lastFrame);
    in->size = doc.imageSize();
    in->fieldsDir = doc.files().fields;
    EditController::Services s;
    s.plate = [in](int f) { return in->plate(f); };
    if (in->fieldsDir.empty()) return s;
    s.field = [in](int f) {
        return fs::exists(distanceFieldPath(in->fieldsDir, f)) ? in->field(f) : cv::Mat();
    };
    if (!doc.state().hasCenters) return s;
    s.resolve = [in](const EditDocument& d, int frame) {
        const Shot shot = d.shot();
        SolveInputs inputs = inputsFor(d, shot, in);
        const Solved init = solutionAsInit(d);
        if (!init.frames.empty()) inputs.init = &init;
        SolveOptions o = d.solveOptions();
        o.subsequence = shot.subsequenceOf(frame).index;
        const Solved solved = solveShot(inputs, o);
        std::map<int, Positions> out;
        for (const auto& [f, sf] : solved.frames)
            if (!shot.isKey(f)) out[f] = sf.xy;
        return out;
    };
    s.solveForSave = [in](const EditDocument& d, const Shot& shot) {
        SolveInputs inputs = inputsFor(d, shot, in);
        inputs.init = d.saveInit();
        SolveOptions o = d.solveOptions();
        o.subsequence = -1;
        return solveShot(inputs, o);
    };
    return s;
}

}  // namespace ccap
}  // namespace cv
