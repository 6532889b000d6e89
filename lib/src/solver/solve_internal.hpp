// The solve of one subsequence on evidence built apart from it: shared by solveShot (solver/solve_shot.cpp)
// and SolveSession (solver/solve_session.cpp), so both run one code path.
#ifndef CCAP_SRC_SOLVE_INTERNAL_HPP
#define CCAP_SRC_SOLVE_INTERNAL_HPP

#include <map>
#include <memory>
#include <vector>

#include <opencv2/ccap/shot.hpp>
#include <opencv2/ccap/solver.hpp>

namespace cv {
namespace ccap {
namespace detail {

/** What one subsequence's solve reads that depends only on the shot, its fields and plates and the
options: the loaded fields and plates, their blurred copies, the dense flow both ways, the flow tracks
and loop trust, the key lines, the key colours (solver/evidence.hpp). */
class SubsequenceEvidence;

//! Reads the subsequence's fields and plates through the loaders and builds its evidence.
std::shared_ptr<SubsequenceEvidence> buildSubsequenceEvidence(const Shot& shot, const Subsequence& sub,
                                                              const FieldLoader& fields, const FieldLoader& plates,
                                                              const SolveOptions& options);

/** Makes now the blurred fields and plates a re-solve from init reads (its first one would make them):
the finest space-time stage's, and the paper energy's. */
void warmForResolve(SubsequenceEvidence& evidence, const SolveOptions& options);

struct SubResult {
    SubsequenceReport report;
    std::map<int, SolvedFrame> frames;
};

/** A local re-solve (SolveSession::resolveFast): only intermediate frames first..last are variables, the
space-time stages run at most maxIterations with at least functionTolerance. Meant for a start from init
(the improved mode's re-solve: its fine stage only). */
struct LocalSolve {
    int first = 0, last = 0;
    int maxIterations = 0;
    double functionTolerance = 0;
};

/** @brief Solves the evidence's subsequence from @p in's centres, pins and init (in.fields and in.plates
are not read). @p evidence must have been built for in.shot and @p options; its blur caches grow.
@p local: null for the solve solveShot runs. */
SubResult solveSubsequence(const SolveInputs& in, const SolveOptions& options, SubsequenceEvidence& evidence,
                           const LocalSolve* local = nullptr);

//! solveShot's checks of the inputs (InputError); the subsequences options.subsequence selects.
std::vector<Subsequence> checkedSubsequences(const SolveInputs& in, const SolveOptions& options);

//! The Solved solveShot returns for these per-subsequence results (paths empty).
Solved joinSubsequences(std::vector<SubResult>& results, const SolveOptions& options);

}  // namespace detail
}  // namespace ccap
}  // namespace cv

#endif
