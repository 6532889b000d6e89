// Solver tests: pins, re-solve, determinism, accuracy on a synthetic shot with ground truth.
#include <algorithm>

#include <gtest/gtest.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>

#include <opencv2/ccap/error.hpp>
#include <opencv2/ccap/edges.hpp>
#include <opencv2/ccap/sequence.hpp>
#include <opencv2/ccap/solver.hpp>
#include <opencv2/ccap/synth.hpp>
#include <opencv2/imgcodecs.hpp>

#include "support_solver.hpp"

using namespace cv::ccap;
using namespace ccap_test;

namespace {
void report(const char* name, const ErrorStats& s, double seconds = 0) {
    std::printf("%-34s mean %6.2f  median %6.2f  p95 %6.2f  max %6.2f  %.3fs\n", name, s.mean, s.median, s.p95,
                s.max, seconds);
}
double envOr(const char* name, double v) { return std::getenv(name) ? std::atof(std::getenv(name)) : v; }
std::string readFileText(const std::string& path) {
    std::FILE* f = std::fopen(path.c_str(), "rb");
    std::string out;
    if (!f) return out;
    char buf[4096];
    size_t n;
    while ((n = std::fread(buf, 1, sizeof buf, f)) > 0) out.append(buf, n);
    std::fclose(f);
    return out;
}
}  // namespace


namespace {
FixtureParams smallShot() {
    FixtureParams p;
    p.size = {480, 270};
    p.frames = 17;
    p.keyEvery = 8;
    return p;
}
}  // namespace

TEST(Solver, KeysStayPutAndEveryFrameIsReported) {
    const FixtureShot s = makeFixtureShot(smallShot());
    const Solved r = solveShot(synthInputs(s), SolveOptions());
    ASSERT_EQ(r.frames.size(), 17u);
    ASSERT_EQ(r.subsequences.size(), 2u);
    for (const auto& [f, sf] : r.frames)
        for (size_t p = 0; p < sf.xy.size(); ++p) {
            if (s.shot.isKey(f)) {
                EXPECT_EQ(sf.state[p], PointState::Key);
                EXPECT_EQ(sf.xy[p], s.shot.keyPositions.at(f)[p]);  // exactly: keys are not variables
            } else {
                EXPECT_EQ(sf.state[p], PointState::Solved);
            }
        }
    for (const auto& sub : r.subsequences) {
        EXPECT_LT(sub.after.total, sub.before.total);
        EXPECT_GT(sub.iterations, 0);
        EXPECT_FALSE(sub.termination.empty());
    }
}

TEST(SolverAccuracy, BeatsLinearInterpolationByAWideMargin) {
    const FixtureShot s = makeFixtureShot(smallShot());
    const ErrorStats lin = stats(pointErrors(s, linearPositions(s.shot)));
    const ErrorStats paper = stats(pointErrors(s, solvedPositions(solveShot(synthInputs(s), paperOptions()))));
    const ErrorStats impr = stats(pointErrors(s, solvedPositions(solveShot(synthInputs(s), SolveOptions()))));
    std::printf("linear mean %.2f p95 %.2f | paper mean %.2f p95 %.2f | improved mean %.2f p95 %.2f median %.2f\n",
                lin.mean, lin.p95, paper.mean, paper.p95, impr.mean, impr.p95, impr.median);
    EXPECT_GT(lin.mean, 10.0);  // the shot is hard for interpolation
    EXPECT_LT(paper.mean, lin.mean / 3);
    EXPECT_LT(impr.mean, lin.mean / 8);
    EXPECT_LT(impr.mean, paper.mean);
}

// A smooth blob that squashes along its path: its outline says nothing about where along it each
// point sits, but every frame is an affine copy of the key drawing, which the shape term knows.
TEST(SolverShape, ASquashingBlobKeepsItsPointsWhereItsAffineCopyPutsThem) {
    FixtureShot s;
    const int n = 12;
    std::vector<std::string> names;
    std::vector<int> ring;
    for (int i = 0; i < n; ++i) {
        names.push_back("p" + std::to_string(i));
        ring.push_back(i);
    }
    s.shot.rig = Rig(names, {{"blob", ring}}, "blob");
    s.shot.plates = "blob.####.png";
    s.shot.firstFrame = 1001;
    s.shot.lastFrame = 1009;
    s.shot.keys = {1001, 1009};
    s.shot.imageSize = {480, 270};
    for (int f = 1001; f <= 1009; ++f) {
        const double tau = (f - 1001) / 8.0, squash = 1 + 0.4 * std::sin(CV_PI * tau);
        const cv::Point2d c(120 + 240 * tau, 135 - 40 * std::sin(CV_PI * tau));
        const cv::Size2d axes(60 * squash, 45 / squash);
        Positions xy;
        for (int i = 0; i < n; ++i) {
            const double t = 2 * CV_PI * i / n + 0.2;
            xy.push_back(c + cv::Point2d(axes.width * std::cos(t), axes.height * std::sin(t)));
        }
        s.truth[f] = xy;
        if (s.shot.isKey(f)) s.shot.keyPositions[f] = xy;
        cv::Mat img(270, 480, CV_8UC3, cv::Scalar(235, 240, 245));
        const cv::Point centre(cvRound(c.x * 16), cvRound(c.y * 16));
        const cv::Size ax(cvRound(axes.width * 16), cvRound(axes.height * 16));
        cv::ellipse(img, centre, ax, 0, 0, 360, cv::Scalar(60, 140, 220), cv::FILLED, cv::LINE_AA, 4);
        cv::ellipse(img, centre, ax, 0, 0, 360, cv::Scalar(20, 20, 20), 2, cv::LINE_AA, 4);
        s.plates[f] = img;
        s.fields[f] = synthField(img);
        if (s.shot.isKey(f)) continue;
        PartCentre pc;
        pc.xy = pc.pretracked = c;
        s.centres.frames[f] = {pc};
    }
    s.centres.mode = "robust";
    SolveOptions without;
    without.shapeWeight = 0;
    const ErrorStats off = stats(pointErrors(s, solvedPositions(solveShot(synthInputs(s), without))));
    const ErrorStats on = stats(pointErrors(s, solvedPositions(solveShot(synthInputs(s), SolveOptions()))));
    std::printf("blob: without shape term mean %.2f median %.2f max %.2f | with mean %.2f median %.2f max %.2f\n",
                off.mean, off.median, off.max, on.mean, on.median, on.max);
    // What is left is mostly a sub-pixel offset across the line (Canny fires on both sides of the ink).
    EXPECT_LT(on.mean, 1.0);
    EXPECT_LT(on.mean, 0.75 * off.mean);
}

