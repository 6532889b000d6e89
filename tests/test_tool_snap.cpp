// ccap-snap end to end: SOLVED.json + SHOT.json + plates -> SNAPPED.json, mattes, SVG, overlays.
#include <filesystem>

#include <gtest/gtest.h>

#include <opencv2/ccap.hpp>

#include "support.hpp"
#include "support_snap.hpp"

using namespace cv::ccap;
namespace fs = std::filesystem;

namespace {

struct Fixture {
    std::vector<snaptest::RigScene> scenes;  // frames 1..3
    std::string solved;
};

// Plates of the two-part rig scene moving across frames 1..3, SHOT.json with keys 1 and 3, and a
// SOLVED.json holding the true positions.
Fixture writeShot(const std::string& dir) {
    Fixture fx;
    fs::create_directories(dir + "/plates");
    fs::create_directories(dir + "/solve");
    for (int f = 1; f <= 3; ++f) {
        fx.scenes.push_back(snaptest::makeRigScene(cv::Size(480, 300), {8.0 * f, 4.0 * f}, 3.0, 0.01, 20u + f));
        cv::Mat g8, bgr;
        fx.scenes.back().grey.convertTo(g8, CV_8U, 255.0);
        cv::cvtColor(g8, bgr, cv::COLOR_GRAY2BGR);
        writeImageAtomic(expandFramePattern(dir + "/plates/shot.####.png", f), bgr);
    }
    RigLabels labels;
    labels.rig = fx.scenes[0].rig;
    labels.plates = "plates/shot.####.png";
    labels.firstFrame = 1;
    labels.lastFrame = 3;
    labels.keys = {1, 3};
    labels.positions[1] = fx.scenes[0].xy;
    labels.positions[3] = fx.scenes[2].xy;
    labels.path = dir + "/rig.json";
    const Shot shot = makeShot(labels, dir + "/plates/shot.####.png", cv::Size(480, 300));
    writeShotFile(dir + "/SHOT.json", shot);
    Solved solved;
    solved.shotPath = dir + "/SHOT.json";
    for (int f = 1; f <= 3; ++f) {
        SolvedFrame sf;
        sf.xy = fx.scenes[f - 1].xy;
        sf.state.assign(sf.xy.size(), f == 2 ? PointState::Solved : PointState::Key);
        solved.frames[f] = sf;
    }
    SubsequenceReport rep;
    rep.index = 0;
    rep.firstKey = 1;
    rep.lastKey = 3;
    rep.termination = "test";
    solved.subsequences.push_back(rep);
    fx.solved = dir + "/solve/SOLVED.json";
    writeSolvedFile(fx.solved, solved);
    return fx;
}

}  // namespace

