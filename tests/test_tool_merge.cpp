// Farm slices end to end: every stage run whole and run in slices (--subsequence K, --frames A-B),
// the slices joined by ccap-merge, and every file of the two runs compared byte for byte; bad slice
// sets refused with exit 2 and nothing written.
#include <algorithm>
#include <filesystem>
#include <sstream>

#include <gtest/gtest.h>
#include <sys/wait.h>

#include <opencv2/ccap.hpp>

#include "support.hpp"

using namespace cv::ccap;
using namespace ccap_test;
namespace fs = std::filesystem;

namespace {

std::string quote(const std::string& s) { return shellQuote(s); }

std::string tool(const std::string& name) { return quote(std::string(CCAP_TOOLS_DIR) + "/" + name); }

//! Runs a shell command line in @p dir; its exit status, stderr in @p err.
int runIn(const std::string& dir, const std::string& commandLine, std::string& err) {
    fs::create_directories(dir);
    const std::string errFile = dir + "/../" + fs::path(dir).filename().string() + ".stderr";
    const std::string cmd = "cd " + quote(dir) + " && " + commandLine + " >/dev/null 2>" + quote(errFile) + " </dev/null";
    const int raw = std::system(cmd.c_str());
    err = readFile(errFile);
    fs::remove(errFile);
    return WIFEXITED(raw) ? WEXITSTATUS(raw) : -1;
}

//! Runs and expects success (the command and its stderr in the failure message).
void mustRun(const std::string& dir, const std::string& commandLine) {
    std::string err;
    ASSERT_EQ(runIn(dir, commandLine, err), 0) << commandLine << "\n" << err;
}

//! Every file under @p dir, relative, sorted; the slices/ folder and timing sidecars left out.
std::vector<std::string> filesUnder(const std::string& dir) {
    std::vector<std::string> out;
    for (const auto& e : fs::recursive_directory_iterator(dir)) {
        if (!e.is_regular_file()) continue;
        const std::string rel = fs::relative(e.path(), dir).string();
        if (rel.rfind("slices/", 0) == 0 || rel.find(".timing.json") != std::string::npos) continue;
        out.push_back(rel);
    }
    std::sort(out.begin(), out.end());
    return out;
}

//! The two runs wrote the same files with the same bytes; returns how many files were compared.
size_t expectSameFiles(const std::string& whole, const std::string& farm) {
    const std::vector<std::string> a = filesUnder(whole), b = filesUnder(farm);
    EXPECT_EQ(a, b);
    size_t same = 0;
    for (const auto& f : a) {
        if (!fileExists(farm + "/" + f)) continue;
        const bool equal = readFile(whole + "/" + f) == readFile(farm + "/" + f);
        EXPECT_TRUE(equal) << f << " differs between " << whole << " and " << farm;
        same += equal;
    }
    return same;
}

void removeSnapOutputs(const std::string& farm) {
    for (const char* p : {"SNAPPED.json", "mattes", "svg", "overlay/snap", "slices"}) fs::remove_all(farm + "/" + p);
}

const char* kSolve = " -q ../SHOT.json --centers CENTERS.json --fields fields --overlay overlay/solve";
const char* kSnapOutputs = " --mattes mattes --svg svg --overlay overlay/snap";

//! ROOT/whole: the three stages run whole, with every side output; @p pretrackMode and @p solveMode: extra
//! options of those stages, the same in the sliced run.
void runWhole(const std::string& root, const std::string& pretrackMode, const std::string& solveMode) {
    const std::string w = root + "/whole";
    mustRun(w, tool("ccap-pretrack") + " -q ../SHOT.json -o CENTERS.json --fields fields --overlay overlay/pretrack" +
                   pretrackMode);
    mustRun(w, tool("ccap-solve") + kSolve + " -o SOLVED.json" + solveMode);
    mustRun(w, tool("ccap-snap") + " -q SOLVED.json -o SNAPPED.json" + kSnapOutputs);
}

//! ROOT/farm: each stage in one task per subsequence (the last first, as a farm may finish them), then
//! merged; the next stage reads the merged file. -j 1 in the tasks, the whole run used all cores.
void runSubsequenceSlices(const std::string& root, int subsequences, const std::string& pretrackMode,
                          const std::string& solveMode) {
    const std::string f = root + "/farm";
    std::string centres, solved, snapped;
    for (int k = subsequences - 1; k >= 0; --k) {
        const std::string K = std::to_string(k);
        mustRun(f, tool("ccap-pretrack") + " -q -j 1 ../SHOT.json --subsequence " + K + " -o slices/CENTERS." + K +
                       ".json --fields fields --overlay overlay/pretrack" + pretrackMode);
        centres += " slices/CENTERS." + K + ".json";
    }
    mustRun(f, tool("ccap-merge") + " -q" + centres + " -o CENTERS.json");
    for (int k = subsequences - 1; k >= 0; --k) {
        const std::string K = std::to_string(k);
        mustRun(f, tool("ccap-solve") + kSolve + " -j 1 --subsequence " + K + " -o slices/SOLVED." + K + ".json" + solveMode);
        solved += " slices/SOLVED." + K + ".json";
    }
    mustRun(f, tool("ccap-merge") + " -q" + solved + " -o SOLVED.json");
    for (int k = subsequences - 1; k >= 0; --k) {
        const std::string K = std::to_string(k);
        mustRun(f, tool("ccap-snap") + " -q -j 1 SOLVED.json --subsequence " + K + " -o slices/SNAPPED." + K + ".json" +
                       kSnapOutputs + " --merged SNAPPED.json");
        snapped += " slices/SNAPPED." + K + ".json";
    }
    mustRun(f, tool("ccap-merge") + " -q" + snapped + " -o SNAPPED.json");
}

//! The snap again in ROOT/farm, in --frames slices FIRST-LAST.
void runFrameSlices(const std::string& root, const std::vector<std::pair<int, int>>& ranges) {
    const std::string f = root + "/farm";
    removeSnapOutputs(f);
    std::string snapped;
    for (const auto& [a, b] : ranges) {
        const std::string name = "slices/SNAPPED." + std::to_string(a) + "-" + std::to_string(b) + ".json";
        mustRun(f, tool("ccap-snap") + " -q SOLVED.json --frames " + std::to_string(a) + "-" + std::to_string(b) + " -o " +
                       name + kSnapOutputs + " --merged SNAPPED.json");
        snapped += " " + name;
    }
    mustRun(f, tool("ccap-merge") + " -q" + snapped + " -o SNAPPED.json");
}

}  // namespace

