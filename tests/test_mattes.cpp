#include <gtest/gtest.h>

#include <cstring>

#include <opencv2/ccap/mattes.hpp>

#include "support.hpp"

using namespace cv::ccap;
using ccap_test::ScratchDir;

namespace {
std::vector<cv::Point2d> square(double x0, double y0, double x1, double y1) {
    return {{x0, y0}, {x1, y0}, {x1, y1}, {x0, y1}};
}

// What Nuke's and Blender's Cryptomatte readers do with a file: find the layer by its `name`
// attribute, read the manifest (name -> hex id), and add up the coverage of every rank whose id
// channel holds the name's id as float bits.
std::map<std::string, cv::Mat> decodeCryptomatte(const std::string& path, const std::string& layer) {
    std::vector<std::string> names;
    ImageMetadata meta;
    const cv::Mat image = readImageFloat(path, &names, &meta);
    std::string prefix;
    for (const auto& [k, v] : meta)
        if (k.rfind("cryptomatte/", 0) == 0 && k.size() > 17 && k.substr(k.size() - 5) == "/name" && v == layer)
            prefix = k.substr(0, k.size() - 4);
    EXPECT_FALSE(prefix.empty()) << "no cryptomatte/<key>/name = " << layer;
    EXPECT_EQ(meta[prefix + "hash"], "MurmurHash3_32");
    EXPECT_EQ(meta[prefix + "conversion"], "uint32_to_float32");
    // The key is the first 7 hex digits of the layer name's hash.
    EXPECT_EQ(prefix, "cryptomatte/" + cv::format("%08x", murmurHash3_32(layer)).substr(0, 7) + "/");
    const Json manifest = Json::parse(meta[prefix + "manifest"]);
    std::vector<cv::Mat> ch;
    cv::split(image, ch);
    auto channel = [&](const std::string& n) -> const cv::Mat& {
        const auto it = std::find(names.begin(), names.end(), n);
        EXPECT_NE(it, names.end()) << n;
        return ch[size_t(it - names.begin())];
    };
    std::map<std::string, cv::Mat> out;
    for (const auto& [name, hex] : manifest.items()) {
        const uint32_t bits = static_cast<uint32_t>(std::stoul(hex.get<std::string>(), nullptr, 16));
        float id;
        std::memcpy(&id, &bits, 4);
        cv::Mat cov(image.size(), CV_32F, cv::Scalar(0));
        for (int level = 0; level < 3; ++level) {
            const std::string base = layer + cv::format("%02d.", level);
            for (const auto& [idCh, covCh] : {std::pair<const char*, const char*>{"R", "G"}, {"B", "A"}}) {
                const cv::Mat& ids = channel(base + idCh);
                const cv::Mat& c = channel(base + covCh);
                for (int y = 0; y < image.rows; ++y)
                    for (int x = 0; x < image.cols; ++x)
                        if (ids.at<float>(y, x) == id) cov.at<float>(y, x) += c.at<float>(y, x);
            }
        }
        out[name] = cov;
    }
    return out;
}

cv::Mat channelOf(const std::string& path, const std::string& name) {
    std::vector<std::string> names;
    const cv::Mat image = readImageFloat(path, &names);
    const auto it = std::find(names.begin(), names.end(), name);
    EXPECT_NE(it, names.end()) << name;
    cv::Mat c;
    cv::extractChannel(image, c, int(it - names.begin()));
    return c;
}

cv::Mat full(const FrameMattes& m, const cv::Mat& boxed, cv::Size size) {
    cv::Mat out(size, CV_32F, cv::Scalar(0));
    if (m.box.area() > 0) boxed.copyTo(out(m.box));
    return out;
}
}  // namespace

