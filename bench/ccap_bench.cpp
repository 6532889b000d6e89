// ccap-bench: the whole pipeline on synthetic shots with exact ground truth, against the baselines a
// user would pick instead; accuracy, the paper's user-effort measure, speed against the decode floor,
// memory and solve scaling. Writes docs/benchmarks.md and bench/results/*.json (docs/benchmarks.md
// explains every number).
#include "bench_core.hpp"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <set>
#include <sstream>
#include <thread>

#include <sys/utsname.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <OpenImageIO/imageio.h>
#include <opencv2/imgproc.hpp>

#include <opencv2/ccap/edges.hpp>
#include <opencv2/ccap/error.hpp>
#include <opencv2/ccap/files.hpp>
#include <opencv2/ccap/pretrack.hpp>
#include <opencv2/ccap/render.hpp>
#include <opencv2/ccap/sequence.hpp>
#include <opencv2/ccap/shot.hpp>
#include <opencv2/ccap/snap.hpp>
#include <opencv2/ccap/solver.hpp>
#include <opencv2/ccap/synth.hpp>

namespace fs = std::filesystem;
using namespace cv::ccap;
using namespace ccap_bench;

namespace {

// ------------------------------------------------------------------------------------------------
// Options and bookkeeping

struct Options {
    std::string toolsDir = CCAP_BENCH_TOOLS_DIR;
    std::string kernels = CCAP_BENCH_KERNELS;
    std::string sourceDir = CCAP_BENCH_SOURCE_DIR;
    std::string work;
    std::string markdown;
    std::string jsonDir;
    bool quick = false;
    int threads = 2;
    int repeats = 0;          // 0: 3 (full) or 1 (quick)
    double tau = 2.0, radius = 5.0;  // at 540 lines
    int userRounds = 0;       // 0: 8 (full) or 4 (quick)
    double userBudget = 0.2;  // pins at most this share of the intermediate points
    std::string userPolicy = "worst";
    std::vector<std::string> userPaperShots = {"easy"};
    bool speed = true, scaling = true, runKernels = true;
    bool user = true;                  // the simulated user (--no-user skips it)
    bool layersRow = true;             // ccap + layers where the truth has a draw order (--no-layers skips it)
    std::string shared;                // shared/ folder (real, realmotion); default <source>/../shared
    std::vector<std::string> sections; // empty: all (quick: synthetic, speed, scaling, kernels)
    bool fresh = false;                // --fresh: a fresh draw of generator seeds per kind
    bool update = false;               // --update: a partial run replaces its sections of the committed report
    uint64_t freshBase = 0;            // 0: the date (YYYYMMDD)
    std::vector<std::string> only;
    std::vector<std::string> missing;  // tools (or ccap-bench-kernels) that did not build
    double budgetMinutes = 0;          // after this, optional sections are skipped (0: no limit)
};

Options g;
bool g_failed = false;

struct ShotSpec {
    std::string name, preset;
    int frames = 12;
    uint64_t seed = 1;
    int width = 960, height = 540;
    bool middleKey = false;
    bool fresh = false;  // a seed of the fresh draw
};

std::string num(double v, int prec = 2) {
    if (!std::isfinite(v)) return "-";
    std::ostringstream s;
    s << std::fixed << std::setprecision(prec) << v;
    return s.str();
}

std::string isoNow() {
    std::time_t t = std::time(nullptr);
    char buf[64];
    std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", std::gmtime(&t));
    return buf;
}

std::string shell(const std::string& cmd) {
    std::string out;
    if (FILE* p = popen(cmd.c_str(), "r")) {
        char buf[512];
        while (fgets(buf, sizeof buf, p)) out += buf;
        pclose(p);
    }
    while (!out.empty() && (out.back() == '\n' || out.back() == ' ')) out.pop_back();
    return out;
}

double loadAverage() {
    std::ifstream in("/proc/loadavg");
    double l = 0;
    in >> l;
    return l;
}

Json machineJson() {
    utsname u{};
    uname(&u);
    std::string cpu = shell("grep -m1 'model name' /proc/cpuinfo | cut -d: -f2- | sed 's/^ *//'");
    std::string mem = shell("grep -m1 MemTotal /proc/meminfo | awk '{printf \"%.1f GiB\", $2/1048576}'");
    return Json{{"host", u.nodename},
                {"os", std::string(u.sysname) + " " + u.release},
                {"cpu", cpu},
                {"cores", std::thread::hardware_concurrency()},
                {"memory", mem}};
}

void progress(const std::string& msg) { std::cerr << "ccap-bench: " << msg << std::endl; }

double secondsSince(std::chrono::steady_clock::time_point t0) {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// ------------------------------------------------------------------------------------------------
// Stage runs

//! One run of a stage tool: the measure and whether its output passed the validator.
struct StageRun {
    std::string stage;
    bool ok = false;
    std::string error;  // first failure: exit status + last log line, or the validator's message
    RunResult run;
};

std::string tool(const std::string& name) { return (fs::path(g.toolsDir) / name).string(); }

/** Runs a stage tool and validates what it wrote with @p validate (a cv::ccap read*File call). A crash,
a non-zero exit or a rejected file marks the whole benchmark failed. */
StageRun runStage(const std::string& stage, std::vector<std::string> argv, const std::string& log,
                  const std::function<void()>& validate) {
    StageRun s;
    s.stage = stage;
    argv.insert(argv.begin(), tool(stage));
    argv.push_back("-q");
    argv.push_back("-j");
    argv.push_back(std::to_string(g.threads));
    if (std::find(g.missing.begin(), g.missing.end(), stage) != g.missing.end()) {
        s.error = "missing: " + stage + " does not build at this commit";
        g_failed = true;
        return s;
    }
    if (!fs::exists(argv[0])) {
        s.error = "missing: " + argv[0] + " not built";
        g_failed = true;
        return s;
    }
    s.run = runProcess(argv, log);
    if (s.run.exitCode != 0) {
        s.error = (s.run.signalled ? "crashed (signal " + std::to_string(s.run.exitCode - 128) + ")"
                                   : "exit " + std::to_string(s.run.exitCode)) +
                  ": " + lastLine(log);
        g_failed = true;
        return s;
    }
    try {
        validate();
        s.ok = true;
    } catch (const std::exception& e) {
        s.error = std::string("output rejected by the validator: ") + e.what();
        g_failed = true;
    }
    return s;
}

Json stageJson(const StageRun& s, int frames) {
    Json j{{"stage", s.stage}, {"ok", s.ok}, {"seconds", s.run.seconds}, {"peakMiB", s.run.peakMiB}};
    if (frames > 0) j["secondsPerFrame"] = s.run.seconds / frames;
    if (!s.error.empty()) j["error"] = s.error;
    return j;
}

// ------------------------------------------------------------------------------------------------
// Shots

struct ShotFiles {
    ShotSpec spec;
    std::string group;  // "synthetic", "fresh" (synthetic, fresh seeds), "real", "realmotion"
    std::string dir, rig, truthPath, shot;
    BenchTruth truth;
    GroundTruth synth;  // the generator's own truth (synthetic shots only)
    Shot shotData;
    bool labelled = false;
    int frames = 0;
    double generateSeconds = 0;
};

SynthParams paramsOf(const ShotSpec& s) {
    SynthParams p = synthPreset(s.preset);
    p.width = s.width;
    p.height = s.height;
    p.frames = s.frames;
    p.seed = s.seed;
    p.middleKey = s.middleKey;
    return p;
}

ShotFiles generate(const ShotSpec& spec, const std::string& dir) {
    ShotFiles f;
    f.spec = spec;
    f.dir = dir;
    fs::remove_all(dir);
    fs::create_directories(dir);
    const auto t0 = std::chrono::steady_clock::now();
    SynthShot shot = generateShot(paramsOf(spec));
    writeSynthShot(shot, dir);
    f.generateSeconds = secondsSince(t0);
    f.rig = (fs::path(dir) / "rig.json").string();
    f.truthPath = (fs::path(dir) / "groundtruth.json").string();
    f.shot = (fs::path(dir) / "shot.json").string();
    f.synth = readGroundTruthFile(f.truthPath);
    f.truth = truthFromSynthetic(f.synth);
    f.frames = f.truth.lastFrame - f.truth.firstFrame + 1;
    return f;
}

struct DecodeTimes {
    double decode = 0;   //!< s/frame: OpenImageIO read_image to 8 bits, nothing else (the floor)
    double working = 0;  //!< s/frame: PlateSequence::readWorking, what every stage calls per plate
};
//! Median per-frame times of reading every plate, over @p repeats passes.
DecodeTimes decodeFloor(const ShotFiles& s, int repeats) {
    PlateSequence seq(s.truth.plates, s.truth.firstFrame, s.truth.lastFrame);
    std::vector<double> dec, work;
    for (int r = 0; r < std::max(1, repeats); ++r) {
        auto t0 = std::chrono::steady_clock::now();
        for (int f = s.truth.firstFrame; f <= s.truth.lastFrame; ++f) {
            auto in = OIIO::ImageInput::open(seq.framePath(f));
            if (!in) throw std::runtime_error("cannot open " + seq.framePath(f));
            const OIIO::ImageSpec& spec = in->spec();
            std::vector<unsigned char> buf(size_t(spec.width) * size_t(spec.height) * size_t(spec.nchannels));
            if (!in->read_image(0, 0, 0, spec.nchannels, OIIO::TypeDesc::UINT8, buf.data()))
                throw std::runtime_error("cannot decode " + seq.framePath(f));
        }
        dec.push_back(secondsSince(t0) / s.frames);
        t0 = std::chrono::steady_clock::now();
        for (int f = s.truth.firstFrame; f <= s.truth.lastFrame; ++f) CV_Assert(!seq.readWorking(f).empty());
        work.push_back(secondsSince(t0) / s.frames);
    }
    return {median(dec), median(work)};
}

// ------------------------------------------------------------------------------------------------
// Methods

struct MethodResult {
    std::string method;
    bool ok = false;
    std::string error;
    std::map<int, Positions> positions;
    std::map<int, std::vector<std::vector<cv::Point2d>>> snapped;
    ErrorStats points;
    CentreStats centres;  // pretracked centres (ccap configurations, where the truth has centres)
    ContourStats contour, chord;
    double seconds = 0;  // in-process baselines: their own time
    std::vector<StageRun> stages;
    Json user;           // simulated-user report, ccap + user only
};

std::map<int, Positions> solvedPositions(const Solved& s) {
    std::map<int, Positions> m;
    for (const auto& [f, sf] : s.frames) m[f] = sf.xy;
    return m;
}

std::map<int, std::vector<std::vector<cv::Point2d>>> snappedCurves(const Snapped& s) {
    std::map<int, std::vector<std::vector<cv::Point2d>>> m;
    for (const auto& [f, sf] : s.frames) {
        auto& v = m[f];
        for (const auto& seg : sf.segments) v.push_back(seg.path);
    }
    return m;
}

//! Writes positions of a baseline as a SOLVED.json ccap-snap can read.
void writeBaselineSolved(const std::string& path, const ShotFiles& s, const std::string& method,
                         const std::map<int, Positions>& pos) {
    Solved out;
    out.shotPath = fs::absolute(s.shot).string();
    out.options = Json{{"baseline", method}};
    for (const Subsequence& sub : s.shotData.subsequences()) {
        SubsequenceReport r;
        r.index = sub.index;
        r.firstKey = sub.firstKey;
        r.lastKey = sub.lastKey;
        r.termination = "baseline";
        out.subsequences.push_back(r);
    }
    for (const auto& [f, xy] : pos) {
        SolvedFrame sf;
        sf.xy = xy;
        sf.state.assign(xy.size(), s.shotData.isKey(f) ? PointState::Key : PointState::Solved);
        out.frames[f] = sf;
    }
    writeSolvedFile(path, out);
}

//! Runs ccap-snap on a SOLVED.json and scores the curves; fills @p m.
void snapAndScore(MethodResult& m, const ShotFiles& s, const std::string& solvedPath, const std::string& dir,
                  const std::string& log) {
    const std::string out = (fs::path(dir) / "snapped.json").string();
    Snapped sn;
    StageRun st = runStage("ccap-snap", {solvedPath, "-o", out}, log, [&] { sn = readSnappedFile(out); });
    m.stages.push_back(st);
    if (!st.ok) {
        m.ok = false;
        m.error = "ccap-snap " + st.error;
        return;
    }
    m.snapped = snappedCurves(sn);
    m.contour = contourStats(s.truth, m.snapped);
}

void scorePositions(MethodResult& m, const ShotFiles& s) {
    m.points = errorStats(pointErrors(s.truth, m.positions));
    m.chord = contourStats(s.truth, chordCurves(s.truth.rig, m.positions));
}

//! Baselines in-process (timed), then snapped by the real ccap-snap.
MethodResult runBaseline(const std::string& method, ShotFiles& s, const GreyLoader& grey) {
    MethodResult m;
    m.method = method;
    const std::string dir = (fs::path(s.dir) / method).string();
    fs::create_directories(dir);
    try {
        const auto t0 = std::chrono::steady_clock::now();
        if (method == "linear") m.positions = linearBaseline(s.shotData);
        else if (method == "lk") m.positions = lkBaseline(s.shotData, grey);
        else m.positions = disBaseline(s.shotData, grey);
        m.seconds = secondsSince(t0);
        const std::string solved = (fs::path(dir) / "solved.json").string();
        writeBaselineSolved(solved, s, method, m.positions);
        readSolvedFile(solved);  // our own file must pass the validator too
        m.ok = true;
        scorePositions(m, s);
        snapAndScore(m, s, solved, dir, (fs::path(dir) / "log.txt").string());
    } catch (const std::exception& e) {
        m.ok = false;
        m.error = e.what();
        g_failed = true;
    }
    return m;
}

struct PipelineOut {
    std::string dir, centres, fields, solved;
    bool solvedOk = false;
};

//! A method's folder inside the shot's: its name without spaces ("ccap + layers" -> "ccap+layers").
std::string methodFolder(const std::string& method) {
    std::string out;
    for (char c : method)
        if (c != ' ') out += c;
    return out;
}

//! Runs a stage @p repeats times on the same inputs: the median time and the largest peak memory.
StageRun repeatStage(const std::string& stage, const std::vector<std::string>& args, const std::string& log,
                     int repeats, const std::function<void()>& validate) {
    StageRun best;
    std::vector<double> secs;
    double peak = 0;
    for (int r = 0; r < std::max(1, repeats); ++r) {
        StageRun st = runStage(stage, args, log, validate);
        if (!st.ok) return st;
        secs.push_back(st.run.seconds);
        peak = std::max(peak, st.run.peakMiB);
        best = st;
    }
    best.run.seconds = median(secs);
    best.run.peakMiB = peak;
    return best;
}

//! ccap-label RIG.json -o SHOT.json into the shot's work folder (the rig may sit in a read-only one).
StageRun labelShot(ShotFiles& s, int repeats, const std::string& log) {
    fs::create_directories(fs::path(s.shot).parent_path());
    StageRun st = repeatStage("ccap-label", {s.rig, "-o", s.shot}, log, repeats, [&] { s.shotData = readShotFile(s.shot); });
    s.labelled = st.ok;
    return st;
}

std::map<int, std::vector<cv::Point2d>> centrePositions(const Centres& c) {
    std::map<int, std::vector<cv::Point2d>> m;
    for (const auto& [f, parts] : c.frames)
        for (const auto& pc : parts) m[f].push_back(pc.xy);
    return m;
}

/** label (once per shot) + pretrack + solve + snap for a ccap configuration ("ccap": the tools'
defaults, "ccap-paper": --mode paper and --energy paper), reported as @p method (default: the
configuration's name). Repeats re-run each stage on the same inputs for the timing median (outputs
are byte-identical by contract). */
MethodResult runCcap(const std::string& config, ShotFiles& s, int repeats, PipelineOut& po, bool snap = true,
                     const std::string& method = "") {
    MethodResult m;
    m.method = method.empty() ? config : method;
    po.dir = (fs::path(s.dir) / methodFolder(m.method)).string();
    fs::create_directories(po.dir);
    const std::string log = (fs::path(po.dir) / "log.txt").string();
    po.centres = (fs::path(po.dir) / "centers.json").string();
    po.fields = (fs::path(po.dir) / "fields").string();
    po.solved = (fs::path(po.dir) / "solved.json").string();
    const bool paper = config == "ccap-paper";

    if (!s.labelled) {
        StageRun st = labelShot(s, repeats, log);
        m.stages.push_back(st);
        if (!st.ok) {
            m.error = "ccap-label " + st.error;
            return m;
        }
    }
    std::vector<std::string> pre = {s.shot, "-o", po.centres, "--fields", po.fields};
    if (paper) pre.insert(pre.end(), {"--mode", "paper"});
    Centres centres;
    StageRun st = repeatStage("ccap-pretrack", pre, log, repeats, [&] { centres = readCentresFile(po.centres, s.shotData); });
    m.stages.push_back(st);
    if (!st.ok) {
        m.error = "ccap-pretrack " + st.error;
        return m;
    }
    if (s.truth.hasCentres())
        m.centres = centreStats(s.truth, centrePositions(centres), 5.0 * s.truth.imageSize.height / 540.0);
    std::vector<std::string> sol = {s.shot, "--centers", po.centres, "--fields", po.fields, "-o", po.solved};
    if (paper) sol.insert(sol.end(), {"--energy", "paper"});
    Solved solved;
    st = repeatStage("ccap-solve", sol, log, repeats, [&] { solved = readSolvedFile(po.solved); });
    m.stages.push_back(st);
    if (!st.ok) {
        m.error = "ccap-solve " + st.error;
        return m;
    }
    po.solvedOk = true;
    m.ok = true;
    m.positions = solvedPositions(solved);
    scorePositions(m, s);
    if (snap) snapAndScore(m, s, po.solved, po.dir, log);
    return m;
}

// ------------------------------------------------------------------------------------------------
// The simulated user (paper Table 1; policy in docs/benchmarks.md)

//! Step 1 of the simulated user: centres more than @p radius from the true centre go onto it, as a
//! person drags them (where the truth knows the centres). Returns how many moved.
int moveCentresOntoTruth(Centres& centres, const BenchTruth& truth, double radius) {
    int moved = 0;
    for (auto& [f, parts] : centres.frames) {
        if (!truth.has(f)) continue;
        const auto& truthCentres = truth.at(f).centres;
        if (truthCentres.size() != parts.size()) continue;
        for (size_t j = 0; j < parts.size(); ++j)
            if (cv::norm(parts[j].xy - truthCentres[j]) > radius) {
                parts[j].xy = truthCentres[j];
                parts[j].edited = true;
                ++moved;
            }
    }
    return moved;
}

int framesWithEditedCentres(const Centres& centres) {
    std::set<int> frames;
    for (const auto& [f, parts] : centres.frames)
        for (const auto& c : parts)
            if (c.edited) frames.insert(f);
    return static_cast<int>(frames.size());
}

struct PinCandidate {
    double err;
    int frame, point;
};

//! The points of @p inter more than @p tau from the truth and not pinned yet, worst first.
std::vector<PinCandidate> pinCandidates(const Solved& cur, const BenchTruth& truth, const std::vector<int>& inter,
                                        double tau, const std::set<std::pair<int, int>>& pinned) {
    const int np = truth.rig.numPoints();
    std::vector<PinCandidate> cands;
    for (int f : inter) {
        const Positions& xy = cur.frames.at(f).xy;
        const Positions& gt = truth.at(f).points;
        for (int i = 0; i < np; ++i) {
            const double e = cv::norm(xy[size_t(i)] - gt[size_t(i)]);
            if (e > tau && !pinned.count({f, i})) cands.push_back({e, f, i});
        }
    }
    std::sort(cands.begin(), cands.end(), [](const PinCandidate& a, const PinCandidate& b) {
        return a.err != b.err ? a.err > b.err : (a.frame != b.frame ? a.frame < b.frame : a.point < b.point);
    });
    return cands;
}

/** One round's pins onto the truth, added to @p pins and @p pinned; returns the (frame, point) picked.
"single": the one worst point per re-solve. "worst": the worst points of the whole shot, as many as
there are intermediate frames, skipping a point already picked this round within 2 frames (one pin
drags that point's neighbours in time along). */
std::vector<std::pair<int, int>> pickPins(const std::vector<PinCandidate>& cands, int perRound, int pinBudget,
                                          const BenchTruth& truth, std::vector<Pin>& pins,
                                          std::set<std::pair<int, int>>& pinned) {
    std::vector<std::pair<int, int>> picked;
    for (const PinCandidate& c : cands) {
        if (static_cast<int>(pins.size()) >= pinBudget || static_cast<int>(picked.size()) >= perRound) break;
        bool near = false;
        for (const auto& [pf, pp] : picked)
            if (pp == c.point && std::abs(pf - c.frame) <= 2) near = true;
        if (near) continue;
        picked.push_back({c.frame, c.point});
        pinned.insert({c.frame, c.point});
        Pin p;
        p.frame = c.frame;
        p.point = c.point;
        p.xy = truth.at(c.frame).points[size_t(c.point)];
        pins.push_back(p);
    }
    return picked;
}

//! What the simulated user did, for its report (the paper's Table 1 measure and ccap-edit's actions).
struct UserEffort {
    int moved = 0;  // centres dragged
    std::vector<Pin> pins;
    int solves = 0, rounds = 0;
    bool converged = false;
    double solveSeconds = 0;
    double ratioLoose = -1;  // effort when every point was first within 2 tau
    int editDrags = 0, editFrameClicks = 0, editKeys = 1;
    Json trajectory = Json::array();
};

void recordEffort(Json& report, const UserEffort& u, int total, int above) {
    report["centresAdjusted"] = u.moved;
    report["pointsAdjusted"] = static_cast<int>(u.pins.size());
    report["ratio"] = total > 0 ? double(u.moved + static_cast<int>(u.pins.size())) / total : 0.0;
    report["resolves"] = u.solves;
    report["editActions"] = {{"drags", u.editDrags}, {"frameClicks", u.editFrameClicks}, {"keys", u.editKeys},
                             {"total", u.editDrags + u.editFrameClicks + u.editKeys}};
    report["rounds"] = u.rounds;
    report["converged"] = u.converged;
    report["pointsAboveTau"] = above;
    report["solveSeconds"] = u.solveSeconds;
    report["ratioMaxWithin2Tau"] = u.ratioLoose;
    report["trajectory"] = u.trajectory;
}

MethodResult simulateUser(const std::string& config, ShotFiles& s, const PipelineOut& po) {
    MethodResult m;
    m.method = config + " + user";
    const double scale = s.truth.imageSize.height / 540.0;
    const double tau = g.tau * scale, radius = g.radius * scale;
    const std::string dir = (fs::path(s.dir) / (methodFolder(config) + "-user")).string();
    fs::create_directories(dir);
    const std::string log = (fs::path(dir) / "log.txt").string();
    const std::vector<int> inter = intermediateFrames(s.truth);
    const int np = s.truth.rig.numPoints();
    const int total = np * static_cast<int>(inter.size());
    const int pinBudget = std::max(1, static_cast<int>(std::floor(g.userBudget * total)));
    const int maxRounds = g.userRounds > 0 ? g.userRounds : (g.quick ? 3 : 4);
    const int perRound = g.userPolicy == "single"
                             ? 1
                             : std::max(static_cast<int>(inter.size()), static_cast<int>(std::ceil(0.025 * total)));

    Json report{{"tau", tau}, {"r", radius}, {"policy", g.userPolicy}, {"pinBudget", pinBudget},
                {"roundBudget", maxRounds}, {"intermediatePoints", total}};
    try {
        UserEffort u;
        Centres centres = readCentresFile(po.centres, s.shotData);
        u.moved = moveCentresOntoTruth(centres, s.truth, radius);
        // The same fixes made in ccap-edit: a drag per centre or pin, a timeline click per frame visited
        // each round, an `s` per re-solve and one `w` to save (docs/edit.md).
        u.editDrags = u.moved;
        u.editFrameClicks = framesWithEditedCentres(centres);
        const std::string centresPath = (fs::path(dir) / "centers.json").string();
        writeCentresFile(centresPath, centres);
        readCentresFile(centresPath, s.shotData);

        std::string current = po.solved;
        auto solve = [&](const std::vector<std::string>& extra) {
            const std::string out = (fs::path(dir) / ("solved." + std::to_string(u.solves) + ".json")).string();
            std::vector<std::string> args = {s.shot, "--centers", centresPath, "--fields", po.fields, "-o", out};
            if (config == "ccap-paper") args.insert(args.end(), {"--energy", "paper"});
            args.insert(args.end(), extra.begin(), extra.end());
            StageRun st = runStage("ccap-solve", args, log, [&] { readSolvedFile(out); });
            m.stages.push_back(st);
            if (!st.ok) throw std::runtime_error("ccap-solve " + st.error);
            u.solveSeconds += st.run.seconds;
            ++u.solves;
            current = out;
        };
        if (u.moved > 0) {
            solve({});
            ++u.editKeys;
        }

        // Step 2: pin the worst points onto the truth and re-solve from the last result.
        std::set<std::pair<int, int>> pinned;
        const std::string pinsPath = (fs::path(dir) / "pins.json").string();
        for (;;) {
            const Solved cur = readSolvedFile(current);
            {
                std::map<int, Positions> pos = solvedPositions(cur);
                const ErrorStats es = errorStats(pointErrors(s.truth, pos));
                const int effort = u.moved + static_cast<int>(u.pins.size());
                u.trajectory.push_back({{"resolves", u.solves}, {"centres", u.moved}, {"pins", static_cast<int>(u.pins.size())},
                                        {"mean", es.mean}, {"median", es.median}, {"p95", es.p95}, {"max", es.max}});
                if (u.ratioLoose < 0 && es.max <= 2 * tau) u.ratioLoose = total > 0 ? double(effort) / total : 0.0;
            }
            const std::vector<PinCandidate> cands = pinCandidates(cur, s.truth, inter, tau, pinned);
            if (cands.empty()) {
                u.converged = true;
                break;
            }
            if (u.rounds >= maxRounds || static_cast<int>(u.pins.size()) >= pinBudget) break;
            const auto picked = pickPins(cands, perRound, pinBudget, s.truth, u.pins, pinned);
            std::set<int> pickedFrames;
            for (const auto& [pf, pp] : picked) pickedFrames.insert(pf);
            u.editDrags += static_cast<int>(picked.size());
            u.editFrameClicks += static_cast<int>(pickedFrames.size());
            ++u.editKeys;
            writePinsFile(pinsPath, u.pins);
            readPinsFile(pinsPath, s.shotData);
            solve({"--pins", pinsPath, "--init", current});
            ++u.rounds;
        }
        m.ok = true;
        m.positions = solvedPositions(readSolvedFile(current));
        scorePositions(m, s);
        int above = 0;
        for (double e : pointErrors(s.truth, m.positions))
            if (e > tau) ++above;
        recordEffort(report, u, total, above);
        m.user = report;
        snapAndScore(m, s, current, dir, log);
    } catch (const std::exception& e) {
        m.ok = false;
        m.error = e.what();
        m.user = report;
        g_failed = true;
    }
    return m;
}

Json methodJson(const MethodResult& m, int frames) {
    Json j{{"method", m.method}, {"ok", m.ok}};
    if (!m.error.empty()) j["error"] = m.error;
    if (m.ok) {
        j["points"] = {{"count", m.points.count}, {"mean", m.points.mean}, {"median", m.points.median}, {"p95", m.points.p95},
                       {"max", m.points.max}};
        if (m.centres.count > 0)
            j["centres"] = {{"count", m.centres.count}, {"mean", m.centres.mean}, {"median", m.centres.median},
                            {"max", m.centres.max}, {"within5px", m.centres.within}};
        j["contour"] = {{"mean", m.contour.mean}, {"within1px", m.contour.within}, {"max", m.contour.max},
                        {"length", m.contour.length}, {"segments", m.contour.segments}};
        j["polygon"] = {{"mean", m.chord.mean}, {"within1px", m.chord.within}};
    }
    if (m.seconds > 0) j["seconds"] = m.seconds;
    Json st = Json::array();
    for (const auto& s : m.stages) st.push_back(stageJson(s, frames));
    j["stages"] = st;
    if (!m.user.is_null()) j["user"] = m.user;
    return j;
}

// ------------------------------------------------------------------------------------------------
// Pictures: every method on one intermediate frame, truth curves in thin white.

void comparisonSheet(const ShotFiles& s, const std::vector<MethodResult>& methods, const std::string& path) {
    const std::vector<int> inter = intermediateFrames(s.truth);
    if (inter.empty()) return;
    const int f = inter[inter.size() / 2];
    PlateSequence seq(s.truth.plates, s.truth.firstFrame, s.truth.lastFrame);
    const cv::Mat plate = seq.readWorking(f);
    const TruthFrame& gt = s.truth.at(f);
    // Crop to the character (true points plus a margin) so the curves can be read.
    cv::Rect2d box = cv::boundingRect(std::vector<cv::Point2f>(gt.points.begin(), gt.points.end()));
    const double margin = 0.08 * plate.rows;
    cv::Rect crop(cv::Point(static_cast<int>(box.x - margin), static_cast<int>(box.y - margin)),
                  cv::Point(static_cast<int>(box.br().x + margin), static_cast<int>(box.br().y + margin)));
    crop &= cv::Rect(0, 0, plate.cols, plate.rows);
    std::vector<cv::Mat> tiles;
    std::vector<std::string> captions;
    for (const MethodResult& m : methods) {
        if (!m.ok || !m.positions.count(f)) continue;
        cv::Mat c = plate.clone();
        for (const auto& curve : gt.curves)
            if (!curve.empty()) drawPolyline(c, curve, false, cv::Scalar(255, 255, 255), 3);
        OverlayStyle style;
        style.pointIndices = false;
        style.partNames = false;
        if (m.snapped.count(f)) {
            const auto& segs = m.snapped.at(f);
            for (size_t k = 0; k < segs.size(); ++k) {
                const int part = s.truth.rig.segments()[k].parts.front();
                drawPolyline(c, segs[k], false, partColour(part), 1.5);
            }
        } else {
            drawRig(c, s.truth.rig, m.positions.at(f), style);
        }
        const Positions& xy = m.positions.at(f);
        for (size_t i = 0; i < xy.size(); ++i) {
            const bool bad = cv::norm(xy[i] - gt.points[i]) > g.tau * s.truth.imageSize.height / 540.0;
            drawMarker(c, xy[i], bad ? Marker::Cross : Marker::Dot, bad ? cv::Scalar(0, 0, 255) : cv::Scalar(0, 160, 0),
                       bad ? 7 : 4, 1.5);
        }
        cv::Mat tile = c(crop).clone();
        drawTitle(tile, m.method);
        tiles.push_back(tile);
        captions.push_back(m.method + "  pts " + num(m.points.mean) + " px, contour " + num(m.contour.mean) + " px");
    }
    if (!tiles.empty()) writeImageAtomic(path, contactSheet(tiles, captions, 4, 360));
}

// ------------------------------------------------------------------------------------------------
// Solve scaling: fields straight from Canny without a prefilter and the true centres, so that only
// ccap-solve is measured; the problem grows by copying the rig (points) or by longer shots (frames).

struct ScalePoint {
    std::string axis;
    int copies = 1, frames = 0, points = 0, unknowns = 0;
    double seconds = 0;
    int iterations = 0;
    bool ok = false;
    std::string error;
};

ScalePoint scaleRun(const std::string& axis, int frames, int copies, const std::string& dir, int width, int height,
                    int maxIterations) {
    ScalePoint sp;
    sp.axis = axis;
    sp.copies = copies;
    sp.frames = frames;
    try {
        fs::remove_all(dir);
        fs::create_directories(dir);
        SynthParams p = synthPreset("easy");
        p.width = width;
        p.height = height;
        p.frames = frames;
        p.seed = 31;
        SynthShot shot = generateShot(p);
        writeSynthShot(shot, dir);
        // RIG.json with the rig copied: parts and points renamed, the same key positions.
        RigLabels lab = shot.labels();
        lab.path = (fs::path(dir) / "rig.json").string();
        const int np = lab.rig.numPoints();
        std::vector<std::string> names;
        std::vector<Part> parts;
        for (int c = 0; c < copies; ++c) {
            for (int i = 0; i < np; ++i) names.push_back(lab.rig.pointNames()[size_t(i)] + "#" + std::to_string(c));
            for (const Part& pt : lab.rig.parts()) {
                Part q;
                q.name = pt.name + "#" + std::to_string(c);
                for (int v : pt.points) q.points.push_back(v + c * np);
                parts.push_back(q);
            }
        }
        std::map<int, Positions> keyPos;
        for (const auto& [k, xy] : lab.positions) {
            Positions all;
            for (int c = 0; c < copies; ++c) all.insert(all.end(), xy.begin(), xy.end());
            keyPos[k] = all;
        }
        // Each copy keeps its parts' layers, copy c in front of copy c - 1.
        const int layerSpan = lab.rig.numParts();
        for (auto& [k, layer] : lab.layers) {
            std::vector<int> all;
            for (int c = 0; c < copies; ++c)
                for (int l : layer) all.push_back(l + c * layerSpan);
            layer = all;
        }
        lab.rig = Rig(names, parts, lab.path);
        lab.positions = keyPos;
        writeJsonAtomic(lab.path, rigToJson(lab));
        const std::string shotPath = (fs::path(dir) / "shot.json").string();
        const std::string log = (fs::path(dir) / "log.txt").string();
        Shot sh;
        StageRun st = runStage("ccap-label", {lab.path, "-o", shotPath}, log, [&] { sh = readShotFile(shotPath); });
        if (!st.ok) throw std::runtime_error("ccap-label " + st.error);
        const std::string fields = (fs::path(dir) / "fields").string();
        fs::create_directories(fields);
        EdgeParams ep;
        ep.prefilter = Prefilter::None;
        for (int f = shot.firstFrame(); f <= shot.lastFrame(); ++f) {
            const cv::Mat& plate = shot.plates[size_t(f - shot.firstFrame())];
            writeDistanceField(distanceFieldPath(fields, f), l1DistanceField(detectEdges(plate, ep)), edgeParamsMetadata(ep));
        }
        Centres cs;
        cs.shotPath = fs::absolute(shotPath).string();
        cs.fieldsDir = fs::absolute(fields).string();
        cs.mode = "paper";  // the schema's names; parameters say where the centres really came from
        cs.parameters = Json{{"source", "ccap-bench: the true centres"}};
        for (const Part& pt : sh.rig.parts()) cs.partNames.push_back(pt.name);
        for (int f = sh.firstFrame; f <= sh.lastFrame; ++f) {
            if (sh.isKey(f)) continue;
            std::vector<PartCentre> v;
            for (int c = 0; c < copies; ++c)
                for (const cv::Point2d& tc : shot.truth.at(f).centres) {
                    PartCentre pc;
                    pc.xy = pc.pretracked = tc;
                    v.push_back(pc);
                }
            cs.frames[f] = v;
        }
        const std::string centres = (fs::path(dir) / "centers.json").string();
        writeCentresFile(centres, cs);
        const std::string out = (fs::path(dir) / "solved.json").string();
        Solved solved;
        // One thread: the problem is one subsequence, solved by one single-threaded Ceres problem anyway.
        const int keep = g.threads;
        g.threads = 1;
        st = runStage("ccap-solve",
                      {shotPath, "--centers", centres, "--fields", fields, "-o", out, "--max-iterations",
                       std::to_string(maxIterations)},
                      log, [&] { solved = readSolvedFile(out); });
        g.threads = keep;
        if (!st.ok) throw std::runtime_error("ccap-solve " + st.error);
        sp.seconds = st.run.seconds;
        for (const auto& r : solved.subsequences) sp.iterations += r.iterations;
        sp.points = sh.rig.numPoints();
        sp.unknowns = 2 * sp.points * (frames - 2);
        sp.ok = true;
    } catch (const std::exception& e) {
        sp.error = e.what();
        g_failed = true;
    }
    return sp;
}

// ------------------------------------------------------------------------------------------------
// Google Benchmark kernels (a separate executable, run as a child; results parsed from its JSON).

Json runKernels(const std::string& dir) {
    if (!fs::exists(g.kernels) ||
        std::find(g.missing.begin(), g.missing.end(), "ccap-bench-kernels") != g.missing.end()) {
        g_failed = true;
        return Json{{"error", "missing: ccap-bench-kernels not built"}};
    }
    const std::string out = (fs::path(dir) / "kernels.json").string();
    RunResult r = runProcess({g.kernels, "--benchmark_out=" + out, "--benchmark_out_format=json",
                              std::string("--benchmark_min_time=") + (g.quick ? "0.05" : "0.3")},
                             (fs::path(dir) / "kernels.log").string());
    if (r.exitCode != 0) {
        g_failed = true;
        return Json{{"error", "exit " + std::to_string(r.exitCode) + ": " + lastLine(r.log)}};
    }
    std::ifstream in(out);
    Json j = Json::parse(in, nullptr, false);
    if (j.is_discarded()) return Json{{"error", "unreadable " + out}};
    Json list = Json::array();
    for (const auto& b : j.value("benchmarks", Json::array()))
        list.push_back({{"name", b.value("name", "")},
                        {"realTime", b.value("real_time", 0.0)},
                        {"cpuTime", b.value("cpu_time", 0.0)},
                        {"unit", b.value("time_unit", "ns")},
                        {"iterations", b.value("iterations", 0)},
                        {"label", b.value("label", "")}});
    return Json{{"benchmarks", list}, {"context", j.value("context", Json::object())}};
}

// ------------------------------------------------------------------------------------------------
// Report

struct ShotReport {
    ShotFiles files;
    DecodeTimes decode;
    std::vector<MethodResult> methods;
    Json json;
};

const std::vector<std::string> kStages = {"ccap-label", "ccap-pretrack", "ccap-solve", "ccap-snap"};

//! The report's sections in order (heading prefixes), for --update.
const std::vector<std::string> kReportOrder = {
    "## Accuracy on intermediate frames", "## User effort", "## Real footage", "## Real motion", "## Speed and memory",
    "## Solve scaling",  "## Kernels",     "## Protocol",    "## What is measured"};

std::string statusCell(const MethodResult& m) {
    std::string e = m.error;
    for (char& c : e)
        if (c == '|' || c == '\n') c = ' ';
    if (e.size() > 90) e = e.substr(0, 87) + "...";
    return "**broken**: " + e;
}

//! "N (d drags, f frame clicks, k keys)": the simulated user's fixes as ccap-edit actions.
std::string editActionsCell(const Json& user) {
    if (!user.contains("editActions")) return "-";
    const Json& a = user.at("editActions");
    return std::to_string(a.at("total").get<int>()) + " (" + std::to_string(a.at("drags").get<int>()) + " drags, " +
           std::to_string(a.at("frameClicks").get<int>()) + " frame clicks, " + std::to_string(a.at("keys").get<int>()) + " keys)";
}

/** The simulated user's table for the shots of @p groups, under @p title; nothing when none of them
ran the user. */
void userTable(std::ostream& md, const std::vector<ShotReport>& reports, const std::vector<std::string>& groups,
               const std::string& title) {
    auto wanted = [&](const ShotReport& r) {
        return std::find(groups.begin(), groups.end(), r.files.group) != groups.end() &&
               std::any_of(r.methods.begin(), r.methods.end(), [](const MethodResult& m) { return !m.user.is_null(); });
    };
    if (std::none_of(reports.begin(), reports.end(), wanted)) return;
    md << title
       << "Simulated user, tau = " << num(g.tau, 1) << " px and r = " << num(g.radius, 1)
       << " px at 540 lines; policy `" << g.userPolicy << "`; budget " << num(100 * g.userBudget, 0)
       << " % of the intermediate points and " << (g.userRounds > 0 ? g.userRounds : (g.quick ? 3 : 4))
       << " rounds. The paper reports 3.6 %, 5.8 % and 9.3 % on sequences of 560, 754 and 798 points.\n\n"
       << "| shot | start | total points | centres adjusted | points adjusted | ratio | re-solves | ccap-edit actions | pt mean before -> after | pt max before -> after | points > tau left | ratio when max <= 2 tau |\n"
       << "|---|---|---|---|---|---|---|---|---|---|---|---|\n";
    for (const ShotReport& r : reports) {
        if (!wanted(r)) continue;
        for (const MethodResult& m : r.methods) {
            if (m.user.is_null()) continue;
            const std::string base = m.method.substr(0, m.method.find(" + user"));
            const MethodResult* before = nullptr;
            for (const auto& o : r.methods)
                if (o.method == base) before = &o;
            md << "| " << r.files.spec.name << " | " << base << " | " << m.user.value("intermediatePoints", 0) << " | ";
            if (!m.ok) {
                md << statusCell(m) << " | | | | | | | | | |\n";
                continue;
            }
            md << m.user["centresAdjusted"].get<int>() << " | " << m.user["pointsAdjusted"].get<int>() << " | "
               << num(100 * m.user["ratio"].get<double>(), 1) << " %" << (m.user["converged"].get<bool>() ? "" : " (budget)")
               << " | " << m.user["resolves"].get<int>() << " | " << editActionsCell(m.user) << " | "
               << (before ? num(before->points.mean) : "-") << " -> "
               << num(m.points.mean) << " | " << (before ? num(before->points.max) : "-") << " -> " << num(m.points.max)
               << " | " << m.user["pointsAboveTau"].get<int>() << " | "
               << (m.user["ratioMaxWithin2Tau"].get<double>() >= 0 ? num(100 * m.user["ratioMaxWithin2Tau"].get<double>(), 1) + " %"
                                                                    : "not reached")
               << " |\n";
        }
    }
}

using BudgetCheck = std::function<bool(const std::string& what)>;

struct TableColumns {
    bool centres = false;  // pretracked centres against the truth's
    bool contour = true;   // snapped curves against the true curves
    bool polygon = false;  // the polygon's chords against the true curves
};

/** One accuracy table in markdown: a row per shot of @p group and method, then (with @p pooledRows)
one row per method pooling every point of the group. Returns the pooled numbers as JSON. Every method
of a shot is scored on the same frames and points (the truth's scored frames). */
Json accuracyTable(std::ostream& md, const std::vector<ShotReport>& reports, const std::string& group,
                   const TableColumns& cols, bool header = true) {
    if (header) {
        md << "| shot | points (scored) | method | pt mean | pt median | pt p95 | pt max |"
           << (cols.centres ? " centre mean | centres within 5 px |" : "")
           << (cols.contour ? " contour mean | within 1 px |" : "") << (cols.polygon ? " polygon mean |" : "")
           << " user ratio | re-solves |\n|---|---|---|---|---|---|---|" << (cols.centres ? "---|---|" : "")
           << (cols.contour ? "---|---|" : "") << (cols.polygon ? "---|" : "") << "---|---|\n";
    }
    const int blanks = 5 + (cols.centres ? 2 : 0) + (cols.contour ? 2 : 0) + (cols.polygon ? 1 : 0);
    struct Pool {
        std::vector<double> points;
        double centreSum = 0, centreWithin = 0;
        int centreCount = 0;
        double contourSum = 0, contourWithin = 0, contourLength = 0;
    };
    std::map<std::string, Pool> pooled;
    std::vector<std::string> methodOrder;
    for (const ShotReport& r : reports) {
        if (r.files.group != group) continue;
        const int np = r.files.truth.rig.numPoints();
        const int scored = np * static_cast<int>(intermediateFrames(r.files.truth).size());
        for (const MethodResult& m : r.methods) {
            if (std::find(methodOrder.begin(), methodOrder.end(), m.method) == methodOrder.end())
                methodOrder.push_back(m.method);
            md << "| " << r.files.spec.name << " | " << np << " (" << scored << ") | " << m.method << " | ";
            if (!m.ok && m.positions.empty()) {
                md << statusCell(m);
                for (int i = 0; i <= blanks; ++i) md << " |";
                md << "\n";
                continue;
            }
            md << num(m.points.mean) << " | " << num(m.points.median) << " | " << num(m.points.p95) << " | "
               << num(m.points.max) << " | ";
            if (cols.centres) {
                if (m.centres.count > 0)
                    md << num(m.centres.mean) << " | " << num(100 * m.centres.within, 1) << " % | ";
                else
                    md << " | | ";
            }
            if (cols.contour) {
                if (m.snapped.empty())
                    md << statusCell(m) << " | | ";
                else
                    md << num(m.contour.mean) << " | " << num(100 * m.contour.within, 1) << " % | ";
            }
            if (cols.polygon) md << num(m.chord.mean) << " | ";
            if (!m.user.is_null() && m.user.contains("ratio"))
                md << num(100 * m.user["ratio"].get<double>(), 1) << " %"
                   << (m.user["converged"].get<bool>() ? "" : " (budget)") << " | " << m.user["resolves"].get<int>()
                   << " |\n";
            else
                md << " | |\n";
            Pool& pool = pooled[m.method];
            const auto pe = pointErrors(r.files.truth, m.positions);
            pool.points.insert(pool.points.end(), pe.begin(), pe.end());
            pool.centreSum += m.centres.mean * m.centres.count;
            pool.centreWithin += m.centres.within * m.centres.count;
            pool.centreCount += m.centres.count;
            if (!m.snapped.empty()) {
                pool.contourSum += m.contour.mean * m.contour.length;
                pool.contourWithin += m.contour.within * m.contour.length;
                pool.contourLength += m.contour.length;
            }
        }
    }
    Json summary = Json::array();
    const std::string label = group == "fresh" ? "**all fresh**" : "**all**";
    for (const auto& name : methodOrder) {
        const Pool& pool = pooled[name];
        const ErrorStats st = errorStats(pool.points);
        md << "| " << label << " | " << st.count << " | **" << name << "** | " << num(st.mean) << " | " << num(st.median)
           << " | " << num(st.p95) << " | " << num(st.max) << " | ";
        if (cols.centres)
            md << (pool.centreCount > 0 ? num(pool.centreSum / pool.centreCount) + " | " +
                                              num(100 * pool.centreWithin / pool.centreCount, 1) + " % | "
                                        : " | | ");
        if (cols.contour)
            md << (pool.contourLength > 0 ? num(pool.contourSum / pool.contourLength) + " | " +
                                                num(100 * pool.contourWithin / pool.contourLength, 1) + " % | "
                                          : "- | - | ");
        if (cols.polygon) md << " | ";
        md << " | |\n";
        Json j{{"method", name},
               {"points", {{"count", st.count}, {"mean", st.mean}, {"median", st.median}, {"p95", st.p95}, {"max", st.max}}},
               {"contourMean", pool.contourLength > 0 ? pool.contourSum / pool.contourLength : -1.0},
               {"contourWithin1px", pool.contourLength > 0 ? pool.contourWithin / pool.contourLength : -1.0}};
        if (pool.centreCount > 0)
            j["centres"] = {{"count", pool.centreCount}, {"mean", pool.centreSum / pool.centreCount},
                            {"within5px", pool.centreWithin / pool.centreCount}};
        summary.push_back(j);
    }
    return summary;
}

/** Every method of the table on one labelled shot: ccap (timed @p reps times), ccap + layers (when the
truth has the keys' draw order and the rig no layers) or ccap, no layers (when the rig has them), ccap-paper, the simulated user, linear, LK and
DIS, each scored against the shot's truth on the same frames and points. */
void runMethods(ShotReport& rep, int reps, const BudgetCheck& overBudget) {
    ShotFiles& s = rep.files;
    const std::string& name = s.spec.name;
    PipelineOut ccapOut, paperOut;
    rep.methods.push_back(runCcap("ccap", s, reps, ccapOut));
    if (!s.labelled) return;
    // The same pipeline with the other answer to "did the person label the layers": with them (from the
    // truth's draw order on the keys) when the rig has none, without them when it has.
    const std::map<int, std::vector<int>> layers = keyLayersFromTruth(s.truth);
    const bool addLayers = s.shotData.keyLayers.empty() && !layers.empty();
    if (g.layersRow && (addLayers || !s.shotData.keyLayers.empty())) {
        const std::string method = addLayers ? "ccap + layers" : "ccap, no layers";
        progress("  " + method);
        // A copy of the rig in the work folder, plates made absolute.
        ShotFiles other = s;
        const std::string dir = (fs::path(s.dir) / methodFolder(method)).string();
        fs::create_directories(dir);
        RigLabels lab = readRigFile(s.rig);
        lab.plates = resolveRelativeTo(s.rig, lab.plates);
        lab.layers = addLayers ? layers : std::map<int, std::vector<int>>{};
        other.rig = (fs::path(dir) / "rig.json").string();
        other.shot = (fs::path(dir) / "shot.json").string();
        other.labelled = false;
        writeJsonAtomic(other.rig, rigToJson(lab));
        PipelineOut otherOut;
        rep.methods.push_back(runCcap("ccap", other, 1, otherOut, true, method));
    }
    progress("  ccap-paper");
    rep.methods.push_back(runCcap("ccap-paper", s, 1, paperOut));
    if (ccapOut.solvedOk && g.user) {
        progress("  simulated user on ccap");
        rep.methods.push_back(simulateUser("ccap", s, ccapOut));
    }
    if (paperOut.solvedOk && g.user &&
        std::find(g.userPaperShots.begin(), g.userPaperShots.end(), name) != g.userPaperShots.end() &&
        !overBudget("simulated user on ccap-paper (" + name + ")")) {
        progress("  simulated user on ccap-paper");
        rep.methods.push_back(simulateUser("ccap-paper", s, paperOut));
    }
    // Baselines.
    progress("  baselines");
    PlateSequence seq(s.truth.plates, s.truth.firstFrame, s.truth.lastFrame);
    std::map<int, cv::Mat> greys;
    for (int f = s.truth.firstFrame; f <= s.truth.lastFrame; ++f) {
        cv::Mat gr;
        cv::cvtColor(seq.readWorking(f), gr, cv::COLOR_BGR2GRAY);
        greys[f] = gr;
    }
    GreyLoader grey = [&](int f) { return greys.at(f); };
    for (const char* b : {"linear", "lk", "dis"}) rep.methods.push_back(runBaseline(b, s, grey));
    try {
        comparisonSheet(s, rep.methods, (fs::path(s.dir) / "compare.png").string());
    } catch (const std::exception& e) {
        progress(std::string("comparison sheet: ") + e.what());
    }
    Json mj = Json::array();
    for (const auto& m : rep.methods) mj.push_back(methodJson(m, s.frames));
    rep.json["methods"] = mj;
}

/** A shot of shared/real or shared/realmotion, read in place: labelled into the work folder (the
shot's own folder stays untouched), its truth read against the SHOT.json ccap-label wrote. */
ShotReport loadSharedShot(const std::string& group, const fs::path& shotDir) {
    ShotReport rep;
    ShotFiles& s = rep.files;
    s.group = group;
    s.spec.name = shotDir.filename().string();
    s.spec.preset = group;
    s.dir = (fs::path(g.work) / group / s.spec.name).string();
    fs::remove_all(s.dir);
    fs::create_directories(s.dir);
    s.rig = (shotDir / "rig.json").string();
    s.truthPath = (shotDir / (group == "real" ? "truth_frames.json" : "truth.json")).string();
    s.shot = (fs::path(s.dir) / "shot.json").string();
    rep.json = {{"name", s.spec.name}, {"group", group}, {"rig", s.rig}, {"truth", s.truthPath}};
    StageRun st = labelShot(s, 1, (fs::path(s.dir) / "log.txt").string());
    if (!st.ok) throw std::runtime_error("ccap-label " + st.error);
    s.truth = group == "real" ? readLabelledTruth(s.truthPath, s.shotData) : readLottieTruth(s.truthPath, s.shotData);
    s.frames = s.shotData.numFrames();
    s.spec.width = s.shotData.imageSize.width;
    s.spec.height = s.shotData.imageSize.height;
    s.spec.frames = s.frames;
    const std::vector<int> scored = intermediateFrames(s.truth);
    rep.json.update({{"frames", s.frames}, {"size", {s.spec.width, s.spec.height}}, {"keys", s.truth.keys},
                     {"points", s.truth.rig.numPoints()}, {"parts", s.truth.rig.numParts()}, {"scoredFrames", scored},
                     {"scoredPoints", s.truth.rig.numPoints() * static_cast<int>(scored.size())},
                     {"label", stageJson(st, s.frames)}});
    return rep;
}

const std::vector<std::string> kSections = {"synthetic", "real", "realmotion", "speed", "scaling", "kernels"};
using SpeedRuns = std::map<std::string, std::vector<Json>>;  // resolution -> per-run stage timings

//! One run: its clock, what a tight budget skipped, and what the command line made of it.
struct Run {
    std::chrono::steady_clock::time_point start;
    double loadStart = 0;
    std::vector<std::string> skipped;
    std::string freshArg;     // --fresh's SEED as given
    std::string commandLine;  // what the report's first line says was run, beyond bench/run
    bool partial = false;     // some sections or shots, not the whole report
    uint64_t freshBase = 0;   // the fresh draw's seeds start here

    bool overBudget(const std::string& what) {
        if (g.budgetMinutes > 0 && secondsSince(start) > 60 * g.budgetMinutes) {
            skipped.push_back(what);
            progress("time budget spent: skipping " + what);
            return true;
        }
        return false;
    }
    BudgetCheck budgetCheck() {
        return [this](const std::string& what) { return overBudget(what); };
    }
};

bool inSection(const std::string& name) {
    return std::find(g.sections.begin(), g.sections.end(), name) != g.sections.end();
}

bool selectedShot(const std::string& name) {
    return g.only.empty() || std::find(g.only.begin(), g.only.end(), name) != g.only.end();
}

void addOptions(CLI::App& app, Run& run) {
    std::string& freshArg = run.freshArg;
    app.add_flag("--quick", g.quick, "A small subset: 3 shots, no 4K, short scaling (a few minutes)");
    app.add_option("--tools", g.toolsDir, "Folder of the ccap-* tools")->capture_default_str();
    app.add_option("--kernels", g.kernels, "The ccap-bench-kernels executable")->capture_default_str();
    app.add_option("--source", g.sourceDir, "Source tree (for the commit)")->capture_default_str();
    app.add_option("--work", g.work, "Scratch folder for shots and outputs (default: <build>/bench-work)");
    app.add_option("--markdown", g.markdown, "Markdown report to write (default: <source>/docs/benchmarks.md; quick: <work>/benchmarks-quick.md)");
    app.add_option("--results", g.jsonDir, "Folder for the JSON results (default: <source>/bench/results)");
    app.add_option("-j,--threads", g.threads, "-j passed to every stage")->capture_default_str();
    app.add_option("--repeats", g.repeats, "Runs per timed stage, median reported (default 3, quick 1)");
    app.add_option("--tau", g.tau, "Simulated user: pin tolerance, px at 540 lines")->capture_default_str();
    app.add_option("--radius", g.radius, "Simulated user: centre tolerance r, px at 540 lines")->capture_default_str();
    app.add_option("--user-rounds", g.userRounds, "Simulated user: pin rounds at most (default 4, quick 3)");
    app.add_option("--user-budget", g.userBudget, "Simulated user: pins at most this share of intermediate points")
        ->capture_default_str();
    app.add_option("--user-policy", g.userPolicy,
                   "worst (the worst points, one per intermediate frame's worth, per round) or single (one per round)")
        ->check(CLI::IsMember({"worst", "single"}))
        ->capture_default_str();
    app.add_option("--user-paper", g.userPaperShots, "Shots on which the simulated user also runs on the paper mode")
        ->capture_default_str();
    app.add_flag("!--no-speed", g.speed, "Skip the 1080p/2160p speed runs");
    app.add_flag("!--no-scaling", g.scaling, "Skip the solve scaling runs");
    app.add_flag("!--no-kernels", g.runKernels, "Skip the Google Benchmark kernels");
    app.add_option("--only", g.only, "Run only these shots (names), in any section");
    app.add_option("--sections", g.sections,
                   "Run only these sections, comma-separated: synthetic (the generator's shots, accuracy and user "
                   "effort), real (shared/real), realmotion (shared/realmotion), speed, scaling, kernels "
                   "(default: all; --quick: synthetic,speed,scaling,kernels)")
        ->delimiter(',')
        ->check(CLI::IsMember(kSections));
    app.add_option("--shared", g.shared, "The shared/ folder holding real/ and realmotion/ (default: <source>/../shared)");
    app.add_option("--fresh", freshArg,
                   "Also run a fresh draw of generator seeds, one per synthetic kind, from SEED (default: the date, "
                   "YYYYMMDD); reported beside the fixed seeds, never used for a decision")
        ->expected(0, 1)
        ->default_str("");
    app.add_flag("!--no-user", g.user, "Skip the simulated user (its re-solves are the slowest part)");
    app.add_flag("!--no-layers", g.layersRow,
                 "Skip the `ccap + layers` (realmotion) and `ccap, no layers` (synthetic) rows: a second pipeline run per shot");
    app.add_flag("--update", g.update,
                 "With --sections: replace those sections of docs/benchmarks.md and bench/results/latest.json, "
                 "keeping the others as the previous run wrote them");
    app.add_option("--missing", g.missing, "Tools that did not build (reported as missing, not run)");
    app.add_option("--budget", g.budgetMinutes,
                   "Minutes after which the optional sections (paper-mode user, 1080p/2160p speed, scaling, "
                   "kernels) are skipped and reported as such (0: no limit)")
        ->capture_default_str();
}

std::string commandLineOf(const CLI::App& app, const std::string& freshArg) {
    std::string commandLine;
    if (app.count("--sections") > 0) {
        commandLine += " --sections ";
        for (size_t i = 0; i < g.sections.size(); ++i) commandLine += (i ? "," : "") + g.sections[i];
    }
    for (size_t i = 0; i < g.only.size(); ++i) commandLine += (i ? " " : " --only ") + g.only[i];
    if (g.fresh) commandLine += " --fresh" + (freshArg.empty() ? std::string() : " " + freshArg);
    if (!g.user) commandLine += " --no-user";
    if (!g.layersRow) commandLine += " --no-layers";
    if (g.update) commandLine += " --update";
    return commandLine;
}

//! What the parsed command line implies for g; 0 when the run goes on, else its exit status.
int settleOptions(const CLI::App& app, Run& run) {
    const std::string& freshArg = run.freshArg;
    if (app.count("--fresh") > 0) {
        g.fresh = true;
        if (!freshArg.empty()) {
            try {
                size_t used = 0;
                g.freshBase = std::stoull(freshArg, &used);
                if (used != freshArg.size()) throw std::invalid_argument(freshArg);
            } catch (const std::exception&) {
                std::cerr << "ccap-bench: --fresh: expected a whole number, got \"" << freshArg << "\"\n";
                return 2;
            }
        }
    }
    if (g.sections.empty())
        g.sections = g.quick ? std::vector<std::string>{"synthetic", "speed", "scaling", "kernels"} : kSections;
    run.partial = g.sections.size() < kSections.size() || !g.only.empty();
    const bool partial = run.partial;
    if (g.update && (!g.only.empty() || g.quick || !partial)) {
        std::cerr << "ccap-bench: --update: only with --sections (and without --only or --quick, which would drop "
                     "shots from the report)\n";
        return 2;
    }
    run.commandLine = commandLineOf(app, freshArg);
    g.speed = g.speed && inSection("speed");
    g.scaling = g.scaling && inSection("scaling");
    g.runKernels = g.runKernels && inSection("kernels");
    if (g.shared.empty()) g.shared = (fs::path(g.sourceDir) / ".." / "shared").lexically_normal().string();

    if (g.work.empty()) g.work = (fs::path(g.toolsDir).parent_path() / "bench-work").string();
    // A quick run is a smoke test, and a run of some sections or shots is not the whole report: neither
    // replaces the committed one unless --markdown says so.
    if (g.markdown.empty())
        g.markdown = g.quick     ? (fs::path(g.work) / "benchmarks-quick.md").string()
                     : partial && !g.update ? (fs::path(g.work) / "benchmarks-sections.md").string()
                             : (fs::path(g.sourceDir) / "docs" / "benchmarks.md").string();
    if (g.jsonDir.empty()) g.jsonDir = (fs::path(g.sourceDir) / "bench" / "results").string();
    if (g.repeats <= 0) g.repeats = g.quick ? 1 : 3;
    return 0;
}

/** The generator's shots of this run (the fresh draw after the fixed seeds); @p speedSource gets the
selected fixed shots the speed runs pick from, whether or not the synthetic section runs. */
std::vector<ShotSpec> syntheticShots(uint64_t freshBase, std::vector<ShotSpec>& speedSource) {
    // The shots: six kinds and a middle-key shot at 960x540 (accuracy and speed), the same at
    // 1920x1080 (speed) and one at 3840x2160 (speed).
    std::vector<ShotSpec> shots = {
        {"easy", "easy", 12, 101},          {"fast", "fast", 12, 102},     {"occlusion", "occlusion", 12, 103},
        {"clutter", "clutter", 12, 104},    {"noisy", "noisy", 12, 105},   {"nonhuman", "nonhuman", 12, 106},
        {"midkey", "sample", 17, 107, 960, 540, true},
    };
    if (g.quick) shots = {shots[0], shots[2], shots[6]};
    std::vector<ShotSpec> freshShots;
    if (g.fresh) {
        const std::vector<uint64_t> seeds = freshSeeds(freshBase, shots.size());
        for (size_t i = 0; i < shots.size(); ++i) {
            ShotSpec f = shots[i];
            f.name += "-fresh";
            f.seed = seeds[i];
            f.fresh = true;
            freshShots.push_back(f);
        }
    }
    for (const auto& s : shots)
        if (selectedShot(s.name)) speedSource.push_back(s);
    shots.insert(shots.end(), freshShots.begin(), freshShots.end());
    {
        std::vector<ShotSpec> keep;
        for (const auto& s : shots)
            if (inSection("synthetic") && selectedShot(s.name)) keep.push_back(s);
        shots = keep;
    }
    return shots;
}

Json resultsHeader(const std::vector<ShotSpec>& shots, uint64_t freshBase) {
    Json results;
    results["ccap"] = "bench";
    results["version"] = 1;
    const std::string commit = shell("git -C '" + g.sourceDir + "' rev-parse --short HEAD");
    const bool dirty = !shell("git -C '" + g.sourceDir + "' status --porcelain --untracked-files=no").empty();
    results["commit"] = commit + (dirty ? "+dirty" : "");
    results["date"] = isoNow();
    results["machine"] = machineJson();
    results["options"] = {{"quick", g.quick}, {"threads", g.threads}, {"repeats", g.repeats}, {"tau540", g.tau},
                          {"r540", g.radius}, {"userPolicy", g.userPolicy}, {"userBudget", g.userBudget},
                          {"userRounds", g.userRounds > 0 ? g.userRounds : (g.quick ? 3 : 4)}, {"user", g.user}, {"layersRow", g.layersRow},
                          {"sections", g.sections}, {"only", g.only}, {"shared", g.shared}};
    if (g.fresh) {
        Json fj{{"base", freshBase}, {"from", g.freshBase > 0 ? "--fresh" : "date"}};
        for (const auto& sp : shots)
            if (sp.fresh) fj["seeds"][sp.preset + (sp.middleKey ? " (middle key)" : "")] = sp.seed;
        results["fresh"] = fj;
    }
    return results;
}

void recordSpeed(std::vector<Json>& runs, const std::string& shot, const MethodResult& m, int frames,
                 const DecodeTimes& decode) {
    for (const auto& st : m.stages)
        runs.push_back({{"shot", shot}, {"stage", st.stage}, {"ok", st.ok}, {"spf", st.run.seconds / frames},
                        {"peakMiB", st.run.peakMiB}, {"decode", decode.decode}, {"working", decode.working},
                        {"error", st.error}});
}

//! Accuracy at 960x540: every method on every generated shot.
void runSynthetic(const std::vector<ShotSpec>& shots, Run& run, std::vector<ShotReport>& reports,
                  SpeedRuns& speedRuns) {
    for (const ShotSpec& spec : shots) {
        ShotReport rep;
        progress("shot " + spec.name + " (" + spec.preset + ", " + std::to_string(spec.frames) + " frames)");
        try {
            rep.files = generate(spec, (fs::path(g.work) / "540" / spec.name).string());
        } catch (const std::exception& e) {
            progress(std::string("generator failed: ") + e.what());
            g_failed = true;
            continue;
        }
        ShotFiles& s = rep.files;
        s.group = spec.fresh ? "fresh" : "synthetic";
        // Timing repeats on the first shot only (the median), single runs elsewhere.
        const int reps = &spec == &shots.front() ? g.repeats : 1;
        rep.decode = decodeFloor(s, 3);
        runMethods(rep, reps, run.budgetCheck());
        if (!s.labelled) {
            reports.push_back(rep);
            continue;
        }
        rep.json.update({{"name", spec.name}, {"group", s.group}, {"preset", spec.preset}, {"seed", spec.seed}, {"frames", s.frames},
                    {"size", {spec.width, spec.height}}, {"keys", s.truth.keys},
                    {"points", s.truth.rig.numPoints()}, {"parts", s.truth.rig.numParts()},
                    {"intermediatePoints", s.truth.rig.numPoints() * static_cast<int>(intermediateFrames(s.truth).size())},
                    {"decodeSecondsPerFrame", rep.decode.decode}, {"readWorkingSecondsPerFrame", rep.decode.working}, {"generateSeconds", s.generateSeconds}});
        const MotionStats ms = motionStats(s.synth);
        rep.json["motion"] = {{"meanStep", ms.meanStep}, {"p95Step", ms.p95Step}, {"maxStep", ms.maxStep}};
        // Speed record of the default pipeline at this size (the fixed seeds, as in every report).
        for (const auto& m : rep.methods)
            if (m.method == "ccap" && !spec.fresh) recordSpeed(speedRuns["960x540"], spec.name, m, s.frames, rep.decode);
        reports.push_back(rep);
        progress("  done, " + num(secondsSince(run.start), 0) + " s so far");
    }
}

//! Real footage and real motion (shared/real, shared/realmotion), read in place.
void runShared(Run& run, std::vector<ShotReport>& reports) {
    for (const std::string group : {"real", "realmotion"}) {
        if (!inSection(group)) continue;
        const fs::path root = fs::path(g.shared) / group;
        std::vector<fs::path> dirs;
        std::error_code ec;
        for (const auto& e : fs::directory_iterator(root, ec))
            if (e.is_directory() && fs::exists(e.path() / "rig.json") && selectedShot(e.path().filename().string()))
                dirs.push_back(e.path());
        if (ec) {
            progress("cannot read " + root.string() + ": " + ec.message());
            g_failed = true;
            continue;
        }
        std::sort(dirs.begin(), dirs.end());
        for (const fs::path& dir : dirs) {
            progress(group + " shot " + dir.filename().string());
            ShotReport rep;
            try {
                rep = loadSharedShot(group, dir);
            } catch (const std::exception& e) {
                progress(std::string("cannot load it: ") + e.what());
                g_failed = true;
                continue;
            }
            runMethods(rep, 1, run.budgetCheck());
            reports.push_back(rep);
            progress("  done, " + num(secondsSince(run.start), 0) + " s so far");
        }
    }
}

//! Speed at 1920x1080 and 3840x2160.
void runSpeed(const std::vector<ShotSpec>& speedSource, Run& run, SpeedRuns& speedRuns) {
    std::vector<ShotSpec> big;
    // To fit the run in ~20 minutes on 2 cores: two of the shots at 1080p, and a 6-frame version
    // of the first at 2160p (docs/benchmarks.md says so).
    for (ShotSpec s : speedSource) {
        if (s.name != "easy" && s.name != "nonhuman") continue;
        s.width = 1920;
        s.height = 1080;
        big.push_back(s);
        if (s.name == "easy" && !g.quick) {  // 2160p right after, so a tight budget drops 1080p first
            s.width = 3840;
            s.height = 2160;
            s.frames = 6;
            big.push_back(s);
        }
    }
    if (g.quick && big.size() > 1) big.resize(1);
    for (const ShotSpec& spec : big) {
        const std::string res = std::to_string(spec.width) + "x" + std::to_string(spec.height);
        if (run.overBudget("speed " + spec.name + " at " + res)) continue;
        progress("speed " + spec.name + " at " + res);
        try {
            ShotFiles s = generate(spec, (fs::path(g.work) / std::to_string(spec.height) / spec.name).string());
            const int reps = 1;
            const DecodeTimes decode = decodeFloor(s, 3);
            PipelineOut po;
            MethodResult m = runCcap("ccap", s, reps, po);
            recordSpeed(speedRuns[res], spec.name, m, s.frames, decode);
            if (m.ok) {
                speedRuns[res].back()["pointsMean"] = m.points.mean;
            }
        } catch (const std::exception& e) {
            progress(std::string("speed run failed: ") + e.what());
            g_failed = true;
        }
        progress("  " + num(secondsSince(run.start), 0) + " s so far");
    }
}

std::vector<ScalePoint> runScaling(Run& run) {
    std::vector<ScalePoint> scale;
    const std::vector<int> copies = g.quick ? std::vector<int>{1, 2} : std::vector<int>{1, 3, 10};
    const std::vector<int> lengths = g.quick ? std::vector<int>{16, 32} : std::vector<int>{16, 50, 200};
    const int maxIt = 20;
    for (int c : copies) {
        if (run.overBudget("scaling " + std::to_string(c) + "x points")) continue;
        progress("scaling: " + std::to_string(c) + "x points");
        scale.push_back(scaleRun("points", 16, c, (fs::path(g.work) / "scale" / ("p" + std::to_string(c))).string(),
                                 480, 270, maxIt));
    }
    for (int n : lengths) {
        if (run.overBudget("scaling " + std::to_string(n) + " frames")) continue;
        progress("scaling: " + std::to_string(n) + " frames");
        scale.push_back(scaleRun("frames", n, 1, (fs::path(g.work) / "scale" / ("f" + std::to_string(n))).string(),
                                 480, 270, maxIt));
    }
    return scale;
}

void writeHeader(std::ostream& md, const Json& results, const Run& run) {
    const std::string& commandLine = run.commandLine;
    const bool partial = run.partial;
    const double loadStart = run.loadStart;
    const double loadEnd = loadAverage();
    md << "# Benchmarks\n\n"
       << "Generated by `bench/run" << (g.quick ? " --quick" : "") << commandLine << "` (ccap-bench); do not edit by hand. "
       << "Commit `" << results["commit"].get<std::string>() << "`, " << results["date"].get<std::string>() << ", "
       << results["machine"]["cpu"].get<std::string>() << " (" << std::thread::hardware_concurrency() << " cores, "
       << results["machine"]["memory"].get<std::string>() << "), load average " << num(loadStart, 1) << " at start, "
       << num(loadEnd, 1) << " at end; stages run with `-j " << g.threads << "`, " << g.repeats
       << " run(s) per timed stage (median). Raw numbers: `bench/results/latest"
       << (g.quick ? "-quick" : partial && !g.update ? "-sections" : "") << ".json`. "
       << "How each number is measured: [below](#what-is-measured).\n\n";
}

bool hasGroup(const std::vector<ShotReport>& reports, const std::string& group) {
    return std::any_of(reports.begin(), reports.end(), [&](const ShotReport& r) { return r.files.group == group; });
}

//! Accuracy on the generator's shots, one row per shot and method, and the user effort there.
void writeSyntheticAccuracy(std::ostream& md, Json& results, const std::vector<ShotReport>& reports,
                            const std::vector<ShotSpec>& shots, uint64_t freshBase) {
    const auto inGroup = [&](const std::string& gname) { return hasGroup(reports, gname); };
    if (inGroup("synthetic") || inGroup("fresh")) {
        md << "## Accuracy on intermediate frames (960x540)\n\n"
           << "Control-point error against the true positions, and contour error of the snapped curves "
              "(ccap-snap run on every method's points) against the true drawn curves. "
              "`user` columns: the simulated user's effort (paper Table 1 ratio) and re-solves.";
        if (results.contains("fresh")) {
            md << " Rows `-fresh`: the same kinds on a fresh draw of seeds (base " << freshBase << ", "
               << (g.freshBase > 0 ? "given with `--fresh`" : "from the date") << "):";
            for (const auto& sp : shots)
                if (sp.fresh) md << " " << sp.name << " " << sp.seed << ";";
            md << " never used for a decision ([protocol](#protocol)).";
        }
        md << "\n\n";
        TableColumns cols;
        cols.polygon = true;
        results["summary"] = accuracyTable(md, reports, "synthetic", cols);
        if (inGroup("fresh")) results["summaryFresh"] = accuracyTable(md, reports, "fresh", cols, false);
    }
    // User effort.
    userTable(md, reports, {"synthetic", "fresh"}, "\n## User effort (paper Table 1 measure)\n\n");

}

void writeSharedAccuracy(std::ostream& md, Json& results, const std::vector<ShotReport>& reports) {
    const auto inGroup = [&](const std::string& gname) { return hasGroup(reports, gname); };
    if (inGroup("real")) {
        md << "\n## Real footage (hand-labelled, `shared/real`)\n\n"
           << "Three shots of real cartoon footage (`../shared/real`, README there), keys first and last, "
              "no `layers`; control points labelled by hand on some intermediate plates (to about 1-1.5 px across "
              "a line, 3-5 px along a flat outline). Every method is scored on exactly those frames and all their "
              "points; no centres or curves are known, so no centre or contour error. The simulated user can only "
              "pin points on the labelled frames. Evaluation material: never used for a decision "
              "([protocol](#protocol)).\n\n";
        TableColumns cols;
        cols.contour = false;
        cols.polygon = false;
        results["real"] = {{"summary", accuracyTable(md, reports, "real", cols)}};
        userTable(md, reports, {"real"}, "\n### User effort, real footage\n\n");
    }
    if (inGroup("realmotion")) {
        md << "\n## Real motion (designer-made Lottie animation, `shared/realmotion`)\n\n"
           << "Eight shots rendered from community Lottie character animations (`../shared/realmotion`, README "
              "there; two are degraded `_scan` copies), 960x540, keys first and last, no "
              "`layers` in the rigs; exact truth on every frame. Point error on every intermediate frame; centre "
              "error of the pretracked `CENTERS.json` centres against the true part centres (both the mean of the "
              "part's points; within 5 px at 540 lines); contour error of the snapped curves against the true "
              "curves on the segments that are inked and at least "
           << num(100 * kVisibleShare, 0)
           << " % visible on that frame. `ccap + layers`: the default pipeline with the truth's draw order on "
              "the keys given as RIG.json `layers` (a copy of the rig in the work folder), what a person who "
              "labels the depth order would give. Only funky_chicken, acrobatics and jojo_the_bird may be used "
              "for tuning ([protocol](#protocol)).\n\n";
        TableColumns cols;
        cols.centres = true;
        cols.polygon = false;
        results["realmotion"] = {{"summary", accuracyTable(md, reports, "realmotion", cols)}};
        userTable(md, reports, {"realmotion"}, "\n### User effort, real motion\n\n");
    }
}

std::string ratioCell(double v) { return v < 10 ? num(v, 1) : num(v, 0); }

//! One row of the speed table (medians over the runs at one size) and its JSON.
Json speedRow(std::ostream& md, const std::string& res, const std::vector<Json>& runs) {
    const auto ratio = ratioCell;
    std::set<std::string> shotNames;
    std::vector<double> decodes, workings;
    std::map<std::string, std::vector<double>> spf;
    std::map<std::string, double> peak;
    std::map<std::string, std::string> broken;
    for (const auto& r : runs) {
        shotNames.insert(r["shot"].get<std::string>());
        decodes.push_back(r["decode"].get<double>());
        workings.push_back(r["working"].get<double>());
        const std::string st = r["stage"].get<std::string>();
        if (!r["ok"].get<bool>()) {
            broken[st] = r["error"].get<std::string>();
            continue;
        }
        spf[st].push_back(r["spf"].get<double>());
        peak[st] = std::max(peak[st], r["peakMiB"].get<double>());
    }
    const double dec = median(decodes), work = median(workings);
    md << "| " << res << " | " << shotNames.size() << " | " << num(dec, 4) << " | " << num(work, 4) << " ("
       << ratio(work / dec) << "x) | ";
    Json sj{{"decodeSecondsPerFrame", dec}, {"readWorkingSecondsPerFrame", work},
            {"shots", std::vector<std::string>(shotNames.begin(), shotNames.end())}};
    for (const auto& st : kStages) {
        if (spf[st].empty()) {
            md << (broken.count(st) ? "**broken**" : "-") << " | ";
            continue;
        }
        const double v = median(spf[st]);
        md << num(v, 3) << " (" << ratio(v / dec) << "x) | ";
        sj[st] = {{"secondsPerFrame", v}, {"ratioToDecode", v / dec}, {"peakMiB", peak[st]}};
    }
    for (size_t i = 0; i < kStages.size(); ++i)
        md << (i ? " / " : "") << (peak.count(kStages[i]) ? num(peak[kStages[i]], 0) : "-");
    md << " |\n";
    sj["runs"] = runs;
    return sj;
}

//! Speed and memory of the stages, and the baselines' own time at 540; the JSON of results["speed"].
Json writeSpeedSection(std::ostream& md, const SpeedRuns& speedRuns, const std::vector<ShotReport>& reports) {
    Json speedJson = Json::object();
    if (!speedRuns.empty())
    md << "\n## Speed and memory of the stages\n\n"
       << "Wall time per frame of each whole tool process (`-j " << g.threads
       << "`), median over every shot and repeat at that size; in brackets the ratio to decoding the plates "
          "(OpenImageIO `read_image` to 8 bits, in-process, the floor) measured in the same run; `readWorking` is "
          "ccap's own plate read (PlateSequence::readWorking: 8-bit BGR, straight from 8-bit sRGB files, through float and colour conversion otherwise) that every "
          "stage calls; peak resident memory of each process (`/usr/bin/time`, largest over the runs).\n\n"
       << "| size | shots | decode s/frame | readWorking | label | pretrack | solve | snap | peak MiB label / pretrack / solve / snap |\n"
       << "|---|---|---|---|---|---|---|---|---|\n";
    std::vector<std::string> sizes;
    for (const auto& kv : speedRuns) sizes.push_back(kv.first);
    std::sort(sizes.begin(), sizes.end(), [](const std::string& a, const std::string& b) {
        return std::stoi(a) < std::stoi(b);  // by width
    });
    for (const std::string& res : sizes) speedJson[res] = speedRow(md, res, speedRuns.at(res));
    // Baselines' own time at 540.
    {
        std::map<std::string, std::vector<double>> b;
        for (const ShotReport& r : reports)
            if (r.files.group == "synthetic")
            for (const auto& m : r.methods)
                if (m.seconds > 0) b[m.method].push_back(m.seconds / r.files.frames);
        if (!b.empty()) {
            md << "\nBaselines in-process at 960x540 (s/frame, median over shots, plates already decoded):";
            for (const auto& [k, v] : b) md << " " << k << " " << num(median(v), 4) << ";";
            md << "\n";
        }
    }
    return speedJson;
}

void writeScalingSection(std::ostream& md, const std::vector<ScalePoint>& scale, Json& results) {
    if (scale.empty()) return;
    md << "\n## Solve scaling\n\n"
       << "`ccap-solve -j 1 --max-iterations 20` (per stage) on a 480x270 `easy` shot, keys first and last, fields "
          "from Canny without prefilter and the true centres (only the solve is measured). Points grow by copying the "
          "rig (the copies overlap, so each converges like the original); frames by longer shots. Exponent b of "
          "time ~ size^b by least squares on logs.\n\n"
       << "| axis | copies | frames | points | unknowns | seconds | iterations | ms / iteration |\n"
       << "|---|---|---|---|---|---|---|---|\n";
    Json sj = Json::array();
    std::map<std::string, std::array<std::vector<double>, 3>> fit;  // size, seconds, per-iteration
    for (const auto& sp : scale) {
        md << "| " << sp.axis << " | " << sp.copies << " | " << sp.frames << " | ";
        if (!sp.ok) {
            std::string e = sp.error;
            for (char& c : e)
                if (c == '|') c = ' ';
            md << "**broken**: " << e.substr(0, 80) << " | | | | |\n";
            sj.push_back({{"axis", sp.axis}, {"copies", sp.copies}, {"frames", sp.frames}, {"error", sp.error}});
            continue;
        }
        const double perIt = sp.iterations > 0 ? sp.seconds / sp.iterations : 0;
        md << sp.points << " | " << sp.unknowns << " | " << num(sp.seconds, 2) << " | " << sp.iterations << " | "
           << num(1000 * perIt, 1) << " |\n";
        const double size = sp.axis == "points" ? sp.points : sp.frames;
        fit[sp.axis][0].push_back(size);
        fit[sp.axis][1].push_back(sp.seconds);
        fit[sp.axis][2].push_back(perIt);
        sj.push_back({{"axis", sp.axis}, {"copies", sp.copies}, {"frames", sp.frames}, {"points", sp.points},
                      {"unknowns", sp.unknowns}, {"seconds", sp.seconds}, {"iterations", sp.iterations},
                      {"secondsPerIteration", perIt}});
    }
    Json ex = Json::object();
    md << "\n";
    for (const auto& [axis, v] : fit) {
        const double bt = fitPowerExponent(v[0], v[1]), bi = fitPowerExponent(v[0], v[2]);
        md << "Exponent over " << axis << ": total time b = " << num(bt, 2) << ", time per iteration b = " << num(bi, 2)
           << ".  ";
        ex[axis] = {{"total", bt}, {"perIteration", bi}};
    }
    md << "\n";
    results["scaling"] = {{"runs", sj}, {"exponents", ex}};
}

void writeKernelsSection(std::ostream& md, const Json& kernels, Json& results) {
    if (kernels.is_null()) return;
    md << "\n## Kernels (Google Benchmark, `ccap-bench-kernels`)\n\n";
    if (kernels.contains("error")) {
        md << "**broken**: " << kernels["error"].get<std::string>() << "\n";
    } else {
        md << "| kernel | real time | CPU time | iterations |\n|---|---|---|---|\n";
        for (const auto& b : kernels["benchmarks"])
            md << "| `" << b["name"].get<std::string>() << "` | " << num(b["realTime"].get<double>(), 3) << " "
               << b["unit"].get<std::string>() << " | " << num(b["cpuTime"].get<double>(), 3) << " "
               << b["unit"].get<std::string>() << " | " << b["iterations"].get<long long>() << " |\n";
    }
    results["kernels"] = kernels;
}

//! The closing line (what ran, how long, what the budget skipped) and the notes of bench/benchmarks_notes.md.
void writeRunLine(std::ostream& md, Json& results, const Run& run) {
    const std::string& commandLine = run.commandLine;
    const std::vector<std::string>& skipped = run.skipped;
    // The explanation lives in bench/benchmarks_notes.md and is appended verbatim.
    std::string notes;
    {
        std::ifstream in(fs::path(g.sourceDir) / "bench" / "benchmarks_notes.md");
        std::stringstream ss;
        ss << in.rdbuf();
        notes = ss.str();
    }
    md << (run.partial ? "\nThis run (" + commandLine.substr(commandLine.empty() ? 0 : 1) + "): " : std::string("\nWhole run: "))
       << num(secondsSince(run.start), 0) << " s" << (g_failed ? "; **some method failed (exit 1)**" : "")
       << ".";
    if (!skipped.empty()) {
        md << " Skipped after the " << num(g.budgetMinutes, 0) << "-minute budget (`--budget`):";
        for (size_t i = 0; i < skipped.size(); ++i) md << (i ? "; " : " ") << skipped[i];
        md << ".";
    }
    results["skipped"] = skipped;
    md << "\n\n" << notes;
}

/** --update: the previous report and results keep every section this run did not make; @p report
becomes the merged report, and the merged results are returned. */
Json mergeWithPrevious(std::string& report, const Json& results) {
    Json mergedResults;
    std::string previous;
    {
        std::ifstream in(g.markdown);
        std::stringstream ss;
        ss << in.rdbuf();
        previous = ss.str();
    }
    // Say where the kept sections come from: the previous report's own first line.
    std::string kept = "a previous run";
    const size_t c = previous.find("Commit `");
    if (c != std::string::npos) kept = previous.substr(c, previous.find(',', previous.find(',', c) + 1) - c);
    std::string sections;
    for (size_t i = 0; i < g.sections.size(); ++i) sections += (i ? ", " : "") + g.sections[i];
    const size_t end = report.find("\n## ");
    report.insert(end == std::string::npos ? report.size() : end,
                  "This run made the sections " + sections + "; the others are kept from the previous report (" +
                      kept + ").\n");
    report = mergeReports(previous, report, kReportOrder);
    std::ifstream in(fs::path(g.jsonDir) / "latest.json");
    mergedResults = Json::parse(in, nullptr, false);
    if (mergedResults.is_discarded() || !mergedResults.is_object()) mergedResults = Json::object();
    const std::map<std::string, std::vector<std::string>> keysOf = {
        {"synthetic", {"shots", "summary", "summaryFresh", "fresh"}}, {"real", {"real"}}, {"realmotion", {"realmotion"}},
        {"speed", {"speed"}}, {"scaling", {"scaling"}}, {"kernels", {"kernels"}}};
    for (const std::string& sec : g.sections)
        for (const std::string& key : keysOf.at(sec)) {
            mergedResults.erase(key);
            if (results.contains(key)) mergedResults[key] = results[key];
        }
    Json run{{"sections", g.sections}};
    for (const char* key : {"commit", "date", "machine", "options", "seconds", "failed", "skipped"})
        run[key] = results.at(key);
    mergedResults["updated"].push_back(run);
    return mergedResults;
}

//! The markdown report and the JSON results (a dated copy and latest*.json); 1 when they cannot be written.
int writeOutputs(const std::string& report, const Json& results, const Json& mergedResults, bool partial) {
    try {
        fs::create_directories(fs::path(g.markdown).parent_path());
        writeFileAtomic(g.markdown, report);
        fs::create_directories(g.jsonDir);
        std::string stamp = results["date"].get<std::string>();
        for (char& c : stamp)
            if (c == ':') c = '-';
        const std::string tag = g.quick ? "-quick" : partial ? "-sections" : "";
        writeFileAtomic((fs::path(g.jsonDir) / ("bench-" + stamp + tag + ".json")).string(),
                        results.dump(1) + "\n");
        writeFileAtomic((fs::path(g.jsonDir) / ("latest" + (g.update ? std::string() : tag) + ".json")).string(),
                        (g.update ? mergedResults : results).dump(1) + "\n");
    } catch (const std::exception& e) {
        std::cerr << "ccap-bench: cannot write results: " << e.what() << "\n";
        return 1;
    }
    return 0;
}

}  // namespace

int main(int argc, char** argv) {
    CLI::App app{"ccap-bench: accuracy, user effort and speed of the ccap pipeline on synthetic shots"};
    Run run;
    addOptions(app, run);
    CLI11_PARSE(app, argc, argv);
    if (const int status = settleOptions(app, run)) return status;
    fs::create_directories(g.work);
    cv::setNumThreads(g.threads);
    run.start = std::chrono::steady_clock::now();
    run.loadStart = loadAverage();

    // The fresh draw: the same kinds, seeds from the date or --fresh SEED (never >= 1000 apart from them).
    run.freshBase = g.freshBase > 0 ? g.freshBase : dateSeed(std::time(nullptr));
    std::vector<ShotSpec> speedSource;
    const std::vector<ShotSpec> shots = syntheticShots(run.freshBase, speedSource);
    Json results = resultsHeader(shots, run.freshBase);

    std::vector<ShotReport> reports;
    SpeedRuns speedRuns;
    runSynthetic(shots, run, reports, speedRuns);
    runShared(run, reports);
    // Kernels first: cheap, and they should not be the part a tight budget drops.
    Json kernels;
    if (g.runKernels && !run.overBudget("kernels")) {
        progress("kernels");
        kernels = runKernels(g.work);
    }
    if (g.speed) runSpeed(speedSource, run, speedRuns);
    std::vector<ScalePoint> scale;
    if (g.scaling) scale = runScaling(run);

    std::ostringstream md;
    writeHeader(md, results, run);
    writeSyntheticAccuracy(md, results, reports, shots, run.freshBase);
    writeSharedAccuracy(md, results, reports);
    results["speed"] = writeSpeedSection(md, speedRuns, reports);
    writeScalingSection(md, scale, results);
    writeKernelsSection(md, kernels, results);

    Json sh = Json::array();
    for (const auto& r : reports) {
        if (r.files.group == "real" || r.files.group == "realmotion")
            results[r.files.group]["shots"].push_back(r.json);
        else
            sh.push_back(r.json);
    }
    results["shots"] = sh;
    results["seconds"] = secondsSince(run.start);
    results["failed"] = g_failed;
    writeRunLine(md, results, run);

    std::string report = md.str();
    Json mergedResults;
    if (g.update) mergedResults = mergeWithPrevious(report, results);
    std::cout << report;
    if (writeOutputs(report, results, mergedResults, run.partial) != 0) return 1;
    progress(std::string("wrote ") + g.markdown + " in " + num(secondsSince(run.start), 0) + " s");
    return g_failed ? 1 : 0;
}