TEST(SolverPins, PinnedPointsSitExactlyAndMoveTheirNeighbours) {
    const FixtureShot s = makeFixtureShot(smallShot());
    SolveOptions o;
    const Solved free = solveShot(synthInputs(s), o);
    SolveInputs in = synthInputs(s);
    const int frame = 1004, point = 15;
    const cv::Point2d xy = free.frames.at(frame).xy[point] + cv::Point2d(9.25, -6.5);
    in.pins = {{frame, point, xy}};
    const Solved pinned = solveShot(in, o);
    EXPECT_EQ(pinned.frames.at(frame).xy[point], xy);  // bit-exact: a hard constraint
    EXPECT_EQ(pinned.frames.at(frame).state[point], PointState::Pin);
    EXPECT_EQ(pinned.subsequences[0].pins, 1);
    // The neighbouring frames follow the pin (temporal terms), the other subsequence does not move.
    for (int f : {frame - 1, frame + 1}) {
        const cv::Point2d moved = pinned.frames.at(f).xy[point] - free.frames.at(f).xy[point];
        // (0.47 px on frame 1005 with the shape term, which holds the rest of the part to its key shape)
        EXPECT_GT(cv::norm(moved), 0.3) << "frame " << f;
        EXPECT_GT(moved.dot(xy - free.frames.at(frame).xy[point]), 0) << "frame " << f;
    }
    EXPECT_EQ(pinned.frames.at(1012).xy, free.frames.at(1012).xy);
}

// The default region term discounts a centre far from where the rest of the energy puts the part
// (Cauchy loss); a centre a person edited pulls with its full weight however far it is. Here the
// body's centre on one frame is moved 24 px (6x the Cauchy scale at 270 lines) away from where the
// edges and colours put it: as a pretracked centre it is ignored, as an edit it moves the body.
TEST(SolverCentres, AnEditedCentreIsFollowedBeyondTheRobustScale) {
    const FixtureShot s = makeFixtureShot(smallShot());
    const int frame = 1004, part = 0;
    const cv::Point2d shift(24, 0);
    auto partCentre = [&](const Solved& r) {
        cv::Point2d m;
        const auto& pts = s.shot.rig.parts()[part].points;
        for (int p : pts) m += r.frames.at(frame).xy[static_cast<size_t>(p)];
        return m / static_cast<double>(pts.size());
    };
    Centres moved = s.centres, edited = s.centres;
    PartCentre& m = moved.frames.at(frame)[part];
    const cv::Point2d truth = m.xy;
    m.xy += shift;
    m.pretracked = m.xy;  // what ccap-pretrack found: not an edit
    edited.frames.at(frame)[part].xy += shift;  // xy != pretracked: a person's edit
    ASSERT_FALSE(isEdited(m));
    ASSERT_TRUE(isEdited(edited.frames.at(frame)[part]));
    SolveInputs in = synthInputs(s);
    const double free = (partCentre(solveShot(in, SolveOptions())) - truth).x;
    in.centres = &moved;
    const double unedited = (partCentre(solveShot(in, SolveOptions())) - truth).x - free;
    in.centres = &edited;
    const double followed = (partCentre(solveShot(in, SolveOptions())) - truth).x - free;
    EXPECT_LT(std::abs(unedited), 0.5);
    EXPECT_GT(followed, 1.5);
    EXPECT_GT(followed, 4 * std::abs(unedited));
}

TEST(SolverPins, PaperModePinsAreHardToo) {
    const FixtureShot s = makeFixtureShot(smallShot());
    SolveInputs in = synthInputs(s);
    in.pins = {{1003, 0, {101.125, 99.75}}, {1011, 18, {250.5, 200.25}}};
    const Solved r = solveShot(in, paperOptions());
    EXPECT_EQ(r.frames.at(1003).xy[0], cv::Point2d(101.125, 99.75));
    EXPECT_EQ(r.frames.at(1011).xy[18], cv::Point2d(250.5, 200.25));
}

TEST(SolverPins, BadPinsAreRefused) {
    const FixtureShot s = makeFixtureShot(smallShot());
    SolveInputs in = synthInputs(s);
    in.pins = {{1001, 0, {1, 1}}};  // a key frame
    EXPECT_THROW(solveShot(in, SolveOptions()), InputError);
    in.pins = {{1003, 19, {1, 1}}};  // unknown point
    EXPECT_THROW(solveShot(in, SolveOptions()), InputError);
    in.pins = {{999, 0, {1, 1}}};  // outside the shot
    EXPECT_THROW(solveShot(in, SolveOptions()), InputError);
}

TEST(SolverInit, ReSolveStartsWhereTheLastEnded) {
    const FixtureShot s = makeFixtureShot(smallShot());
    const Solved first = solveShot(synthInputs(s), paperOptions());
    SolveInputs in = synthInputs(s);
    in.init = &first;
    const Solved again = solveShot(in, paperOptions());
    for (size_t i = 0; i < again.subsequences.size(); ++i) {
        EXPECT_NEAR(again.subsequences[i].before.total, first.subsequences[i].after.total,
                    1e-9 * first.subsequences[i].after.total);
        EXPECT_LE(again.subsequences[i].after.total, first.subsequences[i].after.total * (1 + 1e-9));
    }
}

TEST(SolverDeterminism, SameResultForAnyThreadCount) {
    const FixtureShot s = makeFixtureShot(smallShot());
    const int saved = cv::getNumThreads();
    cv::setNumThreads(1);
    const std::string one = solvedToJson(solveShot(synthInputs(s), SolveOptions()), "/tmp/x/SOLVED.json").dump();
    cv::setNumThreads(4);
    const std::string four = solvedToJson(solveShot(synthInputs(s), SolveOptions()), "/tmp/x/SOLVED.json").dump();
    cv::setNumThreads(saved);
    EXPECT_EQ(one, four);
}