TEST(Mattes, MurmurHashAndCryptomatteIds) {
    // MurmurHash3_x86_32, seed 0: published reference values.
    EXPECT_EQ(murmurHash3_32(""), 0u);
    EXPECT_EQ(murmurHash3_32("hello"), 0x248bfa47u);
    EXPECT_EQ(murmurHash3_32("The quick brown fox jumps over the lazy dog"), 0x2e4ff723u);
    // The float fix-up: ids never read as denormal, inf or NaN; otherwise the hash unchanged.
    int fixed = 0;
    for (int i = 0; i < 2000; ++i) {
        const std::string name = "part" + std::to_string(i);
        const uint32_t h = murmurHash3_32(name), id = cryptomatteId(name);
        const uint32_t e = (h >> 23) & 0xff;
        if (e == 0 || e == 0xff) {
            EXPECT_EQ(id, h ^ (1u << 23));
            ++fixed;
        } else {
            EXPECT_EQ(id, h);
        }
        EXPECT_TRUE(std::isnormal(cryptomatteIdFloat(name))) << name;
    }
    EXPECT_GT(fixed, 0) << "2000 names should include some with exponent 0 or 255 (1 in 128)";
}

TEST(Mattes, HoldoutSplitsOverlapsByDepthSoPartsSumToTheUnion) {
    const cv::Size size(40, 30);
    const std::vector<std::vector<cv::Point2d>> outlines{square(4.3, 5.2, 24.7, 20.1), square(14.6, 9.4, 33.2, 26.8)};
    const FrameMattes overlap = computeMattes(outlines, size, 4);
    const std::vector<int> order{0, 1};  // part 1 in front
    const FrameMattes held = computeMattes(outlines, size, 4, &order);
    const cv::Mat own0 = renderCoverage(outlines[0], size, 4), own1 = renderCoverage(outlines[1], size, 4);
    EXPECT_EQ(cv::norm(full(overlap, overlap.parts[0], size), own0, cv::NORM_INF), 0.0);
    EXPECT_EQ(cv::norm(full(held, held.parts[1], size), own1, cv::NORM_INF), 0.0) << "the front part is whole";
    const cv::Mat sum = full(held, held.parts[0] + held.parts[1], size);
    EXPECT_EQ(cv::norm(sum, full(held, held.all, size), cv::NORM_INF), 0.0) << "held-out parts add up to the union";
    double maxOverlap = 0;
    cv::minMaxLoc(full(overlap, overlap.parts[0] + overlap.parts[1], size), nullptr, &maxOverlap);
    EXPECT_NEAR(maxOverlap, 2.0, 1e-6) << "without hold-out the overlap counts twice";
    // The back part loses exactly the overlap's area.
    const double overlapArea = (24.7 - 14.6) * (20.1 - 9.4);
    EXPECT_NEAR(cv::sum(held.parts[0])[0], cv::sum(own0)[0] - overlapArea, 0.5);
    // Reversed order: now part 0 is whole.
    const std::vector<int> reversed{1, 0};
    const FrameMattes back = computeMattes(outlines, size, 4, &reversed);
    EXPECT_EQ(cv::norm(full(back, back.parts[0], size), own0, cv::NORM_INF), 0.0);
}

TEST(Mattes, DepthOrderFromTheKeysLayers) {
    Shot shot;
    shot.rig = ccap_test::twoPartRig();
    shot.firstFrame = 1;
    shot.lastFrame = 9;
    shot.keys = {1, 5, 9};
    EXPECT_EQ(partsBackToFront(shot, 3), (std::vector<int>{0, 1})) << "no layers: later parts in front";
    shot.keyLayers = {{1, {1, 0}}, {5, {0, 1}}, {9, {0, 5}}};
    EXPECT_EQ(partsBackToFront(shot, 1), (std::vector<int>{1, 0}));
    EXPECT_EQ(partsBackToFront(shot, 5), (std::vector<int>{0, 1}));
    EXPECT_EQ(partsBackToFront(shot, 3), (std::vector<int>{0, 1})) << "1+0 vs 0+1: equal sums keep the rig order";
    shot.keyLayers[1] = {3, 0};
    EXPECT_EQ(partsBackToFront(shot, 3), (std::vector<int>{1, 0})) << "3+0 vs 0+1";
    EXPECT_EQ(partsBackToFront(shot, 7), (std::vector<int>{0, 1}));
}

