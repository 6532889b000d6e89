// SVG: writing outlines, reading shapes/paths/transforms, and importing key-frame labels.
#include <opencv2/ccap/svg.hpp>

#include <filesystem>
#include <fstream>

#include <gtest/gtest.h>

#include <opencv2/ccap/error.hpp>
#include <opencv2/ccap/rig.hpp>

#include "support.hpp"

using namespace cv::ccap;
namespace fs = std::filesystem;

namespace {

void writeText(const fs::path& p, const std::string& text) {
    std::ofstream(p) << text;
}

std::string svgWrap(const std::string& body, const std::string& extra = "") {
    return "<?xml version=\"1.0\"?>\n<!-- a comment -->\n<svg xmlns=\"http://www.w3.org/2000/svg\" " + extra + ">\n" + body +
           "\n</svg>\n";
}

void expectNear(const std::vector<cv::Point2d>& got, const std::vector<cv::Point2d>& want, double tol = 1e-9) {
    ASSERT_EQ(got.size(), want.size());
    for (size_t i = 0; i < got.size(); ++i) {
        EXPECT_NEAR(got[i].x, want[i].x, tol) << "vertex " << i;
        EXPECT_NEAR(got[i].y, want[i].y, tol) << "vertex " << i;
    }
}

}  // namespace

TEST(Svg, WrittenOutlinesReadBackIdentically) {
    const ccap_test::ScratchDir scratch("svg-roundtrip");  // removed also when an assertion fails
    const fs::path dir = scratch.path();
    std::vector<std::string> ids{"head", "upper arm & <hand>"};
    std::vector<std::vector<cv::Point2d>> outlines{{{10.25, 20.5}, {100.125, 22.0}, {60.0, 80.75}},
                                                   {{0, 0}, {5.5, 0}, {5.5, 7.25}, {0, 7.25}, {-0.5, 3.0}}};
    SvgWriteOptions opt;
    opt.plateHref = "../plates/shot.1001.png";
    opt.title = "frame 1001";
    writeSvgFile((dir / "a.svg").string(), ids, outlines, cv::Size(640, 360), opt);
    const auto shapes = readSvgShapes((dir / "a.svg").string());
    ASSERT_EQ(shapes.size(), 2u);  // the plate <image> is not a shape
    for (size_t i = 0; i < 2; ++i) {
        EXPECT_EQ(shapes[i].id, ids[i]);
        expectNear(shapes[i].vertices, outlines[i], 5e-4);
    }
    const std::string text = svgDocument(ids, outlines, cv::Size(640, 360), opt);
    EXPECT_NE(text.find("width=\"640\" height=\"360\" viewBox=\"0 0 640 360\""), std::string::npos);
    // Pixel centre (10.25, 20.5) is SVG (10.75, 21).
    EXPECT_NE(text.find("M 10.75,21 L"), std::string::npos);
}

TEST(Svg, PathCommandsAbsoluteRelativeAndCurves) {
    const std::string svg = svgWrap(
        "<path id=\"p\" d=\"M10.5,10.5 l10,0 H40.5 v10 c0,5 -5,10 -10,10 Q 20 40 15.5 30.5 z\"/>"
        "<path id=\"q\" d=\"m 1 1 h 4 0 0 2 2 V 9 A 2 2 0 01 1.5 9.5 Z\"/>"
        "<polygon id=\"tri\" points=\"0.5,0.5 10.5,0.5 5.5,8.5 0.5,0.5\"/>"
        "<polyline id=\"pl\" points=\"1,1 3,1,3,3\"/>"
        "<rect id=\"r\" x=\"2\" y=\"3\" width=\"4\" height=\"5\"/>");
    const auto shapes = parseSvgShapes(svg, "inline.svg");
    ASSERT_EQ(shapes.size(), 5u);
    const cv::Point2d h(0.5, 0.5);
    expectNear(shapes[0].vertices, {cv::Point2d(10.5, 10.5) - h, cv::Point2d(20.5, 10.5) - h, cv::Point2d(40.5, 10.5) - h,
                                    cv::Point2d(40.5, 20.5) - h, cv::Point2d(30.5, 30.5) - h, cv::Point2d(15.5, 30.5) - h});
    // "h 4 0 0" repeats h: 4, then 0, then 0... then "2 2" is two more h.
    expectNear(shapes[1].vertices, {cv::Point2d(1, 1) - h, cv::Point2d(5, 1) - h, cv::Point2d(5, 1) - h,
                                    cv::Point2d(5, 1) - h, cv::Point2d(7, 1) - h, cv::Point2d(9, 1) - h,
                                    cv::Point2d(9, 9) - h, cv::Point2d(1.5, 9.5) - h});
    expectNear(shapes[2].vertices, {{0, 0}, {10, 0}, {5, 8}});
    expectNear(shapes[3].vertices, {{0.5, 0.5}, {2.5, 0.5}, {2.5, 2.5}});
    expectNear(shapes[4].vertices, {{1.5, 2.5}, {5.5, 2.5}, {5.5, 7.5}, {1.5, 7.5}});
}

