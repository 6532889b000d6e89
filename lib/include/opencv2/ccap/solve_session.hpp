// An in-process, warm re-solve of one subsequence (ccap-edit's heartbeat, issue 19 item 4): the
// image evidence of each subsequence is built once and kept, so a re-solve after a pin costs only
// the minimisation.
#ifndef OPENCV_CCAP_SOLVE_SESSION_HPP
#define OPENCV_CCAP_SOLVE_SESSION_HPP

#include <vector>

#include <opencv2/core.hpp>

#include <opencv2/ccap/files.hpp>
#include <opencv2/ccap/shot.hpp>
#include <opencv2/ccap/solver.hpp>

namespace cv {
namespace ccap {

//! How far resolveFast() reaches and how long it works (defaults measured in docs/benchmarks.md).
struct FastResolveParams {
    int frameRadius = 3;            //!< frames each side of a changed frame that move (the rest stay at init)
    int maxIterations = 20;         //!< Levenberg-Marquardt iterations at most
    double functionTolerance = 1e-5;  //!< relative cost decrease that ends the minimisation
};

/** @brief Re-solves subsequences of one shot again and again, keeping what does not change between
re-solves.

What depends only on the shot, the plates, the fields and the options (the loaded fields and plates,
the blurred fields and plates per sigma, the dense flow both ways, the flow tracks and their loop
trust, the key lines, the key colours) is built once per subsequence, on its first resolve() or
prepare(), and kept; what depends on the centres is recomputed on every solve. The shot, the loaders
and the options are fixed for the session's life: after editing the rig or a key, create a new one.

Not thread-safe: one call at a time (a background prepare() must not overlap a resolve()). */
class SolveSession {
public:
    /** @brief A session on @p shot (copied). @p fields and @p plates as in SolveInputs (@p plates may be
    empty: no appearance or flow term); they are called from the calling thread only, and only the first
    time a subsequence is solved or prepared. options.subsequence is ignored (each call names its
    subsequence). InputError as SolveOptions::validate. */
    static cv::Ptr<SolveSession> create(const Shot& shot, FieldLoader fields, FieldLoader plates,
                                        const SolveOptions& options);
    virtual ~SolveSession();

    //! Number of subsequences (Shot::subsequences()), the valid indices of resolve().
    virtual int numSubsequences() const = 0;
    virtual const Shot& shot() const = 0;
    virtual const SolveOptions& options() const = 0;

    //! Centres may change between re-solves (an artist dragged one); copies them; nullptr = none.
    virtual void setCentres(const Centres* centres) = 0;
    [[deprecated("use setCentres")]] void setCenters(const Centres* centres) { setCentres(centres); }

    /** @brief Builds and keeps subsequence @p index's evidence now (reads its fields and plates, the
    dense flow..., and the blurred copies a re-solve from init reads), so that the first re-solve of it
    is as fast as the next ones. InputError on a bad index. */
    virtual void prepare(int index) = 0;

    /** @brief Solves subsequence @p index with these @p pins (any frame of the shot; those outside the
    subsequence are checked and ignored), starting from @p init (may be null: cold start). Returns EXACTLY
    what solveShot() gives for SolveInputs{shot, centres, fields, plates, pins, init} and the session's
    options with subsequence = @p index: that subsequence's frames and its one report (paths empty).
    Throws what solveShot() throws on the same inputs. */
    virtual Solved resolve(int index, const std::vector<Pin>& pins, const Solved* init) = 0;

    /** @brief Every subsequence, one after the other: EXACTLY what solveShot() gives for the same inputs
    and the session's options (subsequence -1), i.e. the SOLVED.json `ccap-solve --pins --init` writes for
    the whole shot (paths empty). What an editor runs on save; a subsequence not solved or prepared yet
    pays its cold cost here. */
    virtual Solved resolveAll(const std::vector<Pin>& pins, const Solved* init) = 0;

    /** @brief A faster, local re-solve for the screen, NOT what the tools write: from @p init, only the
    frames within params.frameRadius of a changed frame move, with fewer iterations and a looser
    tolerance (docs/solve.md says how far it lands from resolve()). Changed frames: those where @p pins
    differ from init's pins (added, moved or removed), plus @p frames (e.g. where a centre was dragged);
    none: every frame moves. Pins are honoured exactly. When @p init lacks an intermediate frame of
    the subsequence, this is resolve(index, pins, &init). Same checks as resolve(). */
    virtual Solved resolveFast(int index, const std::vector<Pin>& pins, const Solved& init,
                               const std::vector<int>& frames = {}, const FastResolveParams& params = {}) = 0;
};

}  // namespace ccap
}  // namespace cv

#endif