TEST(Mattes, ChannelNamesAreSanitisedAndUnique) {
    EXPECT_EQ(matteLayerName("head.main"), "head_main");
    EXPECT_EQ(matteLayerName("r upper arm"), "r_upper_arm");
    EXPECT_EQ(matteLayerName("1st"), "_1st");
    EXPECT_EQ(matteLayerName("rgba"), "rgba_");
    EXPECT_EQ(matteLayerName("CryptoObject00"), "CryptoObject00_");
    EXPECT_EQ(matteLayerName("torso_2"), "torso_2");
    EXPECT_EQ(matteLayerName(""), "_");
    Rig rig({"a", "b", "c", "d", "e"}, {{"a b", {0, 1, 2}}, {"a.b", {1, 2, 3}}, {"alpha", {2, 3, 4}}});
    EXPECT_EQ(matteChannelNames(rig), (std::vector<std::string>{"A", "a_b.A", "a_b_2.A", "alpha_.A"}));
}

// Forty parts in one file (the old limit was 15), read back as a compositor would: the part
// mattes by channel name, and the Cryptomatte decoded from its manifest, equal to the held-out mattes.
TEST(Mattes, ManyPartsAndCryptomatteReadBack) {
    ScratchDir dir("mattes_many");
    const cv::Size size(64, 48);
    std::vector<std::string> pointNames;
    std::vector<Part> parts;
    std::vector<std::vector<cv::Point2d>> outlines;
    for (int i = 0; i < 40; ++i) {
        for (int k = 0; k < 3; ++k) pointNames.push_back("p" + std::to_string(3 * i + k));
        parts.push_back({"part " + std::to_string(i) + ".x", {3 * i, 3 * i + 1, 3 * i + 2}});
        // Overlapping triangles across the frame.
        const double x = 2.0 + (i % 8) * 7.3, y = 2.0 + (i / 8) * 8.1;
        outlines.push_back({{x, y}, {x + 13.5, y + 2.2}, {x + 4.1, y + 12.7}});
    }
    const Rig rig(pointNames, parts);
    std::vector<int> order(40);
    for (int i = 0; i < 40; ++i) order[size_t(i)] = (i * 17) % 40;  // any depth order
    const FrameMattes held = computeMattes(outlines, size, 4, &order);
    const std::string path = dir / "matte.0001.exr";
    writeMatteFile(path, rig, held, held, size);

    const auto names = matteChannelNames(rig);
    ASSERT_EQ(names.size(), 41u);
    EXPECT_EQ(names[1], "part_0_x.A");
    cv::Mat sum(size, CV_32F, cv::Scalar(0));
    for (int p = 0; p < 40; ++p) {
        const cv::Mat m = channelOf(path, names[size_t(p) + 1]);
        EXPECT_EQ(cv::norm(m, full(held, held.parts[size_t(p)], size), cv::NORM_INF), 0.0) << "k/16 is exact in half";
        sum += m;
    }
    EXPECT_EQ(cv::norm(sum, channelOf(path, "A"), cv::NORM_INF), 0.0);

    const auto decoded = decodeCryptomatte(path, "CryptoObject");
    ASSERT_EQ(decoded.size(), 40u);
    double worst = 0;
    for (int p = 0; p < 40; ++p) {
        const cv::Mat& cov = decoded.at(rig.parts()[size_t(p)].name);
        // At most 6 ranks per pixel: here no pixel has more than 6 parts, so it is exact.
        worst = std::max(worst, cv::norm(cov, full(held, held.parts[size_t(p)], size), cv::NORM_INF));
    }
    EXPECT_EQ(worst, 0.0);
    // Ranks are ordered by coverage: rank 0's coverage is never below rank 1's.
    const cv::Mat g = channelOf(path, "CryptoObject00.G"), a = channelOf(path, "CryptoObject00.A");
    EXPECT_EQ(cv::countNonZero(g < a), 0);

    MatteFileOptions none;
    none.cryptomatteRanks = 0;
    writeMatteFile(dir / "plain.exr", rig, held, held, size, none);
    std::vector<std::string> plain;
    readImageFloat(dir / "plain.exr", &plain);
    EXPECT_EQ(plain.size(), 41u);
}
