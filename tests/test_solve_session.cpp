// SolveSession: its warm re-solve gives exactly what solveShot gives on the same inputs.
#include <gtest/gtest.h>

#include <opencv2/ccap/error.hpp>
#include <opencv2/ccap/solve_session.hpp>
#include <opencv2/ccap/solver.hpp>

#include "support_solver.hpp"

using namespace cv::ccap;
using namespace ccap_test;

namespace {

FixtureParams smallShot() {
    FixtureParams p;
    p.size = {320, 180};
    p.frames = 13;
    p.keyEvery = 6;  // two subsequences, 1001-1007 and 1007-1013
    return p;
}

//! solveShot of one subsequence, as `ccap-solve --subsequence index` runs it.
Solved solveOne(const FixtureShot& s, const Centres* centres, const std::vector<Pin>& pins, const Solved* init,
                SolveOptions o, int index) {
    SolveInputs in = synthInputs(s);
    in.centres = centres;
    in.pins = pins;
    in.init = init;
    o.subsequence = index;
    return solveShot(in, o);
}

//! A start for re-solves without a cold solve: the keys' linear interpolation on frames first..last.
Solved interpolated(const Shot& shot, int first, int last) {
    Solved out;
    for (int f = first; f <= last; ++f) {
        SolvedFrame& sf = out.frames[f];
        sf.xy = shot.interpolate(f);
        sf.state.assign(sf.xy.size(), shot.isKey(f) ? PointState::Key : PointState::Solved);
    }
    return out;
}

//! Bit for bit: positions, states, evidence, every report field but the wall time, the options.
void expectSame(const Solved& a, const Solved& b) {
    ASSERT_EQ(a.frames.size(), b.frames.size());
    for (const auto& [f, fa] : a.frames) {
        ASSERT_TRUE(b.frames.count(f)) << "frame " << f;
        const SolvedFrame& fb = b.frames.at(f);
        ASSERT_EQ(fa.xy.size(), fb.xy.size());
        for (size_t p = 0; p < fa.xy.size(); ++p) {
            EXPECT_EQ(fa.xy[p].x, fb.xy[p].x) << "frame " << f << " point " << p;
            EXPECT_EQ(fa.xy[p].y, fb.xy[p].y) << "frame " << f << " point " << p;
        }
        EXPECT_EQ(fa.state, fb.state) << "frame " << f;
        ASSERT_EQ(fa.evidence.size(), fb.evidence.size()) << "frame " << f;
        for (size_t j = 0; j < fa.evidence.size(); ++j) {
            EXPECT_EQ(fa.evidence[j].edge, fb.evidence[j].edge);
            EXPECT_EQ(fa.evidence[j].centre, fb.evidence[j].centre);
            EXPECT_EQ(fa.evidence[j].flow, fb.evidence[j].flow);
            EXPECT_EQ(fa.evidence[j].flagged, fb.evidence[j].flagged);
        }
    }
    // SOLVED.json holds every report field but the seconds: the same text is the same report.
    EXPECT_EQ(solvedToJson(a, "/tmp/x/SOLVED.json").dump(), solvedToJson(b, "/tmp/x/SOLVED.json").dump());
    ASSERT_EQ(a.subsequences.size(), 1u);
    ASSERT_EQ(b.subsequences.size(), 1u);
    EXPECT_EQ(a.subsequences[0].stages.size(), b.subsequences[0].stages.size());
    EXPECT_EQ(a.subsequences[0].after.total, b.subsequences[0].after.total);
}

//! Cold, from init, with pins, again (no drift), after an edited centre: each against solveShot.
void checkAgainstSolveShot(const SolveOptions& o) {
    const FixtureShot s = makeFixtureShot(smallShot());
    const cv::Ptr<SolveSession> session = SolveSession::create(s.shot, synthInputs(s).fields, synthInputs(s).plates, o);
    ASSERT_EQ(session->numSubsequences(), 2);
    session->setCentres(&s.centres);
    const int index = 1;

    const Solved cold = session->resolve(index, {}, nullptr);
    expectSame(cold, solveOne(s, &s.centres, {}, nullptr, o, index));
    EXPECT_EQ(cold.frames.begin()->first, 1007);
    EXPECT_EQ(cold.frames.rbegin()->first, 1013);

    // A pin on this subsequence and one on the other (checked, then ignored), from the cold result.
    const std::vector<Pin> pins = {{1010, 15, cold.frames.at(1010).xy[15] + cv::Point2d(6.25, -4.5)},
                                   {1004, 3, {100.5, 90.25}}};
    const Solved pinned = session->resolve(index, pins, &cold);
    expectSame(pinned, solveOne(s, &s.centres, pins, &cold, o, index));
    EXPECT_EQ(pinned.frames.at(1010).xy[15], pins[0].xy);  // a hard constraint, exactly
    EXPECT_EQ(pinned.frames.at(1010).state[15], PointState::Pin);
    EXPECT_EQ(pinned.subsequences[0].pins, 1);
    EXPECT_NE(pinned.frames.at(1009).xy, cold.frames.at(1009).xy);  // the pin moved its neighbours
    expectSame(session->resolve(index, pins, &cold), pinned);          // the kept evidence does not drift

    // An artist drags a centre: the next re-solve follows the edited centres.
    Centres edited = s.centres;
    edited.frames.at(1011)[0].xy += cv::Point2d(12, -3);  // xy != pretracked: an edit
    ASSERT_TRUE(isEdited(edited.frames.at(1011)[0]));
    session->setCentres(&edited);
    const Solved moved = session->resolve(index, pins, &pinned);
    expectSame(moved, solveOne(s, &edited, pins, &pinned, o, index));
    EXPECT_NE(moved.frames.at(1011).xy, pinned.frames.at(1011).xy);
    edited.frames.at(1011)[0].xy = {0, 0};  // the session holds its own copy
    expectSame(session->resolve(index, pins, &pinned), moved);

    // No centres at all.
    session->setCentres(nullptr);
    expectSame(session->resolve(index, pins, &pinned), solveOne(s, nullptr, pins, &pinned, o, index));
}

}  // namespace