// A lone subsequence is solved outside solveShot's parallel loop, so its evidence, its two sequential
// passes and its starts run on the threads themselves: still the same result for any thread count.
TEST(SolverDeterminism, ALoneSubsequenceIsTheSameForAnyThreadCount) {
    const FixtureShot s = makeFixtureShot(smallShot());
    SolveOptions o;
    o.subsequence = 0;
    const int saved = cv::getNumThreads();
    cv::setNumThreads(1);
    const Solved one = solveShot(synthInputs(s), o);
    cv::setNumThreads(4);
    const Solved four = solveShot(synthInputs(s), o);
    cv::setNumThreads(saved);
    ASSERT_EQ(one.subsequences.size(), 1u);
    ASSERT_EQ(four.frames.size(), one.frames.size());
    for (const auto& [f, sf] : one.frames)
        for (size_t p = 0; p < sf.xy.size(); ++p) EXPECT_EQ(four.frames.at(f).xy[p], sf.xy[p]) << f << " " << p;  // bit for bit
    EXPECT_EQ(four.subsequences[0].iterations, one.subsequences[0].iterations);
    EXPECT_EQ(four.subsequences[0].after.total, one.subsequences[0].after.total);
}

// A long subsequence: past SparseBackend::Auto's crossing, so CHOLMOD factorises it in time order.
FixtureParams longShot() {
    FixtureParams p;
    p.size = {240, 135};
    p.frames = 60;
    p.keyEvery = 59;
    p.speed = 0.3;
    return p;
}

TEST(SolverBackend, ALongSubsequenceFactorisedInTimeOrderFindsWhatEigenFinds) {
    const FixtureShot s = makeFixtureShot(longShot());
    SolveOptions eigen = paperOptions(), time = paperOptions();
    eigen.backend = SparseBackend::EigenSparse;
    ASSERT_EQ(time.backend, SparseBackend::Auto);
    const Solved a = solveShot(synthInputs(s), eigen);
    const Solved b = solveShot(synthInputs(s), time);
    // The same minimiser: the two Cholesky orders differ only by rounding, which LM's steps carry on.
    double worst = 0;
    for (const auto& [f, sf] : a.frames)
        for (size_t p = 0; p < sf.xy.size(); ++p) worst = std::max(worst, cv::norm(sf.xy[p] - b.frames.at(f).xy[p]));
    EXPECT_LT(worst, 1e-3);
    EXPECT_NEAR(b.subsequences[0].after.total, a.subsequences[0].after.total, 1e-6 * a.subsequences[0].after.total);
    EXPECT_LT(a.subsequences[0].after.total, 0.5 * a.subsequences[0].before.total);  // it did solve
}

TEST(SolverBackend, ALongSubsequenceIsTheSameForAnyThreadCount) {
    const FixtureShot s = makeFixtureShot(longShot());
    const int saved = cv::getNumThreads();
    cv::setNumThreads(1);
    const Solved one = solveShot(synthInputs(s), paperOptions());
    cv::setNumThreads(4);
    const Solved four = solveShot(synthInputs(s), paperOptions());
    cv::setNumThreads(saved);
    for (const auto& [f, sf] : one.frames) EXPECT_EQ(four.frames.at(f).xy, sf.xy) << f;  // bit for bit
    EXPECT_EQ(four.subsequences[0].iterations, one.subsequences[0].iterations);
}

TEST(SolverSubsequence, SolvesOnlyTheOneAsked) {
    const FixtureShot s = makeFixtureShot(smallShot());
    SolveOptions o;
    const Solved all = solveShot(synthInputs(s), o);
    o.subsequence = 1;
    const Solved one = solveShot(synthInputs(s), o);
    ASSERT_EQ(one.subsequences.size(), 1u);
    EXPECT_EQ(one.subsequences[0].firstKey, 1009);
    EXPECT_EQ(one.frames.begin()->first, 1009);
    EXPECT_EQ(one.frames.rbegin()->first, 1017);
    for (const auto& [f, sf] : one.frames) EXPECT_EQ(sf.xy, all.frames.at(f).xy);  // independent subsequences
    o.subsequence = 2;
    EXPECT_THROW(solveShot(synthInputs(s), o), InputError);
}

TEST(SolvedFile, RoundTripsThroughJsonAndSchema) {
    const FixtureShot s = makeFixtureShot(smallShot());
    SolveInputs in = synthInputs(s);
    in.pins = {{1005, 3, {150.5, 120.25}}};
    Solved r = solveShot(in, SolveOptions());
    std::string dir = ::testing::TempDir();
    if (!dir.empty() && dir.back() == '/') dir.pop_back();
    dir += "/ccap_solved_rt";
    ensureDirectory(dir);
    r.shotPath = dir + "/shot/SHOT.json";
    r.centresPath = dir + "/CENTERS.json";
    r.fieldsDir = dir + "/fields";
    const std::string path = dir + "/out/SOLVED.json";
    ensureDirectory(dir + "/out");
    writeSolvedFile(path, r);
    const Solved back = readSolvedFile(path);
    EXPECT_EQ(back.shotPath, r.shotPath);
    EXPECT_EQ(back.centresPath, r.centresPath);
    EXPECT_EQ(back.fieldsDir, r.fieldsDir);
    EXPECT_TRUE(back.pinsPath.empty());
    ASSERT_EQ(back.frames.size(), r.frames.size());
    for (const auto& [f, sf] : r.frames) {
        EXPECT_EQ(back.frames.at(f).xy, sf.xy);  // doubles round-trip exactly
        EXPECT_EQ(back.frames.at(f).state, sf.state);
    }
    EXPECT_EQ(back.frames.at(1005).state[3], PointState::Pin);
    ASSERT_EQ(back.subsequences.size(), r.subsequences.size());
    EXPECT_EQ(back.subsequences[0].after.total, r.subsequences[0].after.total);
    EXPECT_EQ(back.subsequences[0].stages.size(), r.subsequences[0].stages.size());
    EXPECT_EQ(solvedToJson(back, path).dump(), solvedToJson(r, path).dump());
    // Wall time lives in the sidecar only.
    EXPECT_EQ(readFileText(path).find("seconds"), std::string::npos);
    EXPECT_EQ(timingSidecarPath(path), dir + "/out/SOLVED.timing.json");
}