TEST(ToolSnap, WritesSnappedJsonMattesSvgAndOverlays) {
    ccap_test::ScratchDir dir("tool_snap");
    const Fixture fx = writeShot(dir.path());
    const auto run = ccap_test::runTool("ccap-snap", {fx.solved, "-o", dir / "out/SNAPPED.json", "--mattes", dir / "mattes",
                                                      "--svg", dir / "svg", "--overlay", dir / "overlay", "-j", "1"});
    ASSERT_EQ(run.status, 0) << run.err;
    EXPECT_NE(run.err.find("3 frames"), std::string::npos) << run.err;

    const Snapped s = readSnappedFile(dir / "out/SNAPPED.json");
    EXPECT_EQ(s.frames.size(), 3u);
    EXPECT_EQ(s.partNames, (std::vector<std::string>{"body", "arm"}));
    const Json j = readJsonFile(dir / "out/SNAPPED.json", "snapped", kSnappedVersion);
    EXPECT_EQ(j["solved"], "../solve/SOLVED.json");
    EXPECT_EQ(j["shot"], "../SHOT.json");
    EXPECT_EQ(j["plates"], "../plates/shot.####.png");
    EXPECT_EQ(j["mattes"], "../mattes/matte.####.exr");
    for (int f = 1; f <= 3; ++f) {
        const auto& fr = s.frames.at(f);
        const auto& scene = fx.scenes[f - 1];
        for (size_t i = 0; i < fr.segments.size(); ++i) {
            EXPECT_FALSE(fr.segments[i].fallback) << "frame " << f << " segment " << i << ": " << fr.segments[i].reason;
            EXPECT_LT(snaptest::curveError(fr.segments[i].path, scene.curves[i]).mean, 0.4);
        }
        // Matte: union and per-part channels, named after the parts, areas of the outlines.
        std::vector<std::string> names;
        const cv::Mat m = readImageFloat(dir / cv::format("mattes/matte.%04d.exr", f), &names);
        std::sort(names.begin(), names.end());
        EXPECT_EQ(names, (std::vector<std::string>{"A", "CryptoObject00.A", "CryptoObject00.B", "CryptoObject00.G",
                                                   "CryptoObject00.R", "CryptoObject01.A", "CryptoObject01.B",
                                                   "CryptoObject01.G", "CryptoObject01.R", "CryptoObject02.A",
                                                   "CryptoObject02.B", "CryptoObject02.G", "CryptoObject02.R",
                                                   "arm.A", "body.A"}));
        EXPECT_EQ(m.size(), cv::Size(480, 300));
        // SVG: the outlines again, ids after the parts.
        const auto shapes = readSvgShapes(dir / cv::format("svg/snapped.%04d.svg", f));
        ASSERT_EQ(shapes.size(), 2u);
        for (int p = 0; p < 2; ++p) {
            EXPECT_EQ(shapes[p].id, s.partNames[p]);
            ASSERT_EQ(shapes[p].vertices.size(), fr.outlines[p].size());
            for (size_t k = 0; k < shapes[p].vertices.size(); ++k)
                EXPECT_LT(cv::norm(shapes[p].vertices[k] - fr.outlines[p][k]), 1e-3);
        }
        EXPECT_TRUE(ccap_test::fileExists(dir / cv::format("overlay/snap.%04d.png", f)));
    }

    // Any thread count: byte-identical JSON, SVG and mattes.
    std::vector<std::string> mattes;
    for (int f = 1; f <= 3; ++f) mattes.push_back(ccap_test::readFile(dir / cv::format("mattes/matte.%04d.exr", f)));
    const auto run2 = ccap_test::runTool("ccap-snap", {"-q", fx.solved, "-o", dir / "out/SNAPPED.json", "--svg",
                                                       dir / "svg2", "--mattes", dir / "mattes", "-j", "3"});
    ASSERT_EQ(run2.status, 0) << run2.err;
    EXPECT_EQ(run2.err.find("ccap-snap: snap"), std::string::npos) << run2.err;
    // Same outputs except the recorded svg folder.
    Json j2 = readJsonFile(dir / "out/SNAPPED.json", "snapped", kSnappedVersion);
    EXPECT_EQ(j2["frames"].dump(), j["frames"].dump());
    for (int f = 1; f <= 3; ++f) {
        EXPECT_EQ(ccap_test::readFile(dir / cv::format("svg/snapped.%04d.svg", f)),
                  ccap_test::readFile(dir / cv::format("svg2/snapped.%04d.svg", f)));
        EXPECT_TRUE(ccap_test::readFile(dir / cv::format("mattes/matte.%04d.exr", f)) == mattes[f - 1]) << f;
    }
}

TEST(ToolSnap, BadInputExitsTwoAndWritesNothing) {
    ccap_test::ScratchDir dir("tool_snap_bad");
    const Fixture fx = writeShot(dir.path());
    // A frame with the wrong number of positions.
    Json j = readJsonFile(fx.solved, "solved", kSolvedVersion);
    j["frames"]["2"]["xy"].erase(0);
    j["frames"]["2"]["state"].erase(0);
    writeJsonAtomic(dir / "solve/BAD.json", j);
    auto run = ccap_test::runTool("ccap-snap", {dir / "solve/BAD.json", "-o", dir / "SNAPPED.json", "--mattes", dir / "m"});
    EXPECT_EQ(run.status, 2);
    EXPECT_NE(run.err.find("/frames/2"), std::string::npos) << run.err;
    EXPECT_FALSE(ccap_test::fileExists(dir / "SNAPPED.json"));
    EXPECT_FALSE(ccap_test::fileExists(dir / "m"));
    // A frame missing inside the solve's range: a hole in the mattes, so refused, naming the frame.
    j = readJsonFile(fx.solved, "solved", kSolvedVersion);
    j["frames"].erase("2");
    writeJsonAtomic(dir / "solve/HOLE.json", j);
    run = ccap_test::runTool("ccap-snap", {dir / "solve/HOLE.json", "-o", dir / "SNAPPED.json", "--mattes", dir / "m"});
    EXPECT_EQ(run.status, 2);
    EXPECT_NE(run.err.find("HOLE.json: /frames/2: missing: the solve covers frames 1..3"), std::string::npos) << run.err;
    EXPECT_FALSE(ccap_test::fileExists(dir / "SNAPPED.json"));
    EXPECT_FALSE(ccap_test::fileExists(dir / "m"));
    // A missing plate.
    fs::remove(dir / "plates/shot.0002.png");
    run = ccap_test::runTool("ccap-snap", {fx.solved, "-o", dir / "SNAPPED.json", "--svg", dir / "s"});
    EXPECT_EQ(run.status, 2);
    EXPECT_NE(run.err.find("shot.0002.png"), std::string::npos) << run.err;
    EXPECT_FALSE(ccap_test::fileExists(dir / "SNAPPED.json"));
    EXPECT_FALSE(ccap_test::fileExists(dir / "s"));
    // Unknown option values.
    run = ccap_test::runTool("ccap-snap", {fx.solved, "-o", dir / "SNAPPED.json", "--weights", "nope"});
    EXPECT_EQ(run.status, 2);
    EXPECT_NE(run.err.find("--weights"), std::string::npos) << run.err;
}

