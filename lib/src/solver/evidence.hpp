// What one subsequence's solve reads that depends only on the shot, its fields and plates and the
// options (solve_internal.hpp declares it for SolveSession). Private to lib/src/solver/.
#ifndef CCAP_SRC_SOLVER_EVIDENCE_HPP
#define CCAP_SRC_SOLVER_EVIDENCE_HPP

#include <map>
#include <memory>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include <opencv2/core.hpp>

#include <opencv2/ccap/energy.hpp>
#include <opencv2/ccap/flow.hpp>
#include <opencv2/ccap/solver.hpp>

#include "solver/flow_tracks.hpp"
#include "solver/problem.hpp"

namespace cv {
namespace ccap {
namespace detail {

/** Everything of one subsequence that depends only on the shot, its fields and plates and the options
(not on centres, pins or init): built once, in the order solveSubsequence always built it. Holds
pointers into itself (StageData), so it is neither copied nor moved. */
class SubsequenceEvidence {
public:
    SubsequenceEvidence(const Shot& shot, const Subsequence& s, const FieldLoader& fieldLoader,
                        const FieldLoader& plateLoader, const SolveOptions& o);
    SubsequenceEvidence(const SubsequenceEvidence&) = delete;
    SubsequenceEvidence& operator=(const SubsequenceEvidence&) = delete;

    //! Key @p k's (0 first, 1 last) appearance samples with the colours of its plate blurred by @p sigma.
    const std::vector<AppearanceSamples>& colouredSamples(int k, double sigma);

    const Subsequence sub;
    const bool improved, useAppearance, useFlow;
    const double scale;  // lengths in the options are at 540 lines
    std::map<int, cv::Mat> fields, plates;  // intermediate frames' fields; every frame's plate (appearance, flow)
    StageData data;                         // their blurred copies, made on first use per sigma
    std::map<int, FlowSampler> flowForward, flowBackward;
    Tracks track[2];                    // per point the better-closing of the dense flow's and LK's tracks
    std::vector<double> flowTrust;      // the dense flow's loop trust (the flow term)
    std::vector<double> trackTrust;     // the loop trust of track (the centre check, the evidence)
    TrackTargets trackTargets;          // the LK tracks blended by their round-trip trust (the track term)
    std::vector<std::vector<double>> keyLine[2];
    std::vector<AppearanceSamples> keySamples[2];
    std::map<double, std::vector<AppearanceSamples>> coloured[2];  // keySamples' colours per blur level
};

}  // namespace detail
}  // namespace ccap
}  // namespace cv

#endif
