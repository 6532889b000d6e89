// The improved mode's solve of one subsequence (lib/src/solver/improved.cpp). Private to lib/src/solver/.
#ifndef CCAP_SRC_SOLVER_IMPROVED_HPP
#define CCAP_SRC_SOLVER_IMPROVED_HPP

#include <map>
#include <memory>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include <opencv2/ccap/solver.hpp>

#include "solver/problem.hpp"

namespace cv {
namespace ccap {
namespace detail {

class SubsequenceEvidence;

/** @brief The improved mode's solve (docs/solve.md, items 1-14) of @p sub from @p blocks, in place: the
starts (centres, sequential, flow) and the space-time stages from each, the start with the lowest cost
less the centres' share kept; with @p fromInit only the finest space-time stage. @p paperCfg: the
paper's terms the improved ones build on; @p window and @p stageOptions: of the space-time stages
(a local re-solve moves fewer frames with fewer iterations). Appends the stages to @p stages and
returns the evidence per intermediate frame and part at the result (SOLVED.json frames/F/evidence). */
std::map<int, std::vector<PartEvidence>> solveImproved(const SolveInputs& in, const Subsequence& sub,
                                                       const SolveOptions& o, SubsequenceEvidence& ev,
                                                       const std::set<std::pair<int, int>>& pinned,
                                                       const TermConfig& paperCfg, Window window,
                                                       const SolveOptions& stageOptions, Blocks& blocks, bool fromInit,
                                                       std::vector<StageReport>& stages);

}  // namespace detail
}  // namespace ccap
}  // namespace cv

#endif