// The bundled sample (one subsequence, 640x360, 12 frames): each stage as its one subsequence slice,
// and the snap split in frame ranges two ways. The paper's pretrack and solve (20 s and 9 s of CPU in
// the default modes, 1 s each so; the default modes are sliced on the next shot).
TEST(ToolMerge, SampleShotSlicedAndMergedIsByteIdentical) {
    ScratchDir dir("tool_merge_sample");
    const std::string root = dir.path();
    mustRun(root, tool("ccap-label") + " -q " + quote(std::string(CCAP_SOURCE_DIR) + "/data/sample/rig.json") + " -o SHOT.json");
    runWhole(root, " --mode paper", " --energy paper");
    runSubsequenceSlices(root, 1, " --mode paper", " --energy paper");
    EXPECT_GE(expectSameFiles(root + "/whole", root + "/farm"), 12u * 6);  // fields, 4 overlays, mattes, svg per frame
    runFrameSlices(root, {{1012, 1012}, {1002, 1011}, {1001, 1001}});
    expectSameFiles(root + "/whole", root + "/farm");
}

// A synthetic shot of three subsequences (keys 1001, 1003, 1005, 1007): each stage one task per
// subsequence, the snap also in ranges across the keys (one of a single frame).
TEST(ToolMerge, ThreeSubsequencesSlicedEveryWayIsByteIdentical) {
    ScratchDir dir("tool_merge_three");
    const std::string root = dir.path();
    mustRun(root, tool("ccap-synth") + " -q -o synth --width 480 --height 270 --frames 7 --keys 1001,1003,1005,1007");
    mustRun(root, tool("ccap-label") + " -q synth/rig.json -o SHOT.json");
    runWhole(root, "", "");
    runSubsequenceSlices(root, 3, "", "");
    // The slice files say what they hold; the merged ones are the whole run's (no "slice").
    const Json slice = Json::parse(readFile(root + "/farm/slices/SOLVED.1.json"))["slice"];
    EXPECT_EQ(slice.dump(), R"({"subsequence":1,"frames":[1003,1005],"of":[1001,1007]})");
    EXPECT_EQ(Json::parse(readFile(root + "/farm/slices/SNAPPED.1.json"))["slice"]["frames"].dump(), "[1003,1004]");
    EXPECT_EQ(Json::parse(readFile(root + "/farm/slices/SNAPPED.2.json"))["slice"]["frames"].dump(), "[1005,1007]");
    EXPECT_GE(expectSameFiles(root + "/whole", root + "/farm"), 7u * 6);
    runFrameSlices(root, {{1001, 1002}, {1003, 1006}, {1007, 1007}});
    expectSameFiles(root + "/whole", root + "/farm");
    // Slice options and files refused by the tools: tests/bad/cases.txt, "farm slices".
}

