// ccap-synth end to end: writes plates, RIG.json and groundtruth.json; refuses bad flags writing nothing.
#include <algorithm>

#include <gtest/gtest.h>

#include <opencv2/ccap.hpp>

#include "support.hpp"

using namespace cv::ccap;

TEST(ToolSynth, WritesAShotTheOtherToolsRead) {
    ccap_test::ScratchDir dir("tool_synth");
    const auto run = ccap_test::runTool(
        "ccap-synth", {"-o", dir / "shot", "--preset", "nonhuman", "--width", "320", "--height", "180", "--frames",
                       "4", "--keys", "1001,1002,1004", "--seed", "5", "--overlay", dir / "ov", "-j", "2"});
    ASSERT_EQ(run.status, 0) << run.err;
    EXPECT_NE(run.err.find("11 parts"), std::string::npos) << run.err;
    for (const char* f : {"shot/plates/shot.1001.png", "shot/plates/shot.1004.png", "shot/rig.json",
                          "shot/groundtruth.json", "ov/truth.1003.png", "ov/plates_sheet.png"})
        EXPECT_TRUE(ccap_test::fileExists(dir / f)) << f;
    const RigLabels labels = readRigFile(dir / "shot/rig.json");
    EXPECT_EQ(labels.keys, (std::vector<int>{1001, 1002, 1004}));
    const GroundTruth gt = readGroundTruthFile(dir / "shot/groundtruth.json");
    EXPECT_EQ(gt.generator.value("character", std::string()), "quadruped");
    for (int key : labels.keys) EXPECT_EQ(labels.positions.at(key), gt.at(key).points);

    // Same flags, one thread: byte-identical files.
    const auto again = ccap_test::runTool(
        "ccap-synth", {"-o", dir / "again", "--preset", "nonhuman", "--width", "320", "--height", "180", "--frames",
                       "4", "--keys", "1001,1002,1004", "--seed", "5", "-j", "1", "-q"});
    ASSERT_EQ(again.status, 0) << again.err;
    EXPECT_TRUE(again.err.empty());
    for (const char* f : {"rig.json", "groundtruth.json", "plates/shot.1003.png"})
        EXPECT_EQ(ccap_test::readFile(dir / (std::string("shot/") + f)), ccap_test::readFile(dir / (std::string("again/") + f)))
            << f;

    const auto label = ccap_test::runTool("ccap-label", {dir / "shot/rig.json", "-o", dir / "SHOT.json", "-q"});
    EXPECT_EQ(label.status, 0) << label.err;
}

TEST(ToolSynth, BadFlagsExitTwoAndWriteNothing) {
    ccap_test::ScratchDir dir("tool_synth_bad");
    const std::vector<std::vector<std::string>> bad = {
        {"--preset", "nope"},
        {"--keys", "1002,1004", "--frames", "4"},
        {"--character", "fish"},
        {"--motion", "gallop"},
        {"--frames", "1"},
        {"--clutter", "2"},
        {"--format", "tiff"},
    };
    for (const auto& extra : bad) {
        std::vector<std::string> args{"-o", dir / "out", "--width", "160", "--height", "90"};
        args.insert(args.end(), extra.begin(), extra.end());
        const auto run = ccap_test::runTool("ccap-synth", args);
        EXPECT_EQ(run.status, 2) << extra[0] << ": " << run.err;
        EXPECT_EQ(std::count(run.err.begin(), run.err.end(), '\n'), 1) << run.err;
        EXPECT_FALSE(ccap_test::fileExists(dir / "out")) << extra[0];
    }
    ccap_test::writeFile(dir / "file", "x");
    const auto run = ccap_test::runTool("ccap-synth", {"-o", dir / "file", "--width", "160", "--height", "90"});
    EXPECT_EQ(run.status, 2) << run.err;
    EXPECT_NE(run.err.find("not a folder"), std::string::npos) << run.err;
    EXPECT_EQ(ccap_test::readFile(dir / "file"), "x");
}