TEST(SolverMeasure, DISABLED_SynthTable) {
    FixtureParams prm;
    prm.speed = envOr("CCAP_SPEED", 1.0);
    prm.centreNoise = envOr("CCAP_NOISE", 0.0);
    prm.keyEvery = static_cast<int>(envOr("CCAP_KEYS", 8));
    const FixtureShot s = makeFixtureShot(prm);
    if (std::getenv("CCAP_DUMP")) {
        cv::imwrite("/tmp/solve/plate.png", s.plates.at(1005));
        cv::Mat f;
        s.fields.at(1005).convertTo(f, CV_8U, 4);
        cv::imwrite("/tmp/solve/field.png", f);
    }
    report("linear", stats(pointErrors(s, linearPositions(s.shot))));
    auto run = [&](const char* name, const SolveOptions& o) {
        const auto t0 = std::chrono::steady_clock::now();
        const Solved r = solveShot(synthInputs(s), o);
        const double sec = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        report(name, stats(pointErrors(s, solvedPositions(r))), sec);
        if (std::getenv("CCAP_PERPOINT")) {
            std::vector<double> per(19, 0.0);
            int n = 0;
            for (const auto& [f, sf] : r.frames) {
                if (s.shot.isKey(f)) continue;
                ++n;
                for (int i = 0; i < 19; ++i) per[i] += cv::norm(sf.xy[i] - s.truth.at(f)[i]);
            }
            std::printf("   per point:");
            for (int i = 0; i < 19; ++i) std::printf(" %d:%.1f", i, per[i] / n);
            std::printf("\n");
        }
        for (const auto& sub : r.subsequences) {
            std::printf("   sub %d:", sub.index);
            for (const auto& st : sub.stages) std::printf(" [%s %d %s]", st.name.c_str(), st.iterations, st.termination.c_str());
            std::printf(" E %.0f -> %.0f\n", sub.before.total, sub.after.total);
        }
    };
    run("paper", paperOptions());
    if (!std::getenv("CCAP_SKIP")) run("improved", SolveOptions());
    SolveOptions w = SolveOptions();

    w.weights.length = envOr("CCAP_WL", 8);
    w.weights.curvature = envOr("CCAP_WC", 9);
    w.weights.area = envOr("CCAP_WA", 3);
    w.weights.edge = envOr("CCAP_WE", 4);
    w.weights.region = envOr("CCAP_IWR", w.weights.region);
    w.edgeSamples = static_cast<int>(envOr("CCAP_T", 5));
    w.edgeLossScale = envOr("CCAP_EL", 4);
    w.regionLossScale = envOr("CCAP_RL", 12);
    w.centreStart = envOr("CCAP_CS", 1) > 0;
    w.localCurvature = envOr("CCAP_LC", 1) > 0;
    w.sequentialStart = envOr("CCAP_SEQ", 1) > 0;
    w.appearanceWeight = envOr("CCAP_AW", 1);
    w.appearanceRobust = envOr("CCAP_AR", 0.15);
    w.weights.velocity = envOr("CCAP_IWV", 4);
    if (const char* sg = std::getenv("CCAP_SIGMAS")) {
        w.blurSigmas.clear();
        for (std::string t = sg; !t.empty();) {
            const size_t c = t.find(',');
            w.blurSigmas.push_back(std::atof(t.substr(0, c).c_str()));
            t = c == std::string::npos ? "" : t.substr(c + 1);
        }
    }
    run("improved env", w);
    {
        // Diagnostics: the field at the true segments, and a solve started from the truth.
        double sum = 0;
        int n = 0;
        for (const auto& [f, xy] : s.truth) {
            if (s.shot.isKey(f)) continue;
            DistanceSampler d(s.fields.at(f), FieldInterpolation::Paper);
            for (const auto& seg : s.shot.rig.segments()) {
                sum += segmentDistance(d, xy[seg.a], xy[seg.b], 5) / 5;
                ++n;
            }
        }
        std::printf("mean D on true segments %.2f\n", sum / n);
        Solved truthInit;
        for (const auto& [f, xy] : s.truth) truthInit.frames[f].xy = xy;
        SolveInputs in = synthInputs(s);
        in.init = &truthInit;
        const Solved r = solveShot(in, paperOptions());
        report("paper from truth", stats(pointErrors(s, solvedPositions(r))));
        SolveOptions cw = w;
        const Solved r2 = solveShot(in, cw);
        report("improved env from truth", stats(pointErrors(s, solvedPositions(r2))));
    }
}

