// What the editor reads and runs: plates, distance fields, the re-solve and the solve a save writes.
#include <opencv2/ccap/edit.hpp>

#include <filesystem>
#include <memory>

#include <opencv2/ccap/edges.hpp>
#include <opencv2/ccap/error.hpp>
#include <opencv2/ccap/sequence.hpp>
#include <opencv2/ccap/solve_session.hpp>

namespace fs = std::filesystem;

namespace cv {
namespace ccap {

namespace {

/** One SolveSession for the labels it was made for: its image evidence (dense flow, blurred fields, key
colours) is built once per subsequence and kept, so a re-solve after a pin pays only the minimisation.
A label edit (points, parts, keys, key positions) makes a new one. The session keeps the fields and
plates it reads; the editor's own picture cache is separate (it holds colour-mapped fields). */
struct Solving {
    std::unique_ptr<PlateSequence> plates;
    std::string fieldsDir;
    cv::Size size;
    bool fast = false;
    cv::Ptr<SolveSession> session;
    Json madeFor;                                  //!< RIG.json of the labels the session was made for
    std::map<int, std::vector<Pin>> pinsSolved;    //!< per subsequence: the pins of the last re-solve
    std::map<int, std::map<int, std::vector<cv::Point2d>>> centresSolved;  //!< ... and its centres per frame

    SolveSession& sessionFor(const EditDocument& doc, const Shot& shot) {
        const Json labels = doc.rigJson();
        if (!session || labels != madeFor) {
            const std::string dir = fieldsDir;
            const cv::Size sz = size;
            PlateSequence* seq = plates.get();
            session = SolveSession::create(
                shot, [dir, sz](int f) { return readDistanceField(distanceFieldPath(dir, f), sz); },
                [seq](int f) { return seq->readWorking(f); }, doc.solveOptions());
            madeFor = labels;
            pinsSolved.clear();
            centresSolved.clear();
        }
        session->setCentres(doc.state().hasCentres ? &doc.state().centres : nullptr);
        return *session;
    }
};

std::vector<cv::Point2d> centreXy(const EditDocument& doc, int frame) {
    std::vector<cv::Point2d> out;
    for (int j = 0; j < static_cast<int>(doc.state().parts.size()); ++j)
        if (const PartCentre* c = doc.centreAt(frame, j)) out.push_back(c->xy);
    return out;
}

void requireSolved(const Solved& solved) {
    const std::string failure = solveFailure(solved);
    if (!failure.empty()) throw std::runtime_error(failure);
}

}  // namespace

EditController::Services editServices(const EditDocument& doc, bool fastResolve) {
    auto solving = std::make_shared<Solving>();
    solving->plates = std::make_unique<PlateSequence>(doc.platesPattern(), doc.state().firstFrame, doc.state().lastFrame,
                                                      doc.plateColorSpace(), doc.plateColorConfig());
    solving->size = doc.imageSize();
    solving->fieldsDir = doc.files().fields;
    solving->fast = fastResolve;
    EditController::Services s;
    s.plate = [solving](int f) { return solving->plates->readWorking(f); };
    if (solving->fieldsDir.empty()) return s;
    s.field = [solving](int f) {
        const std::string path = distanceFieldPath(solving->fieldsDir, f);
        return fs::exists(path) ? readDistanceField(path, solving->size) : cv::Mat();
    };
    if (!doc.state().hasCentres) return s;
    s.resolve = [solving](const EditDocument& d, int frame) {
        const Shot shot = d.shot();
        SolveSession& session = solving->sessionFor(d, shot);
        const Subsequence sub = shot.subsequenceOf(frame);
        // The start: the solution shown (--init), with the last re-solve's pins marked, so that the fast
        // path sees which frames changed.
        Solved init;
        bool solvedBefore = true;
        for (int f = sub.firstKey; f <= sub.lastKey; ++f) {
            SolvedFrame& sf = init.frames[f];
            const bool key = shot.isKey(f);
            if (!key && d.state().solution.count(f) == 0) solvedBefore = false;
            sf.xy = key ? shot.keyPositions.at(f) : d.positionsAt(f);
            sf.state.assign(sf.xy.size(), key ? PointState::Key : PointState::Solved);
        }
        for (const Pin& pin : solving->pinsSolved[sub.index]) {
            init.frames.at(pin.frame).xy[static_cast<size_t>(pin.point)] = pin.xy;
            init.frames.at(pin.frame).state[static_cast<size_t>(pin.point)] = PointState::Pin;
        }
        std::vector<Pin> pins;
        for (const Pin& pin : d.state().pins)
            if (sub.isIntermediate(pin.frame)) pins.push_back(pin);
        Solved solved;
        if (solving->fast && solvedBefore) {
            std::vector<int> centresMoved;
            auto& before = solving->centresSolved[sub.index];
            for (int f = sub.firstKey + 1; f < sub.lastKey; ++f)
                if (before.count(f) && before[f] != centreXy(d, f)) centresMoved.push_back(f);
            solved = session.resolveFast(sub.index, d.state().pins, init, before.empty() ? std::vector<int>{} : centresMoved);
        } else {
            solved = session.resolve(sub.index, d.state().pins, solvedBefore ? &init : nullptr);
        }
        requireSolved(solved);
        solving->pinsSolved[sub.index] = pins;
        for (int f = sub.firstKey + 1; f < sub.lastKey; ++f) solving->centresSolved[sub.index][f] = centreXy(d, f);
        std::map<int, Positions> out;
        for (const auto& [f, sf] : solved.frames)
            if (!shot.isKey(f)) out[f] = sf.xy;
        return out;
    };
    s.solveForSave = [solving](const EditDocument& d, const Shot& shot) {
        Solved solved = solving->sessionFor(d, shot).resolveAll(d.state().pins, d.saveInit());
        requireSolved(solved);
        return solved;
    };
    return s;
}

}  // namespace ccap
}  // namespace cv