TEST(SolveSession, ImprovedResolveIsSolveShotBitForBit) { checkAgainstSolveShot(SolveOptions()); }

TEST(SolveSession, PaperResolveIsSolveShotBitForBit) { checkAgainstSolveShot(paperOptions()); }

TEST(SolveSession, PreparedSubsequenceSolvesAsAFreshOneAndBadInputsAreRefused) {
    const FixtureShot s = makeFixtureShot(smallShot());
    const SolveInputs in = synthInputs(s);
    int fieldReads = 0;
    const FieldLoader counted = [&](int f) {
        ++fieldReads;
        return s.fields.at(f);
    };
    const cv::Ptr<SolveSession> session = SolveSession::create(s.shot, counted, in.plates, SolveOptions());
    session->setCentres(&s.centres);
    EXPECT_EQ(fieldReads, 0);  // nothing is read before it is needed
    session->prepare(0);
    const int afterPrepare = fieldReads;
    EXPECT_EQ(afterPrepare, 5 + 2);  // the intermediate frames' fields, and the keys' (key lines)
    const Solved start = interpolated(s.shot, 1001, 1007);
    const Solved first = session->resolve(0, {}, &start);
    EXPECT_EQ(fieldReads, afterPrepare);  // read once, kept
    expectSame(first, solveOne(s, &s.centres, {}, &start, SolveOptions(), 0));

    // On save: every subsequence, as the whole-shot solveShot (ccap-solve --pins --init) writes it.
    const Solved whole = interpolated(s.shot, 1001, 1013);
    const std::vector<Pin> pins = {{1003, 4, first.frames.at(1003).xy[4] + cv::Point2d(-3.5, 2.25)}};
    SolveInputs all = synthInputs(s);
    all.pins = pins;
    all.init = &whole;
    const Solved saved = session->resolveAll(pins, &whole);
    EXPECT_EQ(solvedToJson(saved, "/tmp/x/SOLVED.json").dump(),
              solvedToJson(solveShot(all, SolveOptions()), "/tmp/x/SOLVED.json").dump());
    EXPECT_EQ(saved.subsequences.size(), 2u);
    EXPECT_EQ(saved.frames.size(), 13u);

    EXPECT_THROW(session->resolve(2, {}, nullptr), InputError);
    EXPECT_THROW(session->resolve(-1, {}, nullptr), InputError);
    EXPECT_THROW(session->prepare(2), InputError);
    EXPECT_THROW(session->resolve(0, {{1007, 0, {1, 1}}}, nullptr), InputError);  // a key frame
    EXPECT_THROW(session->resolve(0, {{1003, 19, {1, 1}}}, nullptr), InputError);  // unknown point
    Solved bad = first;
    bad.frames.at(1003).xy.pop_back();
    EXPECT_THROW(session->resolve(0, {}, &bad), InputError);
    SolveOptions wrong;
    wrong.keyLineFar = 1;  // not beyond keyLineNear
    EXPECT_THROW(SolveSession::create(s.shot, in.fields, in.plates, wrong), InputError);
}