// Slice sets ccap-merge refuses, each with one line naming the slice file and the field, exit 2, and
// no output (nor its folder) made. Slices of a tiny shot (160x120, keys 1, 3, 5, 7).
TEST(ToolMerge, MissingDuplicatedOverlappingOrForeignSlicesExitTwoAndWriteNothing) {
    ScratchDir dir("tool_merge_bad");
    const std::string root = dir.path();
    writeTinyShot(root, 1, 7, {1, 3, 5, 7});
    mustRun(root, tool("ccap-label") + " -q rig.json -o SHOT.json");
    const std::string f = root + "/farm";
    for (int k = 0; k < 3; ++k) {
        const std::string K = std::to_string(k);
        mustRun(f, tool("ccap-pretrack") + " -q ../SHOT.json --mode paper --subsequence " + K + " -o c" + K + ".json --fields fields");
    }
    mustRun(f, tool("ccap-merge") + " -q c0.json c1.json c2.json -o CENTERS.json");
    for (int k = 0; k < 3; ++k) {
        const std::string K = std::to_string(k);
        mustRun(f, tool("ccap-solve") + " -q ../SHOT.json --centers CENTERS.json --fields fields --energy paper --no-timing --subsequence " +
                       K + " -o s" + K + ".json");
    }
    mustRun(f, tool("ccap-merge") + " -q s0.json s1.json s2.json -o SOLVED.json");
    mustRun(f, tool("ccap-snap") + " -q SOLVED.json --frames 1-3 -o n0.json --mattes mattes --merged SNAPPED.json");
    mustRun(f, tool("ccap-snap") + " -q SOLVED.json --frames 4-7 -o n1.json --mattes mattes --merged SNAPPED.json");
    mustRun(f, tool("ccap-snap") + " -q SOLVED.json --frames 3-5 -o n2.json --mattes mattes --merged SNAPPED.json");
    mustRun(f, tool("ccap-snap") + " -q SOLVED.json --frames 4-7 -o n3.json --mattes mattes --merged OTHER.json");
    mustRun(f, tool("ccap-snap") + " -q SOLVED.json --frames 4-7 -o n4.json --supersample 2");
    mustRun(f, tool("ccap-snap") + " -q SOLVED.json --frames 1-3 -o n5.json");
    fs::copy_file(f + "/c1.json", f + "/c1copy.json");

    struct Case {
        std::string slices, expected;
    };
    const std::vector<Case> cases = {
        {"c0.json c2.json", "c2.json: /slice/frames: starts at 5: frames 3..5 are in no slice (a slice is missing)"},
        {"c0.json c1.json", "c1.json: /slice/of: frames 5..7 of the run 1..7 are in no slice (a slice is missing)"},
        {"c1.json c2.json", "c1.json: /slice/frames: starts at 3: frames 1..3 are in no slice (a slice is missing)"},
        {"c0.json c1.json c1copy.json c2.json", "c1copy.json: /slice/frames: frames 3..5 again, also in c1.json (a slice given twice)"},
        {"c0.json c1.json c2.json CENTERS.json", "CENTERS.json: /slice: missing: the file of a whole run, not a slice"},
        {"s0.json s1.json", "s1.json: /slice/of: frames 5..7 of the run 1..7 are in no slice (a slice is missing)"},
        {"s0.json s1.json s1.json s2.json", "s1.json: /slice/frames: frames 3..5 again, also in s1.json (a slice given twice)"},
        {"s0.json c1.json s2.json", "c1.json: /ccap: is \"centers\"; expected a solved file"},
        {"n0.json", "n0.json: /slice/of: frames 4..7 of the run 1..7 are in no slice (a slice is missing)"},
        {"n0.json n2.json n1.json", "n2.json: /slice/frames: frames 3..5 overlap n0.json's 1..3"},
        {"n0.json n1.json n1.json", "n1.json: /slice/frames: frames 4..7 again, also in n1.json (a slice given twice)"},
        {"n0.json n3.json", "n3.json: /slice/merged: its mattes name"},
        {"n5.json n4.json", "n4.json: /options/supersample: differs from n5.json (slices of different runs)"},
        {"n0.json n5.json", "n5.json: /mattes"},
    };
    // Each case through the library (one process start less each), three through the tool: exit 2, the one line.
    const fs::path before = fs::current_path();
    fs::current_path(f);
    for (const Case& c : cases) {
        std::vector<std::string> slices;
        std::istringstream words(c.slices);
        for (std::string w; words >> w;) slices.push_back(w);
        // SNAPPED.json slices with mattes merge only into the file their mattes name.
        const std::string out = c.slices[0] == 'n' ? "SNAPPED.json" : "out/MERGED.json";
        const std::string message = inputErrorOf([&] { mergeSliceFiles(slices, out); });
        EXPECT_EQ(message.rfind(c.expected, 0), 0u) << c.slices << "\n" << message;
    }
    fs::current_path(before);
    for (size_t i : {0, 3, 12}) {
        const Case& c = cases[i];
        std::string err;
        EXPECT_EQ(runIn(f, tool("ccap-merge") + " " + c.slices + " -o out/MERGED.json", err), 2) << c.slices << "\n" << err;
        EXPECT_EQ(std::count(err.begin(), err.end(), '\n'), 1) << err;
        EXPECT_EQ(err.rfind("ccap-merge: " + c.expected, 0), 0u) << c.slices << "\n" << err;
        EXPECT_FALSE(fs::exists(f + "/out")) << c.slices;
    }
    // The slices in any order, the same bytes; and the merged SNAPPED.json where its mattes say.
    mustRun(f, tool("ccap-merge") + " -q c2.json c0.json c1.json -o CENTERS.again.json");
    EXPECT_EQ(readFile(f + "/CENTERS.again.json"), readFile(f + "/CENTERS.json"));
    mustRun(f, tool("ccap-merge") + " -q n1.json n0.json -o SNAPPED.json");
    EXPECT_EQ(readSnappedFile(f + "/SNAPPED.json").frames.size(), 7u);
    std::string err;
    EXPECT_EQ(runIn(f, tool("ccap-merge") + " -q n1.json n0.json -o n0.json", err), 2) << err;
    // A centre a person moved in the merged CENTERS.json survives the farm's re-run as a local re-run's.
    const std::string w = root + "/whole";
    mustRun(w, tool("ccap-pretrack") + " -q ../SHOT.json --mode paper -o CENTERS.json --fields fields");
    ASSERT_EQ(readFile(w + "/CENTERS.json"), readFile(f + "/CENTERS.json"));
    for (const std::string& run : {w, f}) {
        Centres c = readCentresFile(run + "/CENTERS.json");
        c.frames.at(4)[1].xy += cv::Point2d(2.5, -1.25);
        writeCentresFile(run + "/CENTERS.json", c);
    }
    mustRun(w, tool("ccap-pretrack") + " -q ../SHOT.json --mode paper -o CENTERS.json --fields fields");
    mustRun(f, tool("ccap-merge") + " -q c0.json c1.json c2.json -o CENTERS.json");
    EXPECT_EQ(readFile(w + "/CENTERS.json"), readFile(f + "/CENTERS.json"));
    EXPECT_TRUE(readCentresFile(f + "/CENTERS.json").frames.at(4)[1].edited);
}
