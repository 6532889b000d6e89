// Solver tests: pins, re-solve, determinism, accuracy on a synthetic shot with ground truth.
#include <gtest/gtest.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>

#include <opencv2/ccap/solver.hpp>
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
}  // namespace

TEST(SolverMeasure, DISABLED_SynthTable) {
    SynthParams prm;
    prm.speed = envOr("CCAP_SPEED", 1.0);
    prm.centreNoise = envOr("CCAP_NOISE", 0.0);
    prm.keyEvery = static_cast<int>(envOr("CCAP_KEYS", 8));
    const SynthShot s = makeSynthShot(prm);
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
    SolveOptions pb = paperOptions();
    pb.interpolation = FieldInterpolation::Bicubic;
    run("paper bicubic", pb);
    run("improved", SolveOptions());
    SolveOptions w = SolveOptions();
    w.weights.velocity = envOr("CCAP_WV", 4);
    w.weights.length = envOr("CCAP_WL", 8);
    w.weights.curvature = envOr("CCAP_WC", 9);
    w.weights.area = envOr("CCAP_WA", 3);
    w.weights.edge = envOr("CCAP_WE", 4);
    w.weights.region = envOr("CCAP_WR", 32);
    w.edgeSamples = static_cast<int>(envOr("CCAP_T", 5));
    w.edgeLossScale = envOr("CCAP_EL", 4);
    w.regionLossScale = envOr("CCAP_RL", 12);
    w.centreStart = envOr("CCAP_CS", 1) > 0;
    w.localCurvature = envOr("CCAP_LC", 1) > 0;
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
