#include <gtest/gtest.h>

#include <algorithm>

#include <opencv2/ccap/edges.hpp>
#include <opencv2/ccap/pretrack.hpp>

#include "support.hpp"

using namespace cv::ccap;
using ccap_test::ScratchDir;

namespace {

// A labelled tiny shot: plates, rig.json and shot.json in @p dir.
std::string labelledShot(const ScratchDir& dir, int first = 1, int last = 6, std::vector<int> keys = {1, 6}) {
    const std::string rig = ccap_test::writeTinyShot(dir.path(), first, last, keys);
    const auto run = ccap_test::runTool("ccap-label", {"-q", rig, "-o", dir / "shot.json"});
    EXPECT_EQ(run.status, 0) << run.err;
    return dir / "shot.json";
}

}  // namespace

TEST(ToolPretrack, WritesFieldsCentresAndOverlays) {
    ScratchDir dir("tool_pretrack");
    const std::string shotPath = labelledShot(dir);
    const auto run = ccap_test::runTool("ccap-pretrack", {shotPath, "-o", dir / "centers.json", "--fields", dir / "fields",
                                                         "--overlay", dir / "ov", "--edges", "--prefilter", "none"});
    ASSERT_EQ(run.status, 0) << run.err;
    EXPECT_NE(run.err.find("8 centres on 4 intermediate frames"), std::string::npos) << run.err;

    const Shot shot = readShotFile(shotPath);
    const Centres c = readCentresFile(dir / "centers.json", shot);
    EXPECT_EQ(c.shotPath, shot.path);
    EXPECT_EQ(c.mode, "robust");
    EXPECT_EQ(c.frames.size(), 4u);
    const Json doc = Json::parse(ccap_test::readFile(dir / "centers.json"));
    EXPECT_EQ(doc["shot"], "shot.json");
    EXPECT_EQ(doc["fields"], "fields");
    EXPECT_EQ(doc["parameters"]["edges"]["prefilter"], "none");
    // The tiny shot moves linearly: the centres are the interpolated ones.
    for (const auto& [f, pcs] : c.frames) {
        const Positions interp = shot.interpolate(f);
        for (int j = 0; j < shot.rig.numParts(); ++j)
            EXPECT_LT(cv::norm(pcs[size_t(j)].xy - vertexMean(partPolygon(shot.rig.parts()[size_t(j)], interp))), 1.5)
                << "frame " << f << " part " << j;
    }
    for (int f = 1; f <= 6; ++f) {
        const cv::Mat d = readDistanceField(distanceFieldPath(dir / "fields", f), shot.imageSize);
        EXPECT_EQ(d.type(), CV_32FC1);
        EXPECT_TRUE(ccap_test::fileExists(edgeMapPath(dir / "fields", f)));
        EXPECT_TRUE(ccap_test::fileExists(dir / ("ov/pretrack.000" + std::to_string(f) + ".png")));
    }
    EXPECT_TRUE(ccap_test::fileExists(dir / "ov/pretrack.sheet.1-6.png"));
    // Field metadata names the plate.
    ImageMetadata meta;
    readImageFloat(distanceFieldPath(dir / "fields", 3), nullptr, &meta);
    EXPECT_NE(meta["ccap:plate"].find("shot.0003.png"), std::string::npos);
}

TEST(ToolPretrack, IdenticalForAnyThreadCountAndPaperModeSelectable) {
    ScratchDir dir("tool_pretrack_j");
    const std::string shotPath = labelledShot(dir, 1, 8, {1, 4, 8});
    std::vector<std::string> outputs;
    for (const std::string j : {"1", "2"}) {
        const auto run = ccap_test::runTool("ccap-pretrack", {"-q", "-j", j, shotPath, "-o", dir / "c.json", "--fields",
                                                             dir / "f", "--prefilter", "bilateral", "--overwrite-edits"});
        ASSERT_EQ(run.status, 0) << run.err;
        EXPECT_EQ(run.err, "");
        std::string all = ccap_test::readFile(dir / "c.json");
        for (int f = 1; f <= 8; ++f) all += ccap_test::readFile(distanceFieldPath(dir / "f", f));
        outputs.push_back(all);
    }
    EXPECT_TRUE(outputs[0] == outputs[1]);  // CENTERS.json and every field byte-identical
    const auto paper = ccap_test::runTool("ccap-pretrack", {"-q", shotPath, "-o", dir / "p.json", "--fields", dir / "f",
                                                           "--mode", "paper", "--window", "40", "--prefilter", "none"});
    ASSERT_EQ(paper.status, 0) << paper.err;
    EXPECT_EQ(readCentresFile(dir / "p.json").mode, "paper");
}