// More parts than the 15 of earlier versions, with dots and spaces in their names: ccap-snap writes
// them all in one matte file, channels sanitised, held out so they add up to the alpha.
TEST(ToolSnap, MattesHoldAnyNumberOfPartsHeldOut) {
    ccap_test::ScratchDir dir("tool_snap_many");
    const int n = 20;
    const cv::Size size(200, 120);
    std::vector<std::string> pointNames;
    std::vector<Part> parts;
    Positions xy;
    for (int i = 0; i < n; ++i) {
        const double x = 10.0 + (i % 5) * 36.0, y = 10.0 + (i / 5) * 26.0;  // 40x30 quads overlapping their neighbours
        for (const auto& p : {cv::Point2d(x, y), cv::Point2d(x + 40, y), cv::Point2d(x + 40, y + 30), cv::Point2d(x, y + 30)}) {
            pointNames.push_back("p" + std::to_string(xy.size()));
            xy.push_back(p);
        }
        parts.push_back({i == 0 ? "head.main" : i == 1 ? "r upper arm" : "part" + std::to_string(i), {4 * i, 4 * i + 1, 4 * i + 2, 4 * i + 3}});
    }
    fs::create_directories(dir / "plates");
    for (int f = 1; f <= 3; ++f) {
        cv::Mat plate(size, CV_8UC3, cv::Scalar::all(255));
        for (int i = 0; i < n; ++i)
            cv::rectangle(plate, cv::Point(int(xy[4 * i].x), int(xy[4 * i].y)), cv::Point(int(xy[4 * i + 2].x), int(xy[4 * i + 2].y)),
                          cv::Scalar::all(0), 1);
        writeImageAtomic(expandFramePattern(dir / "plates/shot.####.png", f), plate);
    }
    RigLabels labels;
    labels.rig = Rig(pointNames, parts);
    labels.plates = "plates/shot.####.png";
    labels.firstFrame = 1;
    labels.lastFrame = 3;
    labels.keys = {1, 3};
    labels.positions[1] = xy;
    labels.positions[3] = xy;
    labels.path = dir / "rig.json";
    writeShotFile(dir / "SHOT.json", makeShot(labels, dir / "plates/shot.####.png", size));
    Solved solved;
    solved.shotPath = dir / "SHOT.json";
    for (int f = 1; f <= 3; ++f) {
        SolvedFrame sf;
        sf.xy = xy;
        sf.state.assign(xy.size(), f == 2 ? PointState::Solved : PointState::Key);
        solved.frames[f] = sf;
    }
    SubsequenceReport rep;
    rep.firstKey = 1;
    rep.lastKey = 3;
    rep.termination = "test";
    solved.subsequences.push_back(rep);
    writeSolvedFile(dir / "SOLVED.json", solved);

    const auto run = ccap_test::runTool("ccap-snap", {"-q", dir / "SOLVED.json", "-o", dir / "SNAPPED.json", "--mattes", dir / "m"});
    ASSERT_EQ(run.status, 0) << run.err;
    std::vector<std::string> names;
    const cv::Mat m = readImageFloat(dir / "m/matte.0002.exr", &names);
    ASSERT_EQ(m.channels(), 1 + n + 12);
    std::vector<cv::Mat> ch;
    cv::split(m, ch);
    cv::Mat sum(size, CV_32F, cv::Scalar(0)), overlapSum(size, CV_32F, cv::Scalar(0));
    int partChannels = 0;
    for (size_t c = 0; c < names.size(); ++c)
        if (names[c] != "A" && names[c].rfind("CryptoObject", 0) != 0) {
            sum += ch[c];
            ++partChannels;
        }
    EXPECT_EQ(partChannels, n);
    EXPECT_NE(std::find(names.begin(), names.end(), "head_main.A"), names.end());
    EXPECT_NE(std::find(names.begin(), names.end(), "r_upper_arm.A"), names.end());
    const cv::Mat alpha = ch[size_t(std::find(names.begin(), names.end(), "A") - names.begin())];
    EXPECT_EQ(cv::norm(sum, alpha, cv::NORM_INF), 0.0) << "held-out parts add up to the alpha";

    // --no-holdout: the overlaps count twice.
    ASSERT_EQ(ccap_test::runTool("ccap-snap", {"-q", dir / "SOLVED.json", "-o", dir / "SNAPPED2.json", "--mattes", dir / "m2",
                                               "--no-holdout", "--no-cryptomatte"})
                  .status,
              0);
    std::vector<std::string> names2;
    const cv::Mat m2 = readImageFloat(dir / "m2/matte.0002.exr", &names2);
    ASSERT_EQ(m2.channels(), 1 + n);
    cv::Mat total;
    cv::reduce(m2.reshape(1, m2.rows * m2.cols), total, 1, cv::REDUCE_SUM);
    double most = 0;
    cv::minMaxLoc(total, nullptr, &most);
    EXPECT_GT(most, 2.5) << "alpha + two overlapping parts";
}
