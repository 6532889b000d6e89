// ccap-solve end to end: files in, SOLVED.json out, byte-identical for any -j, pins, overlays,
// bad input refused with exit 2 and nothing written.
#include <gtest/gtest.h>

#include <opencv2/ccap/edges.hpp>
#include <opencv2/ccap/files.hpp>
#include <opencv2/ccap/pretrack.hpp>
#include <opencv2/ccap/sequence.hpp>
#include <opencv2/ccap/solver.hpp>

#include "support.hpp"
#include "support_solver.hpp"

using namespace cv::ccap;
using namespace ccap_test;

namespace {

//! A small synthetic shot on disk: plates, SHOT.json, fields, CENTERS.json.
struct ShotOnDisk {
    FixtureShot synth;
    std::string shot, centres, fields;
    explicit ShotOnDisk(const ScratchDir& dir) {
        FixtureParams p;
        p.size = {320, 180};
        p.frames = 9;
        p.keyEvery = 4;
        synth = makeFixtureShot(p);
        ensureDirectory(dir / "plates");
        Shot s = synth.shot;
        s.plates = dir / "plates/synth.####.png";
        s.rigPath = dir / "rig.json";
        for (const auto& [f, img] : synth.plates) writeImageAtomic(expandFramePattern(s.plates, f), img);
        shot = dir / "SHOT.json";
        writeShotFile(shot, s);
        fields = dir / "fields";
        ensureDirectory(fields);
        for (const auto& [f, d] : synth.fields) writeDistanceField(distanceFieldPath(fields, f), d, {});
        Centres c = synth.centres;
        c.shotPath = shot;
        c.fieldsDir = fields;
        for (const auto& part : s.rig.parts()) c.partNames.push_back(part.name);
        centres = dir / "CENTERS.json";
        writeCentresFile(centres, c);
    }
    std::vector<std::string> args(const std::string& out) const {
        return {shot, "--centers", centres, "--fields", fields, "-o", out, "-q"};
    }
};

std::vector<std::string> plus(std::vector<std::string> a, const std::vector<std::string>& b) {
    a.insert(a.end(), b.begin(), b.end());
    return a;
}

}  // namespace

TEST(ToolSolve, SolvesAndIsByteIdenticalForAnyThreadCount) {
    ScratchDir dir("tool_solve_basic");
    const ShotOnDisk d(dir);
    const std::string a = dir / "a/SOLVED.json", b = dir / "b/SOLVED.json";
    ensureDirectory(dir / "a");
    ensureDirectory(dir / "b");
    ToolRun r1 = runTool("ccap-solve", plus(d.args(a), {"-j", "1"}));
    ASSERT_EQ(r1.status, 0) << r1.err;
    ToolRun r2 = runTool("ccap-solve", plus(d.args(b), {"-j", "2"}));
    ASSERT_EQ(r2.status, 0) << r2.err;
    EXPECT_EQ(readFile(a), readFile(b));
    EXPECT_TRUE(fileExists(dir / "a/SOLVED.timing.json"));
    // Paths inside are relative to the file's folder and lead back to the inputs.
    const Solved s = readSolvedFile(a);
    EXPECT_EQ(s.shotPath, d.shot);
    EXPECT_EQ(s.centresPath, d.centres);
    EXPECT_EQ(s.frames.size(), 9u);
    EXPECT_EQ(s.subsequences.size(), 2u);
    const Json j = Json::parse(readFile(a));
    EXPECT_EQ(j["shot"], "../SHOT.json");
    // Better than interpolation on the ground truth.
    const ErrorStats lin = stats(pointErrors(d.synth, linearPositions(d.synth.shot)));
    const ErrorStats sol = stats(pointErrors(d.synth, solvedPositions(s)));
    EXPECT_LT(sol.mean, lin.mean / 3);
}

TEST(ToolSolve, PinsOverlayInitAndSubsequence) {
    ScratchDir dir("tool_solve_pins");
    const ShotOnDisk d(dir);
    const std::string first = dir / "first.json";
    ASSERT_EQ(runTool("ccap-solve", d.args(first)).status, 0);
    const Solved s0 = readSolvedFile(first);
    const cv::Point2d xy = s0.frames.at(1003).xy[13] + cv::Point2d(3.5, -2.25);
    writePinsFile(dir / "PINS.json", {{1003, 13, xy}});
    const std::string second = dir / "second.json";
    ToolRun r = runTool("ccap-solve", plus(d.args(second), {"--pins", dir / "PINS.json", "--init", first, "--overlay",
                                                            dir / "overlay", "--energy", "paper"}));
    ASSERT_EQ(r.status, 0) << r.err;
    const Solved s1 = readSolvedFile(second);
    EXPECT_EQ(s1.frames.at(1003).xy[13], xy);
    EXPECT_EQ(s1.frames.at(1003).state[13], PointState::Pin);
    EXPECT_EQ(s1.pinsPath, dir / "PINS.json");
    EXPECT_EQ(s1.initPath, first);
    for (int f = 1001; f <= 1009; ++f) EXPECT_TRUE(fileExists(framePngPath(dir / "overlay", "solve", f))) << f;

    const std::string one = dir / "one.json";
    ASSERT_EQ(runTool("ccap-solve", plus(d.args(one), {"--subsequence", "1"})).status, 0);
    const Solved s2 = readSolvedFile(one);
    ASSERT_EQ(s2.subsequences.size(), 1u);
    EXPECT_EQ(s2.frames.begin()->first, 1005);
    EXPECT_EQ(s2.frames.at(1007).xy, s0.frames.at(1007).xy);  // subsequences are independent
}