TEST(ToolPretrack, EditedCentresSurviveReRun) {
    ScratchDir dir("tool_pretrack_edits");
    const std::string shotPath = labelledShot(dir);
    const std::vector<std::string> args{shotPath, "-o", dir / "centers.json", "--fields", dir / "fields", "--prefilter", "none"};
    ASSERT_EQ(ccap_test::runTool("ccap-pretrack", args).status, 0);
    // A person moves two centres by editing xy only (as the docs show), nothing else.
    Json doc = Json::parse(ccap_test::readFile(dir / "centers.json"));
    doc["frames"]["3"][0]["xy"] = {50.0, 40.0};
    doc["frames"]["5"][1]["xy"] = {77.25, 33.5};
    ccap_test::writeFile(dir / "centers.json", doc.dump(2));

    const auto again = ccap_test::runTool("ccap-pretrack", args);
    ASSERT_EQ(again.status, 0) << again.err;
    EXPECT_NE(again.err.find("kept 2 edited centres"), std::string::npos) << again.err;
    const Centres kept = readCentresFile(dir / "centers.json");
    EXPECT_EQ(kept.frames.at(3)[0].xy, cv::Point2d(50.0, 40.0));
    EXPECT_EQ(kept.frames.at(5)[1].xy, cv::Point2d(77.25, 33.5));
    EXPECT_TRUE(isEdited(kept.frames.at(3)[0]));
    EXPECT_FALSE(isEdited(kept.frames.at(4)[0]));
    // A third run still keeps them (the flag is now in the file too).
    ASSERT_EQ(ccap_test::runTool("ccap-pretrack", args).status, 0);
    EXPECT_EQ(readCentresFile(dir / "centers.json").frames.at(3)[0].xy, cv::Point2d(50.0, 40.0));

    std::vector<std::string> over = args;
    over.push_back("--overwrite-edits");
    ASSERT_EQ(ccap_test::runTool("ccap-pretrack", over).status, 0);
    const Centres fresh = readCentresFile(dir / "centers.json");
    EXPECT_FALSE(isEdited(fresh.frames.at(3)[0]));
    EXPECT_NE(fresh.frames.at(3)[0].xy, cv::Point2d(50.0, 40.0));
}

TEST(ToolPretrack, BadInputExitsTwoAndWritesNothing) {
    ScratchDir dir("tool_pretrack_bad");
    const std::string shotPath = labelledShot(dir);
    const Json shot = Json::parse(ccap_test::readFile(shotPath));
    auto check = [&](const std::vector<std::string>& args, const std::string& fragment) {
        std::vector<std::string> a = args;
        const auto run = ccap_test::runTool("ccap-pretrack", a);
        EXPECT_EQ(run.status, 2) << fragment << ": " << run.err;
        EXPECT_NE(run.err.find(fragment), std::string::npos) << run.err;
        EXPECT_EQ(std::count(run.err.begin(), run.err.end(), '\n'), 1) << run.err;
        EXPECT_FALSE(ccap_test::fileExists(dir / "out.json"));
        EXPECT_FALSE(ccap_test::fileExists(dir / "fields"));
    };
    // Usage: --fields missing.
    check({shotPath, "-o", dir / "out.json"}, "--fields");
    check({shotPath, "-o", dir / "out.json", "--fields", dir / "fields", "--mode", "fastest"}, "--mode");
    // Parameters set by name: unknown names and bad values are refused, naming the option.
    for (const char* bad : {"nope=1", "child_weight=abc", "child_weight=-1", "candidates=0", "rigid_interpolation=2", "child_weight"})
        check({shotPath, "-o", dir / "out.json", "--fields", dir / "fields", "--set", bad}, "--set");
    // A SHOT.json of a newer version.
    Json newer = shot;
    newer["version"] = 99;
    ccap_test::writeFile(dir / "newer.json", newer.dump());
    check({dir / "newer.json", "-o", dir / "out.json", "--fields", dir / "fields"}, "newer.json");
    // Missing plates.
    Json plates = shot;
    plates["plates"] = "plates/none.####.png";
    ccap_test::writeFile(dir / "plates.json", plates.dump());
    check({dir / "plates.json", "-o", dir / "out.json", "--fields", dir / "fields"}, "missing");
    // Plates of another size than SHOT.json says.
    Json size = shot;
    size["image"]["width"] = 320;
    ccap_test::writeFile(dir / "size.json", size.dump());
    check({dir / "size.json", "-o", dir / "out.json", "--fields", dir / "fields"}, "size.json");
    // A broken CENTERS.json already at the output is reported, not overwritten.
    ccap_test::writeFile(dir / "out.json", "{\"ccap\": \"centers\", \"version\": 1}");
    const auto run = ccap_test::runTool("ccap-pretrack", {shotPath, "-o", dir / "out.json", "--fields", dir / "fields"});
    EXPECT_EQ(run.status, 2) << run.err;
    EXPECT_NE(run.err.find("--overwrite-edits"), std::string::npos) << run.err;
    EXPECT_EQ(ccap_test::readFile(dir / "out.json"), "{\"ccap\": \"centers\", \"version\": 1}");
    EXPECT_FALSE(ccap_test::fileExists(dir / "fields"));
}