// Measurement on a shot written by ccap-synth + ccap-label + ccap-pretrack (CCAP_DIR holds SHOT.json,
// CENTERS.json, fields/, groundtruth.json). Options from the environment, as in SynthTable.
TEST(SolverMeasure, DISABLED_DiskShot) {
    const char* dirEnv = std::getenv("CCAP_DIR");
    if (!dirEnv) GTEST_SKIP();
    const std::string dir = dirEnv;
    const Shot shot = readShotFile(dir + "/SHOT.json");
    Centres centres = readCentresFile(dir + "/CENTERS.json", shot);
    const GroundTruth gt = readGroundTruthFile(dir + "/groundtruth.json");
    if (std::getenv("CCAP_TRUE_CENTRES"))
        for (auto& [f, cs] : centres.frames)
            for (size_t j = 0; j < cs.size(); ++j) cs[j].xy = gt.at(f).centres[j];
    PlateSequence plates(shot.plates, shot.firstFrame, shot.lastFrame, shot.colorSpace);
    SolveInputs in;
    in.shot = &shot;
    in.centres = &centres;
    in.fields = [&](int f) { return readDistanceField(distanceFieldPath(dir + "/fields", f), shot.imageSize); };
    in.plates = [&](int f) { return plates.readWorking(f); };
    SolveOptions w = std::getenv("CCAP_PAPER") ? paperOptions() : SolveOptions();
    w.weights.length = envOr("CCAP_WL", 8);
    w.weights.curvature = envOr("CCAP_WC", 9);
    w.weights.area = envOr("CCAP_WA", 3);
    w.weights.edge = envOr("CCAP_WE", 4);
    if (std::getenv("CCAP_PAPER")) w.weights.region = envOr("CCAP_WR", 32);
    if (!std::getenv("CCAP_PAPER")) {
        w.weights.region = envOr("CCAP_IWR", w.weights.region);
        w.sequentialMaxIterations = static_cast<int>(envOr("CCAP_SMI", w.sequentialMaxIterations));
        w.edgeLossScale = envOr("CCAP_EL", w.edgeLossScale);
        w.regionLossScale = envOr("CCAP_RL", w.regionLossScale);
        w.centreStart = envOr("CCAP_CS", w.centreStart) > 0;
        w.localCurvature = envOr("CCAP_LC", 1) > 0;
        w.sequentialStart = envOr("CCAP_SEQ", 1) > 0;
        w.appearanceWeight = envOr("CCAP_AW", w.appearanceWeight);
        w.appearanceRobust = envOr("CCAP_AR", w.appearanceRobust);
        w.appearanceSamples = static_cast<int>(envOr("CCAP_AS", w.appearanceSamples));
        w.weights.velocity = envOr("CCAP_IWV", w.weights.velocity);
        w.velocityLossScale = envOr("CCAP_VL", w.velocityLossScale);
        w.confidenceWeights = envOr("CCAP_CONF", w.confidenceWeights) > 0;
        w.shapeWeight = envOr("CCAP_SW", w.shapeWeight);
        w.shapeLossScale = envOr("CCAP_SL", w.shapeLossScale);
    }
    auto parseList = [](const char* sg, std::vector<double>& out) {
        out.clear();
        for (std::string t = sg; !t.empty();) {
            const size_t c = t.find(',');
            out.push_back(std::atof(t.substr(0, c).c_str()));
            t = c == std::string::npos ? "" : t.substr(c + 1);
        }
    };
    if (const char* sg = std::getenv("CCAP_SIGMAS")) parseList(sg, w.blurSigmas);
    if (const char* sg = std::getenv("CCAP_SEQSIGMAS")) parseList(sg, w.sequentialSigmas);
    const auto t0 = std::chrono::steady_clock::now();
    const Solved r = solveShot(in, w);
    const double sec = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    std::vector<double> e, lin;
    std::vector<double> perPart(static_cast<size_t>(shot.rig.numParts()), 0.0);
    std::vector<int> perPartN(perPart.size(), 0);
    for (const auto& [f, sf] : r.frames) {
        if (shot.isKey(f)) continue;
        const Positions& t = gt.at(f).points;
        const Positions li = shot.interpolate(f);
        for (size_t i = 0; i < t.size(); ++i) {
            e.push_back(cv::norm(sf.xy[i] - t[i]));
            lin.push_back(cv::norm(li[i] - t[i]));
        }
        for (int j = 0; j < shot.rig.numParts(); ++j)
            for (int p : shot.rig.parts()[static_cast<size_t>(j)].points) {
                perPart[static_cast<size_t>(j)] += cv::norm(sf.xy[p] - t[p]);
                ++perPartN[static_cast<size_t>(j)];
            }
    }
    report("linear", stats(lin));
    report(std::getenv("CCAP_PAPER") ? "paper" : "improved", stats(e), sec);
    std::printf("   per part:");
    for (size_t j = 0; j < perPart.size(); ++j)
        std::printf(" %s:%.1f", shot.rig.parts()[j].name.c_str(), perPart[j] / std::max(1, perPartN[j]));
    std::printf("\n");
    for (const auto& sub : r.subsequences) {
        std::printf("   sub %d:", sub.index);
        for (const auto& st : sub.stages) std::printf(" [%s %d %s]", st.name.c_str(), st.iterations, st.termination.c_str());
        std::printf("\n");
    }
    if (const char* out = std::getenv("CCAP_OUT")) {
        Solved copy = r;
        copy.shotPath = dir + "/SHOT.json";
        writeSolvedFile(out, copy);
    }
}

TEST(SolverStarts, TheFlowStartHoldsAPartWhoseCentresWereFoundOnALookAlike) {
    FixtureParams p = smallShot();
    p.speed = 1.0;
    p.clutter = false;
    FixtureShot s = makeFixtureShot(p);
    const int part = 3;  // the forearm: a look-alike drawn 25 px off, where its pretracked centres sit
    const cv::Point2d offset(15, -20);
    for (auto& [f, img] : s.plates) {
        std::vector<cv::Point> poly;
        for (int q : s.shot.rig.parts()[part].points) poly.push_back(s.truth.at(f)[static_cast<size_t>(q)]);
        cv::Mat mask = cv::Mat::zeros(img.size(), CV_8U);
        cv::fillPoly(mask, std::vector<std::vector<cv::Point>>{poly}, 255);
        cv::dilate(mask, mask, cv::Mat(), cv::Point(-1, -1), 3);
        const cv::Mat shift = (cv::Mat_<double>(2, 3) << 1, 0, offset.x, 0, 1, offset.y);
        cv::Mat movedImg, movedMask;
        cv::warpAffine(img, movedImg, shift, img.size());
        cv::warpAffine(mask, movedMask, shift, img.size());
        movedImg.copyTo(img, movedMask);
        s.fields[f] = synthField(img);
    }
    for (auto& [f, cs] : s.centres.frames) {
        if (s.shot.isKey(f)) continue;
        cs[part].xy += offset;
        cs[part].pretracked = cs[part].xy;
        cs[part].confidence = 1.0;
    }
    auto partError = [&](const SolveOptions& o) {
        const std::map<int, Positions> got = solvedPositions(solveShot(synthInputs(s), o));
        double e = 0;
        int n = 0;
        for (const auto& [f, xy] : got) {
            if (s.shot.isKey(f)) continue;
            for (int q : s.shot.rig.parts()[part].points) {
                e += cv::norm(xy[static_cast<size_t>(q)] - s.truth.at(f)[static_cast<size_t>(q)]);
                ++n;
            }
        }
        return e / n;
    };
    SolveOptions before;
    before.flowStart = false;
    before.pickWithoutCentres = false;
    const double old = partError(before), now = partError(SolveOptions());
    std::printf("forearm with look-alike centres: two starts, whole energy %.2f px; three starts, picked without centres %.2f px\n", old, now);
    EXPECT_LT(now, 2.5);
    EXPECT_LT(now, 0.5 * old);
}