TEST(ToolSolve, BadInputIsRefusedAndNothingIsWritten) {
    ScratchDir dir("tool_solve_bad");
    const ShotOnDisk d(dir);
    const std::string out = dir / "SOLVED.json";
    struct Case {
        std::string pins, mustName;
    };
    const std::vector<Case> cases = {
        {R"({"ccap": "pins", "version": 1, "pins": [{"frame": 1005, "point": 0, "xy": [10, 10]}]})", "1005"},  // key
        {R"({"ccap": "pins", "version": 1, "pins": [{"frame": 1002, "point": 99, "xy": [10, 10]}]})", "99"},
        {R"({"ccap": "pins", "version": 1, "pins": [{"frame": 1200, "point": 0, "xy": [10, 10]}]})", "1200"},
        // 4 plate sizes off a 320x180 plate: x beyond 5 * 320 or below -4 * 320.
        {R"({"ccap": "pins", "version": 1, "pins": [{"frame": 1002, "point": 0, "xy": [1e5, 10]}]})",
         "/pins/0/xy: [100000, 10] is more than 4 plate sizes off the 320x180 plate"},
        {R"({"ccap": "pins", "version": 1, "pins": [{"frame": 1002, "point": 0, "xy": [10, -721]}]})", "/pins/0/xy"},
    };
    for (const Case& c : cases) {
        writeFile(dir / "PINS.json", c.pins);
        ToolRun r = runTool("ccap-solve", plus(d.args(out), {"--pins", dir / "PINS.json", "--overlay", dir / "ov"}));
        EXPECT_EQ(r.status, 2) << r.err;
        EXPECT_NE(r.err.find("PINS.json"), std::string::npos) << r.err;
        EXPECT_NE(r.err.find(c.mustName), std::string::npos) << r.err;
        EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
        EXPECT_FALSE(fileExists(out));
        EXPECT_FALSE(fileExists(dir / "ov"));
    }
    // Bad option values name the option.
    for (const std::vector<std::string>& extra : {std::vector<std::string>{"--blur-sigmas", "4,x"},
                                                 std::vector<std::string>{"--blur-sigmas", "4,-1"},
                                                 std::vector<std::string>{"--weights", "1,2,3"}}) {
        ToolRun r = runTool("ccap-solve", plus(d.args(out), extra));
        EXPECT_EQ(r.status, 2) << r.err;
        EXPECT_NE(r.err.find(extra[0]), std::string::npos) << r.err;
        EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
        EXPECT_LT(r.err.size(), 120u) << r.err;  // says what is wrong, not DBL_MAX in full
        EXPECT_FALSE(fileExists(out));
    }
    // Neither is a centre far off the plate; one just inside the bound is taken.
    {
        Centres c = readCentresFile(d.centres);
        const int frame = c.frames.begin()->first;
        c.frames.begin()->second[1].xy = {1e5, 20};
        writeCentresFile(dir / "FAR.json", c);
        ToolRun far = runTool("ccap-solve", {d.shot, "--centers", dir / "FAR.json", "--fields", d.fields, "-o", out, "-q"});
        EXPECT_EQ(far.status, 2) << far.err;
        EXPECT_NE(far.err.find("FAR.json: /frames/" + std::to_string(frame) + "/1/xy: [100000, 20] is more than 4 plate sizes"),
                  std::string::npos)
            << far.err;
        EXPECT_FALSE(fileExists(out));
        c.frames.begin()->second[1].xy = {-1279, 899};
        writeCentresFile(dir / "NEAR.json", c);
        ToolRun near = runTool("ccap-solve", {d.shot, "--centers", dir / "NEAR.json", "--fields", d.fields, "-o", out, "-q"});
        EXPECT_EQ(near.status, 0) << near.err;
        std::remove(out.c_str());
    }
    // A missing distance field names the file.
    std::remove(distanceFieldPath(d.fields, 1006).c_str());
    ToolRun r = runTool("ccap-solve", d.args(out));
    EXPECT_EQ(r.status, 2);
    EXPECT_NE(r.err.find("1006"), std::string::npos) << r.err;
    EXPECT_FALSE(fileExists(out));
}

// A minimisation that fails is not a result. A real way there: weights so large that the energy at
// the starting positions overflows a double (--weights takes any finite value >= 0), so Ceres'
// Levenberg-Marquardt cannot start and reports FAILURE. Exit 1, one line saying so, nothing written.
TEST(ToolSolve, FailedMinimisationExitsOneWithOneLineAndWritesNothing) {
    ScratchDir dir("tool_solve_lm_failure");
    const ShotOnDisk d(dir);
    const std::string out = dir / "SOLVED.json";
    const std::vector<std::string> before = listDir(dir.path());
    ToolRun r = runTool("ccap-solve", plus(d.args(out), {"--weights", "1e308,1e308,1e308,1e308,1e308,1e308", "--overlay",
                                                         dir / "ov"}));
    EXPECT_EQ(r.status, 1) << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
    EXPECT_EQ(r.err.rfind("ccap-solve: error: subsequence 0 (1001..1005): Levenberg-Marquardt failed in stage '", 0), 0u)
        << r.err;
    EXPECT_NE(r.err.find("'; nothing written\n"), std::string::npos) << r.err;
    EXPECT_EQ(listDir(dir.path()), before);  // no SOLVED.json, sidecar, overlay folder or temp file
}