TEST(Svg, TransformsOfElementAndGroupsAndViewBox) {
    const std::string svg = svgWrap(
        "<g transform=\"translate(100,50)\"><g transform=\"scale(2)\">"
        "<polygon id=\"a\" points=\"0,0 10,0 0,10\" transform=\"matrix(1 0 0 1 1 2)\"/>"
        "</g></g>"
        "<defs><polygon id=\"hidden\" points=\"0,0 1,0 0,1\"/></defs>"
        "<polygon id=\"b\" points=\"0,0 10,0 0,10\" transform=\"rotate(90)\"/>",
        "width=\"200\" height=\"100\" viewBox=\"0 0 100 50\"");
    const auto shapes = parseSvgShapes(svg, "t.svg");
    ASSERT_EQ(shapes.size(), 2u);
    // viewBox scale 2, then translate(100,50) scale(2) matrix(+1,+2).
    expectNear(shapes[0].vertices, {{2 * (100 + 2 * 1) - 0.5, 2 * (50 + 2 * 2) - 0.5},
                                    {2 * (100 + 2 * 11) - 0.5, 2 * (50 + 2 * 2) - 0.5},
                                    {2 * (100 + 2 * 1) - 0.5, 2 * (50 + 2 * 12) - 0.5}},
               1e-9);
    expectNear(shapes[1].vertices, {{-0.5, -0.5}, {-0.5, 19.5}, {-20.5, -0.5}}, 1e-9);
}

TEST(Svg, MalformedInputNamesFileAndLine) {
    try {
        parseSvgShapes("<svg>\n<path id=\"x\" d=\"M 0 0 L 1\"/>\n</svg>", "bad.svg");
        FAIL();
    } catch (const InputError& e) {
        EXPECT_EQ(e.file(), "bad.svg");
        EXPECT_EQ(e.where(), "line 2");
    }
    EXPECT_THROW(parseSvgShapes("<svg><g></svg>", "bad.svg"), InputError);
    EXPECT_THROW(parseSvgShapes("<svg><path d=\"M0 0 L1 1 L 2 0 Z M 5 5 L 6 6 L 7 5\"/></svg>", "two.svg"), InputError);
    EXPECT_THROW(parseSvgShapes("<svg><g transform=\"frobnicate(1)\"><path d=\"M0 0 L1 1 L2 0\"/></g></svg>", "t.svg"),
                 InputError);
    EXPECT_THROW(parseSvgShapes("<html/>", "h.svg"), InputError);
}

TEST(Svg, KeyFrameLabelsMergeSharedVertices) {
    const ccap_test::ScratchDir scratch("svg-rig");  // removed also when an assertion fails
    const fs::path dir = scratch.path();
    // Two squares sharing an edge (vertices off by a fraction of a pixel, as drawn by hand), and a
    // triangle touching nothing.
    auto doc = [](double dx, double jitter) {
        const auto P = [&](double x, double y) { return std::to_string(x + dx) + "," + std::to_string(y); };
        return svgWrap("<polygon id=\"left\" points=\"" + P(10, 10) + " " + P(50, 10) + " " + P(50, 50) + " " + P(10, 50) +
                       "\"/>\n<path id=\"right\" d=\"M " + P(50 + jitter, 10) + " L " + P(90, 10) + " L " + P(90, 50) +
                       " L " + P(50 - jitter, 50 + jitter) + " Z\"/>\n<polygon id=\"tri\" points=\"" + P(200, 10) + " " +
                       P(220, 10) + " " + P(210, 30) + "\"/>");
    };
    writeText(dir / "k1.svg", doc(0, 0.3));
    writeText(dir / "k2.svg", doc(12, 0.2));
    const RigLabels labels = rigFromSvg({{1001, (dir / "k1.svg").string()}, {1016, (dir / "k2.svg").string()}}, 1.0);
    const Rig& rig = labels.rig;
    ASSERT_EQ(rig.numParts(), 3);
    EXPECT_EQ(rig.numPoints(), 4 + 2 + 3);
    EXPECT_EQ(rig.parts()[0].name, "left");
    EXPECT_EQ(rig.parts()[1].points[0], rig.parts()[0].points[1]);
    EXPECT_EQ(rig.parts()[1].points[3], rig.parts()[0].points[2]);
    // 4 + 4 + 3 edges, the shared one counted once.
    EXPECT_EQ(rig.segments().size(), 10u);
    EXPECT_EQ(labels.keys, (std::vector<int>{1001, 1016}));
    EXPECT_EQ(labels.firstFrame, 1001);
    EXPECT_EQ(labels.lastFrame, 1016);
    const auto& k2 = labels.positions.at(1016);
    const int shared = rig.parts()[0].points[1];
    EXPECT_NEAR(k2[shared].x, 50 + 12 + 0.1 - 0.5, 1e-6);  // mean of 50 and 50.2, minus half a pixel
    EXPECT_NEAR(k2[shared].y, 9.5, 1e-6);
}

