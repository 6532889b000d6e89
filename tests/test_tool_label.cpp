#include <gtest/gtest.h>

#include <filesystem>

#include "support.hpp"

using namespace cv::ccap;
using ccap_test::ScratchDir;

TEST(ToolLabel, WritesShotSummaryAndOverlays) {
    ScratchDir dir("tool_label");
    const std::string rig = ccap_test::writeTinyShot(dir.path(), 1, 6, {1, 4, 6});
    const auto run = ccap_test::runTool("ccap-label", {rig, "-o", dir / "shot.json", "--overlay", dir / "ov"});
    ASSERT_EQ(run.status, 0) << run.err;
    EXPECT_NE(run.err.find("2 parts, 5 points, 6 segments"), std::string::npos) << run.err;
    EXPECT_NE(run.err.find("2 subsequences"), std::string::npos) << run.err;
    const Shot shot = readShotFile(dir / "shot.json");
    EXPECT_EQ(shot.imageSize, cv::Size(160, 120));
    EXPECT_EQ(ccap_test::listDir(dir / "ov"),
              (std::vector<std::string>{"label.0001.png", "label.0004.png", "label.0006.png", "label.keys.png"}));
    // The overlay is the plate with the labels drawn on it: the plate size, and not the plate itself.
    const cv::Mat overlay = PlateSequence(dir / "ov/label.####.png", 1, 1).readWorking(1);
    const cv::Mat plate = PlateSequence(shot.plates, 1, 6).readWorking(1);
    EXPECT_EQ(overlay.size(), plate.size());
    EXPECT_GT(cv::norm(overlay, plate, cv::NORM_L1), 1000.0);

    const auto quiet = ccap_test::runTool("ccap-label", {"-q", rig, "-o", dir / "shot2.json"});
    ASSERT_EQ(quiet.status, 0);
    EXPECT_EQ(quiet.err, "");
    EXPECT_EQ(ccap_test::readFile(dir / "shot.json"), ccap_test::readFile(dir / "shot2.json"));
}

TEST(ToolLabel, BadInputExitsTwoWithOneLineAndWritesNothing) {
    ScratchDir dir("tool_label_bad");
    const std::string rig = ccap_test::writeTinyShot(dir.path(), 1, 4, {1, 4});
    Json doc = Json::parse(ccap_test::readFile(rig));
    auto check = [&](const Json& bad, const std::string& fragment, const std::string& file = "bad.json") {
        ccap_test::writeFile(dir / "bad.json", bad.dump());
        const auto run = ccap_test::runTool("ccap-label", {dir / "bad.json", "-o", dir / "out.json"});
        EXPECT_EQ(run.status, 2) << fragment;
        EXPECT_NE(run.err.find(fragment), std::string::npos) << run.err;
        EXPECT_NE(run.err.find(file), std::string::npos) << run.err;
        EXPECT_EQ(std::count(run.err.begin(), run.err.end(), '\n'), 1) << run.err;
        EXPECT_FALSE(ccap_test::fileExists(dir / "out.json"));
    };
    Json keys = doc;
    keys["keys"] = {1, 3};
    check(keys, "must include the last frame 4");
    Json tooFew = doc;
    tooFew["parts"][1]["points"] = {1, 4};
    check(tooFew, "/parts/1/points");
    Json degenerate = doc;
    degenerate["positions"]["1"][4] = degenerate["positions"]["1"][1];
    check(degenerate, "/positions/1");
    Json plates = doc;
    plates["plates"] = "plates/other.####.png";
    check(plates, "frame 1: missing plate", "other.0001.png");

    // A colour space OpenImageIO cannot convert is refused before anything is written, with or
    // without overlays (which are the first to convert a plate).
    for (const std::vector<std::string>& extra : {std::vector<std::string>{}, {"--overlay", dir / "ov"}})
        for (const char* space : {"ACEScg", "bogus"}) {
            std::vector<std::string> args{rig, "-o", dir / "out.json", "--plate-colorspace", space, "--depfile", dir / "out.d"};
            args.insert(args.end(), extra.begin(), extra.end());
            const auto run = ccap_test::runTool("ccap-label", args);
            EXPECT_EQ(run.status, 2) << space;
            EXPECT_NE(run.err.find(std::string("--plate-colorspace: ") + space + ": unknown colour space"), std::string::npos) << run.err;
            EXPECT_FALSE(ccap_test::fileExists(dir / "out.json")) << space;
            EXPECT_FALSE(ccap_test::fileExists(dir / "out.d")) << space;
            EXPECT_FALSE(ccap_test::fileExists(dir / "ov")) << space;
        }
    const auto noConfig = ccap_test::runTool("ccap-label", {rig, "-o", dir / "out.json", "--plate-colorspace", "linear",
                                                            "--colorconfig", dir / "missing.ocio"});
    EXPECT_EQ(noConfig.status, 2);
    EXPECT_NE(noConfig.err.find("missing.ocio: missing (--colorconfig)"), std::string::npos) << noConfig.err;
    EXPECT_FALSE(ccap_test::fileExists(dir / "out.json"));

    // A pre-existing output is left untouched on bad input.
    ccap_test::writeFile(dir / "out.json", "precious");
    ccap_test::writeFile(dir / "bad.json", keys.dump());
    EXPECT_EQ(ccap_test::runTool("ccap-label", {dir / "bad.json", "-o", dir / "out.json"}).status, 2);
    EXPECT_EQ(ccap_test::readFile(dir / "out.json"), "precious");

    const auto usage = ccap_test::runTool("ccap-label", {rig});
    EXPECT_EQ(usage.status, 2);
    const auto version = ccap_test::runTool("ccap-label", {"--version"});
    EXPECT_EQ(version.status, 0);
    EXPECT_NE(version.out.find("ccap-label"), std::string::npos);
}

