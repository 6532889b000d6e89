// SolveSession: the evidence of each subsequence kept between re-solves (issue 19 item 4).
#include <opencv2/ccap/solve_session.hpp>

#include <algorithm>
#include <chrono>
#include <memory>
#include <optional>
#include <set>

#include <opencv2/ccap/error.hpp>

#include "solver/solve_internal.hpp"

namespace cv {
namespace ccap {

namespace {

class SolveSessionImpl final : public SolveSession {
public:
    SolveSessionImpl(const Shot& shot, FieldLoader fields, FieldLoader plates, const SolveOptions& options)
        : shot_(shot), fields_(std::move(fields)), plates_(std::move(plates)), options_(options),
          subs_(shot_.subsequences()), evidence_(subs_.size()) {
        CV_Assert(fields_);
        options_.subsequence = -1;
        options_.validate();
    }

    int numSubsequences() const override { return static_cast<int>(subs_.size()); }
    const Shot& shot() const override { return shot_; }
    const SolveOptions& options() const override { return options_; }

    void setCentres(const Centres* centres) override {
        if (centres)
            centres_ = *centres;
        else
            centres_.reset();
    }

    void prepare(int index) override { detail::warmForResolve(evidence(checkedIndex(index)), options_); }

    Solved resolve(int index, const std::vector<Pin>& pins, const Solved* init) override {
        return solve(index, pins, init, nullptr);
    }

    Solved resolveAll(const std::vector<Pin>& pins, const Solved* init) override {
        SolveInputs in = inputs(pins, init);
        detail::checkedSubsequences(in, options_);
        std::vector<detail::SubResult> results(subs_.size());
        for (size_t i = 0; i < subs_.size(); ++i) {
            const auto t0 = std::chrono::steady_clock::now();
            results[i] = detail::solveSubsequence(in, options_, evidence(static_cast<int>(i)));
            results[i].report.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        }
        return detail::joinSubsequences(results, options_);
    }

    Solved resolveFast(int index, const std::vector<Pin>& pins, const Solved& init, const std::vector<int>& frames,
                       const FastResolveParams& params) override {
        require(params.frameRadius >= 0 && params.maxIterations > 0 && params.functionTolerance >= 0, "option",
                "FastResolveParams", "needs frameRadius >= 0, maxIterations > 0, functionTolerance >= 0");
        const Subsequence& sub = subs_.at(static_cast<size_t>(checkedIndex(index)));
        for (int f = sub.firstKey + 1; f < sub.lastKey; ++f)
            if (!init.frames.count(f)) return resolve(index, pins, &init);
        // Frames whose pins changed since init: added or moved, and removed.
        std::set<int> changed(frames.begin(), frames.end());
        std::set<std::pair<int, int>> now;
        for (const Pin& pin : pins) {
            if (!sub.isIntermediate(pin.frame) || pin.point < 0 || pin.point >= shot_.rig.numPoints()) continue;
            now.insert({pin.frame, pin.point});
            const SolvedFrame& was = init.frames.at(pin.frame);
            const size_t p = static_cast<size_t>(pin.point);
            if (p >= was.xy.size() || p >= was.state.size() || was.state[p] != PointState::Pin || was.xy[p] != pin.xy)
                changed.insert(pin.frame);
        }
        for (int f = sub.firstKey + 1; f < sub.lastKey; ++f) {
            const SolvedFrame& was = init.frames.at(f);
            for (size_t p = 0; p < was.state.size(); ++p)
                if (was.state[p] == PointState::Pin && !now.count({f, static_cast<int>(p)})) changed.insert(f);
        }
        detail::LocalSolve local;
        local.first = sub.firstKey + 1;
        local.last = sub.lastKey - 1;
        const auto inside = [&](int f) { return sub.isIntermediate(f); };
        if (std::any_of(changed.begin(), changed.end(), inside)) {
            int lo = sub.lastKey, hi = sub.firstKey;
            for (int f : changed)
                if (inside(f)) {
                    lo = std::min(lo, f);
                    hi = std::max(hi, f);
                }
            local.first = lo - params.frameRadius;
            local.last = hi + params.frameRadius;
        }
        local.maxIterations = params.maxIterations;
        local.functionTolerance = params.functionTolerance;
        return solve(index, pins, &init, &local);
    }

private:
    Solved solve(int index, const std::vector<Pin>& pins, const Solved* init, const detail::LocalSolve* local) {
        const auto t0 = std::chrono::steady_clock::now();
        SolveOptions o = options_;
        o.subsequence = checkedIndex(index);
        const SolveInputs in = inputs(pins, init);
        detail::checkedSubsequences(in, o);  // what solveShot refuses, refused here
        std::vector<detail::SubResult> results(1);
        results[0] = detail::solveSubsequence(in, o, evidence(index), local);
        results[0].report.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        return detail::joinSubsequences(results, o);
    }

    SolveInputs inputs(const std::vector<Pin>& pins, const Solved* init) const {
        SolveInputs in;
        in.shot = &shot_;
        in.centres = centres_ ? &*centres_ : nullptr;
        in.fields = fields_;
        in.plates = plates_;
        in.pins = pins;
        in.init = init;
        return in;
    }

    int checkedIndex(int index) const {
        require(index >= 0 && index < numSubsequences(), "option", "--subsequence",
                "subsequence " + std::to_string(index) + " does not exist (the shot has " + std::to_string(subs_.size()) + ")");
        return index;
    }

    detail::SubsequenceEvidence& evidence(int index) {
        auto& ev = evidence_[static_cast<size_t>(index)];
        if (!ev) ev = detail::buildSubsequenceEvidence(shot_, subs_[static_cast<size_t>(index)], fields_, plates_, options_);
        return *ev;
    }

    const Shot shot_;
    const FieldLoader fields_, plates_;
    SolveOptions options_;
    const std::vector<Subsequence> subs_;
    std::vector<std::shared_ptr<detail::SubsequenceEvidence>> evidence_;
    std::optional<Centres> centres_;
};

}  // namespace

SolveSession::~SolveSession() = default;

cv::Ptr<SolveSession> SolveSession::create(const Shot& shot, FieldLoader fields, FieldLoader plates,
                                           const SolveOptions& options) {
    return cv::makePtr<SolveSessionImpl>(shot, std::move(fields), std::move(plates), options);
}

}  // namespace ccap
}  // namespace cv