TEST(Svg, KeyFrameLayersAreTheShapesDocumentOrderWhenAsked) {
    const ccap_test::ScratchDir scratch("svg-layers");  // removed also when an assertion fails
    const fs::path dir = scratch.path();
    const std::string a = "<polygon id=\"arm\" points=\"0,0 10,0 10,10\"/>";
    const std::string b = "<polygon id=\"body\" points=\"50,0 60,0 60,10\"/>";
    writeText(dir / "k1.svg", svgWrap(a + "\n" + b));
    writeText(dir / "k2.svg", svgWrap(b + "\n<g>" + a + "</g>"));  // the arm drawn over the body now
    const std::vector<std::pair<int, std::string>> keys{{1, (dir / "k1.svg").string()}, {9, (dir / "k2.svg").string()}};
    EXPECT_TRUE(rigFromSvg(keys, 1.0).layers.empty());
    const RigLabels labels = rigFromSvg(keys, 1.0, true);
    ASSERT_EQ(labels.rig.parts()[0].name, "arm");
    EXPECT_EQ(labels.layers.at(1), (std::vector<int>{0, 1}));
    EXPECT_EQ(labels.layers.at(9), (std::vector<int>{1, 0}));
}

TEST(Svg, KeyFrameLabelsRefuseMismatches) {
    const ccap_test::ScratchDir scratch("svg-rigbad");  // removed also when an assertion fails
    const fs::path dir = scratch.path();
    writeText(dir / "k1.svg", svgWrap("<polygon id=\"a\" points=\"0,0 10,0 10,10 0,10\"/>"
                                      "<polygon id=\"b\" points=\"10,0 20,0 10,10\"/>"));
    writeText(dir / "fewer.svg", svgWrap("<polygon id=\"a\" points=\"0,0 10,0 10,10\"/>"
                                         "<polygon id=\"b\" points=\"10,0 20,0 10,10\"/>"));
    writeText(dir / "missing.svg", svgWrap("<polygon id=\"a\" points=\"0,0 10,0 10,10 0,10\"/>"));
    writeText(dir / "apart.svg", svgWrap("<polygon id=\"a\" points=\"0,0 10,0 10,10 0,10\"/>"
                                         "<polygon id=\"b\" points=\"15,0 20,0 10,10\"/>"));
    const std::string k1 = (dir / "k1.svg").string();
    auto expectError = [&](const std::string& name, const std::string& id) {
        const std::string f = (dir / name).string();
        try {
            rigFromSvg({{1, k1}, {5, f}}, 1.0);
            FAIL() << name;
        } catch (const InputError& e) {
            EXPECT_EQ(e.file(), f) << e.what();
            EXPECT_EQ(e.where(), "#" + id) << e.what();
        }
    };
    expectError("fewer.svg", "a");
    expectError("missing.svg", "b");
    expectError("apart.svg", "b");
    EXPECT_THROW(rigFromSvg({{5, k1}, {1, k1}}, 1.0), InputError);
}

// Hostile SVGs found by fuzz/fuzz_svg_readers or written against its limits: each is one InputError,
// never a stack overflow, a coordinate RIG/SHOT.json cannot hold, or minutes of merging.
TEST(Svg, HostileInputIsRefusedWithinLimits) {
    std::string deep = "<svg>";
    for (int i = 0; i < 20000; ++i) deep += "<g>";  // overflowed the stack of the recursive reader
    const std::string nested = ccap_test::inputErrorOf([&] { parseSvgShapes(deep, "deep.svg"); });
    EXPECT_NE(nested.find("deep.svg: line 1: elements nested deeper than 256 levels"), std::string::npos) << nested;
    std::string ok = "<svg>";
    for (int i = 0; i < 250; ++i) ok += "<g>";
    ok += "<polygon id=\"a\" points=\"0,0 10,0 10,10\"/>";
    for (int i = 0; i < 250; ++i) ok += "</g>";
    EXPECT_EQ(parseSvgShapes(ok + "</svg>", "ok.svg").size(), 1u);

    const std::string far = ccap_test::inputErrorOf([&] {
        parseSvgShapes("<svg><g transform=\"scale(1e300)\"><polygon id=\"a\" points=\"0,0 10,0 10,1e10\"/></g></svg>", "far.svg");
    });
    EXPECT_NE(far.find("far.svg: line 1: shape 'a' has a vertex beyond +-1e15 or not finite"), std::string::npos) << far;

    ccap_test::ScratchDir scratch("svg-hostile");
    std::string many = "<svg><polygon id=\"a\" points=\"";
    for (int i = 0; i <= kMaxRigPoints; ++i) many += std::to_string(i) + "," + std::to_string(i % 2) + " ";
    ccap_test::writeFile(scratch / "many.svg", many + "\"/></svg>");
    const std::string points = ccap_test::inputErrorOf([&] { rigFromSvg({{1, scratch / "many.svg"}}); });
    EXPECT_NE(points.find("many.svg: #a: more than 10000 points"), std::string::npos) << points;
}
