// ccap-bench-resolve: how long ccap-edit waits for a re-solve after one added pin (issue 19 item 7,
// docs/benchmarks.md "Re-solve latency (ccap-edit)"). In process, on synthetic shots made in memory
// (ccap-synth's "sample" preset, seed 7, 12 frames: one subsequence): the distance fields as
// ccap-pretrack makes them, the pretrack's centres, a cold solveShot, then the simulated user's
// fixes one pin at a time (the worst point not yet pinned moved onto the truth, the "single"
// policy of bench/ccap_bench.cpp), each re-solved by a warm SolveSession from the last result.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <set>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <opencv2/core/utility.hpp>

#include <opencv2/ccap.hpp>
#include <opencv2/ccap/synth.hpp>

using namespace cv::ccap;

namespace {

double secondsSince(std::chrono::steady_clock::time_point t0) {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

struct Spread {
    double median = 0, min = 0, max = 0;
};
Spread spread(std::vector<double> v) {
    Spread s;
    if (v.empty()) return s;
    std::sort(v.begin(), v.end());
    const size_t n = v.size();
    s.median = n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
    s.min = v.front();
    s.max = v.back();
    return s;
}

//! Largest and mean distance (px) between two solves over every point of their intermediate frames.
std::pair<double, double> distance(const Solved& a, const Solved& b, const Shot& shot) {
    double worst = 0, sum = 0;
    int n = 0;
    for (const auto& [f, fa] : a.frames) {
        if (shot.isKey(f)) continue;
        const SolvedFrame& fb = b.frames.at(f);
        for (size_t p = 0; p < fa.xy.size(); ++p) {
            const double d = cv::norm(fa.xy[p] - fb.xy[p]);
            worst = std::max(worst, d);
            sum += d;
            ++n;
        }
    }
    return {worst, n ? sum / n : 0.0};
}

struct Row {
    cv::Size size;
    int points = 0, frames = 0;
    double setup = 0, cold = 0, coldInit = 0, prepare = 0;
    Spread exact, fast, fastMax, fastMean;
    double errorBefore = 0, errorAfter = 0;
};

Row measure(cv::Size size, int pins, const FastResolveParams& fastParams, bool quiet) {
    Row row;
    row.size = size;
    const auto t0 = std::chrono::steady_clock::now();
    SynthParams sp = synthPreset("sample");
    sp.width = size.width;
    sp.height = size.height;
    sp.frames = 12;
    sp.seed = 7;
    const SynthShot synth = generateShot(sp);
    const Shot shot = makeShot(synth.labels(), "/memory/plates/shot.####.png", size);
    row.points = shot.rig.numPoints();
    row.frames = shot.numFrames();
    std::vector<cv::Mat> fields(synth.plates.size());
    cv::parallel_for_(cv::Range(0, static_cast<int>(fields.size())), [&](const cv::Range& r) {
        for (int i = r.start; i < r.end; ++i)
            fields[static_cast<size_t>(i)] = l1DistanceField(detectEdges(synth.plates[static_cast<size_t>(i)], EdgeParams()));
    });
    const int first = shot.firstFrame;
    const FieldLoader fieldOf = [&](int f) { return fields.at(static_cast<size_t>(f - first)); };
    const FieldLoader plateOf = [&](int f) { return synth.plates.at(static_cast<size_t>(f - first)); };
    const Centres centres = pretrackShot(shot, plateOf, PretrackParams());
    row.setup = secondsSince(t0);

    const SolveOptions options;
    SolveInputs in;
    in.shot = &shot;
    in.centres = &centres;
    in.fields = fieldOf;
    in.plates = plateOf;
    auto t = std::chrono::steady_clock::now();
    Solved current = solveShot(in, options);
    row.cold = secondsSince(t);

    auto truth = [&](int f, int p) { return synth.truth.at(f).points[static_cast<size_t>(p)]; };
    Solved truthSolved;  // the truth as a solve, for distance()
    for (int f = shot.firstFrame; f <= shot.lastFrame; ++f) truthSolved.frames[f].xy = synth.truth.at(f).points;
    auto meanError = [&](const Solved& s) { return distance(s, truthSolved, shot).second; };
    row.errorBefore = meanError(current);

    const cv::Ptr<SolveSession> session = SolveSession::create(shot, fieldOf, plateOf, options);
    session->setCentres(&centres);
    t = std::chrono::steady_clock::now();
    session->prepare(0);
    row.prepare = secondsSince(t);

    std::vector<Pin> placed;
    std::set<std::pair<int, int>> pinned;
    std::vector<double> exact, fast, fastMax, fastMean;
    for (int k = 0; k < pins; ++k) {
        // The simulated user's next fix: the worst point not pinned yet, onto the truth.
        double worst = -1;
        Pin pin;
        for (const auto& [f, sf] : current.frames) {
            if (shot.isKey(f)) continue;
            for (int p = 0; p < shot.rig.numPoints(); ++p) {
                const double e = cv::norm(sf.xy[static_cast<size_t>(p)] - truth(f, p));
                if (!pinned.count({f, p}) && e > worst) {
                    worst = e;
                    pin = {f, p, truth(f, p)};
                }
            }
        }
        placed.push_back(pin);
        pinned.insert({pin.frame, pin.point});
        if (k == 0) {
            // What `ccap-solve --pins --init` costs for the same pin (less reading files): cold, with init.
            SolveInputs again = in;
            again.pins = placed;
            again.init = &current;
            t = std::chrono::steady_clock::now();
            solveShot(again, options);
            row.coldInit = secondsSince(t);
        }
        // The fast path the editor shows first, then the exact one it saves, both from the same start.
        t = std::chrono::steady_clock::now();
        const Solved quick = session->resolveFast(0, placed, current, {}, fastParams);
        fast.push_back(secondsSince(t));
        t = std::chrono::steady_clock::now();
        Solved next = session->resolve(0, placed, &current);
        exact.push_back(secondsSince(t));
        const auto [far, mean] = distance(quick, next, shot);
        fastMax.push_back(far);
        fastMean.push_back(mean);
        if (!quiet)
            std::fprintf(stderr,
                         "%dx%d pin %d (frame %d point %d, %.1f px off): exact %.3f s %d iterations, fast %.3f s %d "
                         "iterations, fast - exact max %.2f mean %.3f px\n",
                         size.width, size.height, k + 1, pin.frame, pin.point, worst, exact.back(),
                         next.subsequences[0].iterations, fast.back(), quick.subsequences[0].iterations, far, mean);
        current = std::move(next);
    }
    row.exact = spread(exact);
    row.fast = spread(fast);
    row.fastMax = spread(fastMax);
    row.fastMean = spread(fastMean);
    row.errorAfter = meanError(current);
    return row;
}

std::string fmt(double v, int decimals) {
    char buf[64];
    std::snprintf(buf, sizeof buf, "%.*f", decimals, v);
    return buf;
}

}  // namespace

int main(int argc, char** argv) {
    CLI::App app("Re-solve latency after one added pin (SolveSession), against a cold solveShot, on synthetic "
                 "12-frame shots (docs/benchmarks.md).",
                 "ccap-bench-resolve");
    std::vector<std::string> sizes = {"960x540", "1920x1080"};
    int pins = 10;
    bool quiet = false;
    app.add_option("--sizes", sizes, "Plate sizes WxH")->delimiter(',');
    app.add_option("--pins", pins, "Pins added one at a time (each one re-solve)")->check(CLI::Range(1, 100));
    app.add_flag("-q,--quiet", quiet, "No line per pin on stderr");
    FastResolveParams fastParams;
    app.add_option("--fast-radius", fastParams.frameRadius, "resolveFast: frames each side of the pin that move")
        ->capture_default_str();
    app.add_option("--fast-iterations", fastParams.maxIterations, "resolveFast: LM iterations at most")->capture_default_str();
    app.add_option("--fast-tolerance", fastParams.functionTolerance, "resolveFast: function tolerance")->capture_default_str();
    CLI11_PARSE(app, argc, argv);

    std::vector<Row> rows;
    for (const std::string& s : sizes) {
        int w = 0, h = 0;
        if (std::sscanf(s.c_str(), "%dx%d", &w, &h) != 2 || w <= 0 || h <= 0) {
            std::fprintf(stderr, "ccap-bench-resolve: --sizes: '%s' is not WxH\n", s.c_str());
            return 2;
        }
        rows.push_back(measure({w, h}, pins, fastParams, quiet));
    }
    std::printf("Latency in s, median (min-max) over %d pins; fast radius %d, %d iterations, tolerance %g.\n\n", pins,
                fastParams.frameRadius, fastParams.maxIterations, fastParams.functionTolerance);
    std::printf("| plates | points x frames | cold solveShot | cold solveShot --init, 1 pin | prepare | exact resolve | "
                "exact / cold | fast resolveFast | fast / cold | fast - exact, max px | fast - exact, mean px | "
                "mean error px, start -> %d pins |\n",
                pins);
    std::printf("|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    auto range = [](const Spread& s, int d) { return fmt(s.median, d) + " (" + fmt(s.min, d) + "-" + fmt(s.max, d) + ")"; };
    for (const Row& r : rows)
        std::printf("| %dx%d | %d x %d | %s | %s | %s | **%s** | %s | **%s** | %s | %s | %s | %s -> %s |\n", r.size.width,
                    r.size.height, r.points, r.frames, fmt(r.cold, 2).c_str(), fmt(r.coldInit, 2).c_str(),
                    fmt(r.prepare, 2).c_str(), range(r.exact, 3).c_str(), fmt(r.exact.median / r.cold, 3).c_str(),
                    range(r.fast, 3).c_str(), fmt(r.fast.median / r.cold, 3).c_str(), range(r.fastMax, 2).c_str(),
                    range(r.fastMean, 3).c_str(), fmt(r.errorBefore, 2).c_str(), fmt(r.errorAfter, 2).c_str());
    return 0;
}