// The evidence is what a person reads to know where to look: a part pinned off its drawing must be
// flagged on that frame (its outline leaves the ink, its vertex mean leaves its centre), and a clean
// solve of a drawn shot flags nothing.
TEST(SolverEvidence, APartPinnedOffItsDrawingIsFlaggedAndACleanSolveIsNot) {
    const FixtureShot s = makeFixtureShot(smallShot());
    const Solved clean = solveShot(synthInputs(s), SolveOptions());
    const int parts = s.shot.rig.numParts();
    for (const auto& [f, sf] : clean.frames) {
        if (s.shot.isKey(f)) {
            EXPECT_TRUE(sf.evidence.empty()) << "key " << f;
            continue;
        }
        ASSERT_EQ(static_cast<int>(sf.evidence.size()), parts) << "frame " << f;
        for (int j = 0; j < parts; ++j) {
            const PartEvidence& e = sf.evidence[static_cast<size_t>(j)];
            EXPECT_FALSE(e.flagged) << "frame " << f << " part " << j << " edge " << e.edge << " centre " << e.centre;
            EXPECT_GT(e.edge, 0.6) << "frame " << f << " part " << j;  // 0.71-1.0 measured
            EXPECT_GE(e.centre, 0.0);
        }
    }
    SolveInputs in = synthInputs(s);
    const int frame = 1004, forearm = 3;
    for (int p : {15, 16}) in.pins.push_back({frame, p, clean.frames.at(frame).xy[static_cast<size_t>(p)] + cv::Point2d(30, 25)});
    const Solved pinned = solveShot(in, SolveOptions());
    const PartEvidence& off = pinned.frames.at(frame).evidence[forearm];
    std::printf("forearm pinned off: edge %.2f centre %.1f px (clean: edge %.2f centre %.1f)\n", off.edge, off.centre,
                clean.frames.at(frame).evidence[forearm].edge, clean.frames.at(frame).evidence[forearm].centre);
    EXPECT_TRUE(off.flagged);
    EXPECT_LT(off.edge, clean.frames.at(frame).evidence[forearm].edge - 0.2);
    EXPECT_GT(off.centre, 8.0);
    for (int f = 1009; f <= 1016; ++f) {  // the other subsequence is not touched
        if (s.shot.isKey(f)) continue;
        for (int j = 0; j < parts; ++j) EXPECT_FALSE(pinned.frames.at(f).evidence[static_cast<size_t>(j)].flagged) << f;
    }
    // A paper-mode solve reports no evidence (it is the paper's method, unchanged).
    EXPECT_TRUE(solveShot(synthInputs(s), paperOptions()).frames.at(frame).evidence.empty());
}

TEST(SolvedFile, EvidenceOutOfRangeIsRefusedWithItsPointer) {
    std::string dir = ::testing::TempDir();
    if (!dir.empty() && dir.back() == '/') dir.pop_back();
    const std::string path = dir + "/ccap_solved_evidence.json";
    auto write = [&](const std::string& evidence) {
        std::FILE* f = std::fopen(path.c_str(), "wb");
        ASSERT_NE(f, nullptr);
        std::fprintf(f, "{\"ccap\": \"solved\", \"version\": 1, \"shot\": \"SHOT.json\", \"options\": {}, \"subsequences\": [], "
                        "\"frames\": {\"1004\": {\"xy\": [[1, 2]], \"state\": [\"solved\"], \"evidence\": %s}}}", evidence.c_str());
        std::fclose(f);
    };
    write("[{\"edge\": 0.5, \"centre\": 3.25, \"flow\": -1, \"flagged\": true}]");
    const Solved ok = readSolvedFile(path);
    ASSERT_EQ(ok.frames.at(1004).evidence.size(), 1u);
    EXPECT_EQ(ok.frames.at(1004).evidence[0].centre, 3.25);
    EXPECT_TRUE(ok.frames.at(1004).evidence[0].flagged);
    write("[{\"edge\": 1.5, \"centre\": 3.25, \"flow\": -1, \"flagged\": true}]");
    try {
        readSolvedFile(path);
        ADD_FAILURE() << "accepted an edge share of 1.5";
    } catch (const InputError& e) {
        EXPECT_NE(std::string(e.what()).find("/frames/1004/evidence/0/edge"), std::string::npos) << e.what();
    }
    write("[{\"edge\": 0.5, \"centre\": 3.25, \"flow\": -1}]");
    EXPECT_THROW(readSolvedFile(path), InputError);
    std::remove(path.c_str());
}

// The library side of a failed minimisation: an energy that overflows a double at the start (absurd
// weights) leaves Ceres nothing to minimise, and the stage says FAILURE instead of passing for a result.
TEST(Solver, MinimisationThatCannotStartIsReportedAsFailure) {
    FixtureParams p = smallShot();
    p.frames = 9;
    const FixtureShot s = makeFixtureShot(p);
    SolveOptions o;
    o.weights = {1e308, 1e308, 1e308, 1e308, 1e308, 1e308};  // as ccap-solve --weights sets them
    const Solved r = solveShot(synthInputs(s), o);
    ASSERT_FALSE(r.subsequences.empty());
    for (const auto& sub : r.subsequences) {
        const bool failed = std::any_of(sub.stages.begin(), sub.stages.end(),
                                        [](const StageReport& st) { return st.termination == "FAILURE"; });
        EXPECT_TRUE(failed) << sub.index;
    }
    // The same shot with the default weights converges: the failure is the weights', not the shot's.
    for (const auto& sub : solveShot(synthInputs(s), SolveOptions()).subsequences)
        for (const auto& st : sub.stages) EXPECT_NE(st.termination, "FAILURE") << sub.index << " " << st.name;
}

