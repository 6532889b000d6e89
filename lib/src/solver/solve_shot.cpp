// The driver of the solve (paper 2.2.2-2.2.3): one subsequence from its evidence in either mode, the
// checks of the inputs, and solveShot over every subsequence in parallel.
#include <opencv2/ccap/solver.hpp>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <exception>
#include <memory>
#include <set>

#include <opencv2/ccap/error.hpp>

#include "solver/solve_internal.hpp"
#include "solver/evidence.hpp"
#include "solver/improved.hpp"
#include "solver/problem.hpp"
#include "solver/tasks.hpp"

namespace cv {
namespace ccap {

namespace {

// The weights of the paper's energy SOLVED.json reports (energyBefore / energyAfter): one scale for both modes.
EnergyWeights paperEnergyWeights(const SolveOptions& o) {
    return o.mode == EnergyMode::Paper ? o.weights : EnergyWeights();
}

}  // namespace

namespace detail {

SubResult solveSubsequence(const SolveInputs& in, const SolveOptions& o, SubsequenceEvidence& ev, const LocalSolve* local) {
    const auto t0 = std::chrono::steady_clock::now();
    const Shot& shot = *in.shot;
    const Subsequence& sub = ev.sub;
    const int np = shot.rig.numPoints();
    bool fromInit = false;
    Blocks blocks = startBlocks(in, sub, fromInit);
    const std::set<std::pair<int, int>> pinned = placePins(in, sub, blocks);

    SubResult res;
    SubsequenceReport& rep = res.report;
    rep.index = sub.index;
    rep.firstKey = sub.firstKey;
    rep.lastKey = sub.lastKey;
    rep.pins = static_cast<int>(pinned.size());
    StageData& data = ev.data;
    const bool improved = ev.improved;

    TermConfig paperCfg;
    paperCfg.weights = o.weights;
    paperCfg.samples = o.edgeSamples;
    paperCfg.fields = &data.fields(0, FieldInterpolation::Paper);
    TermConfig reportCfg = paperCfg;
    reportCfg.weights = paperEnergyWeights(o);
    auto evaluate = [&]() {
        BuiltProblem bp = buildProblem(shot, sub, blocks, in.centres, pinned, reportCfg);
        return termEnergies(bp, reportCfg.weights);
    };
    rep.before = evaluate();

    Window window{sub.firstKey, sub.lastKey, sub.firstKey + 1, sub.lastKey - 1};
    SolveOptions stageOptions = o;
    if (local) {
        // Frames outside [first, last] stay where init put them; two more each side hold the
        // temporal terms (velocity reaches two frames) of the frames that move.
        window.varLo = std::max(window.varLo, local->first);
        window.varHi = std::min(window.varHi, local->last);
        window.lo = std::max(sub.firstKey, window.varLo - 2);
        window.hi = std::min(sub.lastKey, window.varHi + 2);
        stageOptions.maxIterations = std::min(o.maxIterations, local->maxIterations);
        stageOptions.functionTolerance = std::max(o.functionTolerance, local->functionTolerance);
    }
    if (sub.numFrames() >= 3 && window.varLo <= window.varHi && !improved) {
        TermConfig cfg = paperCfg;
        cfg.fields = &data.fields(0, o.interpolation);
        BuiltProblem bp = buildProblem(shot, sub, blocks, in.centres, pinned, cfg, window);
        rep.stages.push_back(runStage(bp, stageOptions, "paper"));
    } else if (sub.numFrames() >= 3 && window.varLo <= window.varHi) {
        for (auto& [f, e] : solveImproved(in, sub, o, ev, pinned, paperCfg, window, stageOptions, blocks, fromInit, rep.stages))
            res.frames[f].evidence = std::move(e);
    }
    for (const StageReport& s : rep.stages) rep.iterations += s.iterations;
    rep.termination = rep.stages.empty() ? "NO_INTERMEDIATE_FRAMES" : rep.stages.back().termination;
    rep.after = evaluate();

    for (int f = sub.firstKey; f <= sub.lastKey; ++f) {
        SolvedFrame& sf = res.frames[f];
        sf.xy.resize(static_cast<size_t>(np));
        sf.state.resize(static_cast<size_t>(np));
        for (int p = 0; p < np; ++p) {
            sf.xy[static_cast<size_t>(p)] = blocks.xy(f, p);
            sf.state[static_cast<size_t>(p)] =
                !sub.isIntermediate(f) ? PointState::Key : (pinned.count({f, p}) ? PointState::Pin : PointState::Solved);
        }
    }
    rep.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return res;
}

std::vector<Subsequence> checkedSubsequences(const SolveInputs& in, const SolveOptions& options) {
    CV_Assert(in.shot && in.fields);
    options.validate();
    const Shot& shot = *in.shot;
    std::vector<Subsequence> subs = shot.subsequences();
    if (options.subsequence >= 0) {
        require(options.subsequence < static_cast<int>(subs.size()), "option", "--subsequence",
                "subsequence " + std::to_string(options.subsequence) + " does not exist (the shot has " +
                    std::to_string(subs.size()) + ")");
        subs = {subs[static_cast<size_t>(options.subsequence)]};
    }
    require(options.edgeSamples >= 2, "option", "--samples", "needs at least 2 samples per segment");
    for (const Pin& pin : in.pins) {
        require(pin.point >= 0 && pin.point < shot.rig.numPoints(), "pins", "/pins",
                "unknown point " + std::to_string(pin.point));
        require(pin.frame >= shot.firstFrame && pin.frame <= shot.lastFrame && !shot.isKey(pin.frame), "pins", "/pins",
                "frame " + std::to_string(pin.frame) + " is not an intermediate frame");
    }
    // In-memory inputs get the checks readPinsFile / readSolvedFile(path, shot) make on files, once.
    if (in.init)
        for (const auto& [f, sf] : in.init->frames)
            require(static_cast<int>(sf.xy.size()) == shot.rig.numPoints(), in.initFile, "/frames/" + std::to_string(f) + "/xy",
                    "has " + std::to_string(sf.xy.size()) + " points, the shot has " + std::to_string(shot.rig.numPoints()));
    return subs;
}

Solved joinSubsequences(std::vector<SubResult>& results, const SolveOptions& options) {
    Solved out;
    out.options = options.toJson();
    for (SubResult& r : results) {
        // A key shared by two subsequences is written once (its positions are the same).
        for (auto& [f, sf] : r.frames) out.frames[f] = sf;
        out.subsequences.push_back(r.report);
    }
    return out;
}

}  // namespace detail

std::string solveFailure(const Solved& solved) {
    for (const auto& r : solved.subsequences)
        for (const auto& st : r.stages)
            if (st.termination == "FAILURE")
                return "subsequence " + std::to_string(r.index) + " (" + std::to_string(r.firstKey) + ".." +
                       std::to_string(r.lastKey) + "): Levenberg-Marquardt failed in stage '" + st.name + "'";
    for (const auto& [f, sf] : solved.frames)
        for (const auto& p : sf.xy)
            if (!std::isfinite(p.x) || !std::isfinite(p.y))
                return "frame " + std::to_string(f) + ": the solve gave a non-finite position";
    return "";
}

TermEnergies evaluatePaperEnergy(const Shot& shot, const Subsequence& sub, const std::map<int, Positions>& frames,
                                 const Centres* centres, const FieldLoader& fields, const SolveOptions& options) {
    detail::Blocks blocks(sub.firstKey, sub.numFrames(), shot.rig.numPoints());
    for (int f = sub.firstKey; f <= sub.lastKey; ++f) {
        const Positions& xy = frames.at(f);
        CV_Assert(static_cast<int>(xy.size()) == shot.rig.numPoints());
        for (int p = 0; p < shot.rig.numPoints(); ++p) blocks.set(f, p, xy[static_cast<size_t>(p)]);
    }
    std::map<int, DistanceSampler> paperFields;
    for (int f = sub.firstKey + 1; f < sub.lastKey; ++f)
        paperFields[f] = DistanceSampler(fields(f), FieldInterpolation::Paper, options.outsidePenalty);
    detail::TermConfig cfg;
    cfg.weights = paperEnergyWeights(options);
    cfg.samples = options.edgeSamples;
    cfg.fields = &paperFields;
    detail::BuiltProblem bp = detail::buildProblem(shot, sub, blocks, centres, {}, cfg);
    return detail::termEnergies(bp, cfg.weights);
}

Solved solveShot(const SolveInputs& in, const SolveOptions& options, const ProgressFn& progress) {
    const std::vector<Subsequence> subs = detail::checkedSubsequences(in, options);
    std::vector<detail::SubResult> results(subs.size());
    std::vector<std::exception_ptr> errors(subs.size());
    std::atomic<int> done{0};
    const int total = static_cast<int>(subs.size());
    // A lone subsequence runs outside any parallel loop (runTasks), so the work inside it uses the threads.
    detail::runTasks(total, [&](int i) {
        try {
            // The same evidence a SolveSession keeps, built and dropped here.
            const auto t0 = std::chrono::steady_clock::now();
            const auto evidence = detail::buildSubsequenceEvidence(*in.shot, subs[static_cast<size_t>(i)], in.fields,
                                                                   in.plates, options);
            detail::SubResult& res = results[static_cast<size_t>(i)];
            res = detail::solveSubsequence(in, options, *evidence);
            res.report.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        } catch (...) {
            errors[static_cast<size_t>(i)] = std::current_exception();
            return;  // a failed solve reports nothing: the error is the one line on stderr
        }
        const int d = ++done;
        if (progress) progress(d, total, "subsequence " + std::to_string(subs[static_cast<size_t>(i)].index));
    });
    for (auto& e : errors)
        if (e) std::rethrow_exception(e);

    return detail::joinSubsequences(results, options);
}

}  // namespace ccap
}  // namespace cv

