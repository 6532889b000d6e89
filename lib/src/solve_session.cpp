// SolveSession: the evidence of each subsequence kept between re-solves (issue 19 item 4).
#include <opencv2/ccap/solve_session.hpp>

#include <chrono>
#include <memory>
#include <optional>

#include <opencv2/ccap/error.hpp>

#include "solve_internal.hpp"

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

    void setCenters(const Centers* centers) override {
        if (centers)
            centers_ = *centers;
        else
            centers_.reset();
    }

    void prepare(int index) override { evidence(checkedIndex(index)); }

    Solved resolve(int index, const std::vector<Pin>& pins, const Solved* init) override {
        const auto t0 = std::chrono::steady_clock::now();
        SolveOptions o = options_;
        o.subsequence = checkedIndex(index);
        SolveInputs in;
        in.shot = &shot_;
        in.centers = centers_ ? &*centers_ : nullptr;
        in.fields = fields_;
        in.plates = plates_;
        in.pins = pins;
        in.init = init;
        detail::checkedSubsequences(in, o);  // what solveShot refuses, refused here
        std::vector<detail::SubResult> results(1);
        results[0] = detail::solveSubsequence(in, o, evidence(index));
        results[0].report.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        return detail::joinSubsequences(results, o);
    }

private:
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
    std::optional<Centers> centers_;
};

}  // namespace

SolveSession::~SolveSession() = default;

cv::Ptr<SolveSession> SolveSession::create(const Shot& shot, FieldLoader fields, FieldLoader plates,
                                           const SolveOptions& options) {
    return cv::makePtr<SolveSessionImpl>(shot, std::move(fields), std::move(plates), options);
}

}  // namespace ccap
}  // namespace cv