TEST(SolveOptions, EchoKeepsTheNamesAndOrderSolvedJsonHasAlwaysHad) {
    // SOLVED.json's "options" is a product surface (docs/formats/solved.md): the table must write exactly
    // these keys in this order, each only where it takes part.
    auto keysOf = [](const SolveOptions& o) {
        std::vector<std::string> keys;
        const Json echo = o.toJson();
        for (const auto& [k, v] : echo.items()) keys.push_back(k);
        return keys;
    };
    const std::vector<std::string> improved = {
        "energy", "weights", "edgeSamples", "interpolation", "outsidePenalty", "maxIterations", "functionTolerance",
        "parameterTolerance", "gradientTolerance", "sparseBackend", "centreStart", "blurSigmas", "edgeLossScale",
        "regionLossScale", "velocityLossScale", "confidenceWeights", "localCurvature", "velocityWeight",
        "regionWeight", "sequentialStart", "sequentialSigmas", "sequentialMaxIterations", "appearanceWeight",
        "appearanceRobust", "appearanceSamples", "shapeWeight", "shapeLossScale", "flowWeight", "flowLossScale",
        "flowLoopTolerance", "flowCheckCentres", "flowCheckTolerance", "flowStart", "lucasKanadeTracks", "pickWithoutCentres",
        "flagCentreDistance", "flagEdgeShare", "edgeFromKeys", "keyLineNear", "keyLineFar"};
    // The track term's options follow (on by default), only where it is on; then the flow's level (session 22).
    std::vector<std::string> withTrack = improved;
    for (const char* k : {"trackWeight", "trackLossScale", "trackRoundTripTolerance", "trackAgreeTolerance",
                          "trackDeadZone", "trackLookTolerance", "trackLookSide", "trackSeenOnKey", "trackAlongRatio",
                          "trackZoneBySpread", "flowFinestLevel"})
        withTrack.push_back(k);
    EXPECT_EQ(keysOf(SolveOptions()), withTrack);
    SolveOptions untracked;
    untracked.trackWeight = 0;
    std::vector<std::string> withFlow = improved;
    withFlow.push_back("flowFinestLevel");
    EXPECT_EQ(keysOf(untracked), withFlow);
    SolveOptions noFlow;
    noFlow.flowWeight = 0;
    const std::vector<std::string> noFlowKeys = keysOf(noFlow);
    EXPECT_EQ(std::count(noFlowKeys.begin(), noFlowKeys.end(), "flowFinestLevel"), 0);
    // The weights improved mode solves with, in the group and again as velocityWeight / regionWeight.
    EXPECT_EQ(SolveOptions().toJson()["weights"].dump(),
              R"({"length":8.0,"curvature":9.0,"area":3.0,"velocity":1.0,"edge":4.0,"region":64.0})");
    EXPECT_EQ(SolveOptions().toJson()["velocityWeight"], 1.0);
    EXPECT_EQ(SolveOptions().toJson()["regionWeight"], 64.0);
    const Json paper = paperOptions().toJson();
    EXPECT_EQ(paper.size(), 10u);
    EXPECT_EQ(paper["energy"], "paper");
    EXPECT_EQ(paper["sparseBackend"], "auto");

    SolveOptions o;
    o.flowWeight = 0;
    o.edgeFromKeys = false;
    o.subsequence = 2;
    const Json j = o.toJson();
    for (const char* gone : {"flowLossScale", "flowLoopTolerance", "flowCheckCentres", "flowCheckTolerance",
                             "flowStart", "keyLineNear", "keyLineFar"})
        EXPECT_FALSE(j.contains(gone)) << gone;
    EXPECT_EQ(j["subsequence"], 2);
    o.flowWeight = 50;
    o.flowCheckCentres = false;
    EXPECT_TRUE(o.toJson().contains("flowStart"));
    EXPECT_FALSE(o.toJson().contains("flowCheckTolerance"));
}

TEST(SolveOptions, EveryRecordedOptionCanBeSetByItsNameAndReadBack) {
    SolveOptions o;
    const Json before = o.toJson();
    for (const auto& [name, value] : before.items()) {
        if (name == "weights") continue;  // a group: --weights sets it
        if (value.is_boolean()) {
            o.set(name, value.get<bool>() ? "false" : "true");
            EXPECT_EQ(o.toJson().value(name, value), !value.get<bool>()) << name;
            o.set(name, value.get<bool>() ? "1" : "0");
        } else if (value.is_array()) {
            o.set(name, "6,3,1.5");
            EXPECT_EQ(o.toJson()[name], Json::array({6.0, 3.0, 1.5})) << name;
        } else if (value.is_string()) {
            EXPECT_NO_THROW(o.set(name, value.get<std::string>())) << name;
            EXPECT_THROW(o.set(name, "nonsense"), InputError) << name;
        } else {
            const double v = value.get<double>() * 2 + 3;
            o.set(name, Json(v).dump());  // shortest text that reads back as v
            EXPECT_DOUBLE_EQ(o.toJson()[name].get<double>(), v) << name;
        }
    }
    // read() is toJson()'s inverse, from any starting options.
    SolveOptions back = paperOptions();
    back.read(o.toJson(), "SOLVED.json", "/options");
    EXPECT_EQ(back.toJson(), o.toJson());

    EXPECT_THROW(o.set("blurSigmas", "4,x"), InputError);
    EXPECT_THROW(o.set("blurSigmas", "4,-1"), InputError);
    EXPECT_THROW(o.set("maxIterations", "0"), InputError);
    EXPECT_THROW(o.set("edgeSamples", "2.5"), InputError);
    EXPECT_THROW(o.set("centreStart", "maybe"), InputError);
    try {
        o.set("noSuchOption", "1");
        ADD_FAILURE() << "an unknown name was taken";
    } catch (const InputError& e) {
        EXPECT_EQ(e.where(), "--set");
        EXPECT_NE(e.message().find("flagEdgeShare"), std::string::npos) << e.message();  // lists the names
    }
    try {
        back.read(Json::parse(R"({"weights": {"edge": "four"}})"), "SOLVED.json", "/options");
        ADD_FAILURE() << "a string weight was taken";
    } catch (const InputError& e) {
        EXPECT_EQ(e.file(), "SOLVED.json");
        EXPECT_EQ(e.where(), "/options/weights/edge");
    }
}