namespace {
double meanDistance(const Solved& a, const Solved& b) {
    double sum = 0;
    int n = 0;
    for (const auto& [f, fa] : a.frames)
        for (size_t p = 0; p < fa.xy.size(); ++p, ++n) sum += cv::norm(fa.xy[p] - b.frames.at(f).xy[p]);
    return sum / n;
}
}  // namespace

TEST(SolveSession, FastResolveMovesOnlyNearTheChangedPinsHonoursThemAndHeadsForTheExactSolve) {
    const FixtureShot s = makeFixtureShot(smallShot());
    const SolveInputs in = synthInputs(s);
    const cv::Ptr<SolveSession> session = SolveSession::create(s.shot, in.fields, in.plates, SolveOptions());
    session->setCentres(&s.centres);
    const Solved linear = interpolated(s.shot, 1007, 1013);
    const Solved cold = session->resolve(1, {}, &linear);  // the fast path's start: a converged solve
    const std::vector<Pin> pins = {{1010, 15, cold.frames.at(1010).xy[15] + cv::Point2d(6.25, -4.5)}};
    FastResolveParams near;
    near.frameRadius = 1;
    const Solved fast = session->resolveFast(1, pins, cold, {}, near);
    EXPECT_EQ(fast.frames.at(1010).xy[15], pins[0].xy);
    EXPECT_EQ(fast.frames.at(1010).state[15], PointState::Pin);
    for (int f : {1008, 1012}) EXPECT_EQ(fast.frames.at(f).xy, cold.frames.at(f).xy) << "frame " << f;  // beyond the radius
    for (int f : {1009, 1011}) EXPECT_NE(fast.frames.at(f).xy, cold.frames.at(f).xy) << "frame " << f;
    const Solved exact = session->resolve(1, pins, &cold);
    EXPECT_LT(meanDistance(fast, exact), 0.5 * meanDistance(cold, exact));

    // Removing the pin is a change too, and so is a frame the caller names (a dragged centre).
    const Solved unpinned = session->resolveFast(1, {}, exact, {1012}, near);
    EXPECT_EQ(unpinned.frames.at(1010).state[15], PointState::Solved);
    EXPECT_NE(unpinned.frames.at(1012).xy, exact.frames.at(1012).xy);
    EXPECT_EQ(unpinned.frames.at(1008).xy, exact.frames.at(1008).xy);

    // An init that lacks a frame of the subsequence gets the exact re-solve.
    Solved partial = cold;
    partial.frames.erase(1009);
    expectSame(session->resolveFast(1, pins, partial), session->resolve(1, pins, &partial));
}