TEST(ToolLabel, LabelsTheRealFootage) {
    ScratchDir dir("tool_label_real");
    const auto run = ccap_test::runTool(
        "ccap-label", {std::string(CCAP_SHARED_DIR) + "/real/copying_bowtie/rig.json", "-o", dir / "shot.json"});
    ASSERT_EQ(run.status, 0) << run.err;
    const Shot shot = readShotFile(dir / "shot.json");
    EXPECT_EQ(shot.rig.numPoints(), 14);
    EXPECT_EQ(shot.imageSize, cv::Size(640, 360));
}

TEST(ToolLabel, ImportsKeyFrameLabelsFromSvg) {
    ScratchDir dir("tool_label_svg");
    const std::string rig = ccap_test::writeTinyShot(dir.path(), 1, 4, {1, 4}, 6, 2);
    auto svgFor = [&](double dx, double dy) {
        const Positions xy = ccap_test::twoPartPositions(dx, dy);
        auto pts = [&](std::vector<int> idx, double jitter) {
            std::string s;
            for (int i : idx) s += std::to_string(xy[i].x + jitter) + "," + std::to_string(xy[i].y) + " ";
            return s;
        };
        // The arm's copies of the shared points are off by 0.5 px: merged within the tolerance.
        return "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"160\" height=\"120\">"
               "<polygon id=\"body\" points=\"" + pts({0, 1, 2, 3}, 0) + "\"/>"
               "<polygon id=\"arm\" points=\"" + pts({1, 4, 2}, 0.5) + "\"/></svg>";
    };
    ccap_test::writeFile(dir / "k1.svg", svgFor(0, 0));
    ccap_test::writeFile(dir / "k4.svg", svgFor(18, 6));
    const auto run = ccap_test::runTool("ccap-label", {rig, "--from-svg", "1=" + (dir / "k1.svg"), "--from-svg",
                                                       "4=" + (dir / "k4.svg"), "-o", dir / "shot.json",
                                                       "--write-rig", dir / "merged.json"});
    ASSERT_EQ(run.status, 0) << run.err;
    const Shot shot = readShotFile(dir / "shot.json");
    EXPECT_EQ(shot.rig.numPoints(), 5);
    EXPECT_EQ(shot.rig.segments().size(), 6u);
    const int arm = shot.rig.partIndex("arm");
    ASSERT_GE(arm, 0);
    EXPECT_NEAR(shot.keyPositions.at(4)[shot.rig.parts()[arm].points[1]].x, 118, 1e-6);
    EXPECT_NO_THROW(readRigFile(dir / "merged.json"));
    EXPECT_TRUE(shot.keyLayers.empty());
    EXPECT_NE(run.err.find("no layers"), std::string::npos) << run.err;

    // --svg-layers: the shapes' order is the depth order (the arm, drawn last, is in front).
    const auto layered = ccap_test::runTool("ccap-label", {rig, "--from-svg", "1=" + (dir / "k1.svg"), "--from-svg",
                                                           "4=" + (dir / "k4.svg"), "--svg-layers", "-o", dir / "layered.json",
                                                           "--write-rig", dir / "layered_rig.json"});
    ASSERT_EQ(layered.status, 0) << layered.err;
    const Shot withLayers = readShotFile(dir / "layered.json");
    ASSERT_EQ(withLayers.keyLayers.size(), 2u);
    EXPECT_GT(withLayers.keyLayers.at(1)[size_t(arm)], withLayers.keyLayers.at(1)[size_t(shot.rig.partIndex("body"))]);
    EXPECT_EQ(readRigFile(dir / "layered_rig.json").layers, withLayers.keyLayers);
}