TEST(SolveOptions, AnOlderRecordReadsAsThatSolveRan) {
    // Before 81d5fbe no track term: no track keys. Session 16's --track-weight 100: no seen check, no metric.
    Json old = SolveOptions().toJson();
    for (const char* k : {"trackWeight", "trackLossScale", "trackRoundTripTolerance", "trackAgreeTolerance",
                          "trackDeadZone", "trackLookTolerance", "trackLookSide", "trackSeenOnKey", "trackAlongRatio",
                          "trackZoneBySpread"})
        old.erase(k);
    SolveOptions a;
    a.read(old, "SOLVED.json", "/options");
    EXPECT_EQ(a.trackWeight, 0.0);
    SolveOptions session16;
    session16.trackLossScale = 2;
    Json tracked = session16.toJson();
    tracked.erase("trackSeenOnKey");
    tracked.erase("trackAlongRatio");
    tracked.erase("trackZoneBySpread");
    SolveOptions b;
    b.read(tracked, "SOLVED.json", "/options");
    EXPECT_EQ(b.trackWeight, 100.0);
    EXPECT_EQ(b.trackLossScale, 2.0);
    EXPECT_FALSE(b.trackSeenOnKey);
    EXPECT_EQ(b.trackAlongRatio, 0.0);
    EXPECT_FALSE(b.trackZoneBySpread);
    // Session 17 to 21: the fixed dead zone.
    Json fixedZone = SolveOptions().toJson();
    fixedZone.erase("trackZoneBySpread");
    fixedZone.erase("flowFinestLevel");
    SolveOptions c;
    c.read(fixedZone, "SOLVED.json", "/options");
    EXPECT_FALSE(c.trackZoneBySpread);
    EXPECT_TRUE(c.trackSeenOnKey);
    EXPECT_TRUE(SolveOptions().trackZoneBySpread);
    // Before session 22 the dense flow was made at DIS's level 1 whatever the plate size.
    EXPECT_EQ(c.flowFinestLevel, 1);
    EXPECT_EQ(SolveOptions().flowFinestLevel, 0);
}

// One set of weights: improved mode's defaults differ from the paper's in wV and wR only.
TEST(SolveOptions, EachModeHasItsWeightsInOnePlace) {
    auto asList = [](const EnergyWeights& w) {
        return std::vector<double>{w.length, w.curvature, w.area, w.velocity, w.edge, w.region};
    };
    EXPECT_EQ(asList(SolveOptions().weights), (std::vector<double>{8, 9, 3, 1, 4, 64}));
    EXPECT_EQ(asList(paperOptions().weights), (std::vector<double>{8, 9, 3, 4, 4, 32}));
    EXPECT_EQ(asList(EnergyWeights()), asList(paperOptions().weights));  // Eq. 1's weights are the paper's

    // A record written before the weights were one place: the group held the paper's wV and wR, which
    // improved mode did not use; velocityWeight / regionWeight held the ones it solved with.
    Json old = SolveOptions().toJson();
    old["weights"]["velocity"] = 4.0;
    old["weights"]["region"] = 32.0;
    SolveOptions back = paperOptions();
    back.read(old, "SOLVED.json", "/options");
    EXPECT_EQ(back.mode, EnergyMode::Improved);
    EXPECT_EQ(asList(back.weights), (std::vector<double>{8, 9, 3, 1, 4, 64}));
    EXPECT_EQ(back.toJson(), SolveOptions().toJson());

    // Both modes' records round-trip, other weights included.
    SolveOptions improved;
    improved.weights = {7, 6, 5, 2.5, 3, 50};
    SolveOptions improvedBack = paperOptions();
    improvedBack.read(improved.toJson(), "SOLVED.json", "/options");
    EXPECT_EQ(asList(improvedBack.weights), asList(improved.weights));
    EXPECT_EQ(improvedBack.toJson(), improved.toJson());
    EXPECT_EQ(improved.toJson()["velocityWeight"], 2.5);
    EXPECT_EQ(improved.toJson()["regionWeight"], 50.0);
    SolveOptions paper = paperOptions();
    paper.weights.velocity = 2;
    SolveOptions paperBack;
    paperBack.read(paper.toJson(), "SOLVED.json", "/options");
    EXPECT_EQ(asList(paperBack.weights), asList(paper.weights));
    EXPECT_EQ(paperBack.toJson(), paper.toJson());

    // --set velocityWeight / regionWeight set the same weights.
    SolveOptions set;
    set.set("velocityWeight", "3");
    set.set("regionWeight", "40");
    EXPECT_EQ(set.weights.velocity, 3.0);
    EXPECT_EQ(set.weights.region, 40.0);
    EXPECT_EQ(set.toJson()["weights"]["velocity"], 3.0);
}

TEST(SolveOptions, ModeAndInterpolationNamesParseAndNameTheOptionWhenUnknown) {
    EXPECT_EQ(parseEnergyMode("paper"), EnergyMode::Paper);
    EXPECT_EQ(energyModeName(parseEnergyMode("improved")), "improved");
    EXPECT_EQ(parseInterpolation("bicubic"), FieldInterpolation::Bicubic);
    try {
        parseInterpolation("cubic");
        ADD_FAILURE() << "an unknown interpolation was taken";
    } catch (const InputError& e) {
        EXPECT_EQ(e.file(), "option");
        EXPECT_EQ(e.where(), "--interpolation");
        EXPECT_EQ(e.message(), "unknown interpolation 'cubic' (paper, bilinear, bicubic)");
    }
    try {
        parseEnergyMode("fast");
        ADD_FAILURE() << "an unknown energy was taken";
    } catch (const InputError& e) {
        EXPECT_EQ(e.where(), "--energy");
    }
}

TEST(SolveOptions, ValidateRefusesWhatNoSingleFieldCan) {
    EXPECT_NO_THROW(SolveOptions().validate());
    EXPECT_NO_THROW(paperOptions().validate());
    SolveOptions o;
    o.keyLineNear = 5;
    o.keyLineFar = 5;
    try {
        o.validate();
        ADD_FAILURE() << "keyLineFar == keyLineNear was taken";
    } catch (const InputError& e) {
        EXPECT_EQ(e.where(), "keyLineFar");
    }
    o.edgeFromKeys = false;  // the key-line lengths then take no part
    EXPECT_NO_THROW(o.validate());
    o.flagEdgeShare = 1.5;
    EXPECT_THROW(o.validate(), InputError);
    SolveOptions p = paperOptions();
    p.flagEdgeShare = 1.5;  // improved-mode only: not the paper's business
    EXPECT_NO_THROW(p.validate());
    p.edgeSamples = 1;
    EXPECT_THROW(p.validate(), InputError);
}