// oiiotool's patterns in RIG.json reach the same plates (docs/formats.md, "Frame patterns"), and
// --depfile lists them for Make.
TEST(ToolLabel, TakesOiiotoolPatternsAndWritesTheDepfile) {
    ScratchDir dir("tool_label_patterns");
    const std::string rig = ccap_test::writeTinyShot(dir.path(), 1, 4, {1, 4});  // plates/shot.####.png
    Json doc = Json::parse(ccap_test::readFile(rig));
    for (const char* pattern : {"plates/shot.#.png", "plates/shot.@@@@.png", "plates/shot.$F4.png", "plates/shot.1-4#.png"}) {
        doc["plates"] = pattern;
        ccap_test::writeFile(dir / "p.json", doc.dump());
        const auto run = ccap_test::runTool("ccap-label", {"-q", dir / "p.json", "-o", dir / "p_shot.json", "--depfile", dir / "p.d"});
        EXPECT_EQ(run.status, 0) << pattern << ": " << run.err;
        const std::string dep = ccap_test::readFile(dir / "p.d");
        EXPECT_NE(dep.find("p_shot.json:"), std::string::npos) << dep;
        EXPECT_NE(dep.find("plates/shot.0004.png"), std::string::npos) << dep;
        EXPECT_NE(dep.find("CCAP_FRAMES := 0001 0002 0003 0004"), std::string::npos) << dep;
    }
    doc["plates"] = "plates/shot.1-3#.png";
    ccap_test::writeFile(dir / "p.json", doc.dump());
    std::remove((dir / "p_shot.json").c_str());
    const auto run = ccap_test::runTool("ccap-label", {dir / "p.json", "-o", dir / "p_shot.json"});
    EXPECT_EQ(run.status, 2);
    EXPECT_NE(run.err.find("frames 1..4: outside the pattern's frame range 1-3"), std::string::npos) << run.err;
    EXPECT_FALSE(ccap_test::fileExists(dir / "p_shot.json"));
}

// --colorconfig: the name is looked up in the studio's config, and SHOT.json records the config
// (relative) for the later stages.
TEST(ToolLabel, ColourConfigIsUsedAndRecorded) {
    ScratchDir dir("tool_label_ocio");
    const std::string rig = ccap_test::writeTinyShot(dir.path(), 1, 4, {1, 4});
    const std::string config = std::string(CCAP_SOURCE_DIR) + "/tests/data/studio.ocio";
    const auto without = ccap_test::runTool("ccap-label", {rig, "-o", dir / "shot.json", "--plate-colorspace", "half-bright"});
    EXPECT_EQ(without.status, 2) << without.err;
    EXPECT_FALSE(ccap_test::fileExists(dir / "shot.json"));
    const auto with = ccap_test::runTool("ccap-label", {"-q", rig, "-o", dir / "shot.json", "--plate-colorspace", "half-bright",
                                                        "--colorconfig", config, "--overlay", dir / "ov"});
    ASSERT_EQ(with.status, 0) << with.err;
    const Json doc = Json::parse(ccap_test::readFile(dir / "shot.json"));
    EXPECT_EQ(doc["colorconfig"], std::filesystem::relative(config, dir.path()).string());
    const Shot shot = readShotFile(dir / "shot.json");
    EXPECT_EQ(shot.colorConfig, std::filesystem::absolute(config).lexically_normal().string());
    EXPECT_NO_THROW(PlateSequence(shot.plates, 1, 4, shot.colorSpace, shot.colorConfig).checkAll());
}
