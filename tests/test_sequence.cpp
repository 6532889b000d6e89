#include <gtest/gtest.h>

#include <chrono>
#include <filesystem>

#include <OpenImageIO/imageio.h>

#include <opencv2/imgproc.hpp>

#include "support.hpp"

using namespace cv::ccap;
using ccap_test::ScratchDir;
using ccap_test::inputErrorOf;
namespace OIIO = OIIO_NAMESPACE;

namespace {

// Writes a float RGB EXR whose data window is a sub-rectangle of a larger display window.
void writeWindowedExr(const std::string& path, cv::Size display, cv::Rect data, float value, OIIO::TypeDesc type,
                      const std::string& compression) {
    OIIO::ImageSpec spec(data.width, data.height, 3, type);
    spec.x = data.x;
    spec.y = data.y;
    spec.full_x = 0;
    spec.full_y = 0;
    spec.full_width = display.width;
    spec.full_height = display.height;
    spec.attribute("compression", compression);
    std::vector<float> pixels(static_cast<size_t>(data.area()) * 3, value);
    auto out = OIIO::ImageOutput::create(path);
    ASSERT_TRUE(out && out->open(path, spec));
    ASSERT_TRUE(out->write_image(OIIO::TypeDesc::FLOAT, pixels.data()));
    out->close();
}
}  // namespace

TEST(Sequence, FramePatterns) {
    EXPECT_EQ(expandFramePattern("a/shot.####.png", 7), "a/shot.0007.png");
    EXPECT_EQ(expandFramePattern("shot.######.exr", 1001), "shot.001001.exr");
    EXPECT_EQ(expandFramePattern("shot.%04d.png", 12), "shot.0012.png");
    EXPECT_EQ(expandFramePattern("shot.%d.png", 12), "shot.12.png");
    EXPECT_EQ(expandFramePattern("shot.####.png", 12345), "shot.12345.png");
    EXPECT_EQ(expandFramePattern("still.png", 3), "still.png");
    EXPECT_TRUE(hasFrameToken("x.%03d.tif"));
    EXPECT_FALSE(hasFrameToken("x.tif"));
    EXPECT_FALSE(hasFrameToken("x.$HOME.tif"));
}

// oiiotool's wildcards (its documentation, "Frame sequences"): '#' 4 digits, '@' one, combined;
// printf; Houdini's $F; a range before the wildcard. Runs of '#' alone keep the contract's meaning.
TEST(Sequence, FramePatternsAsOiiotoolReadsThem) {
    EXPECT_EQ(expandFramePattern("plate.#.exr", 7), "plate.0007.exr");
    EXPECT_EQ(expandFramePattern("plate.@.exr", 7), "plate.7.exr");
    EXPECT_EQ(expandFramePattern("plate.@@@.exr", 7), "plate.007.exr");
    EXPECT_EQ(expandFramePattern("plate.#@@.exr", 7), "plate.000007.exr");
    EXPECT_EQ(expandFramePattern("plate.@#.exr", 7), "plate.00007.exr");
    EXPECT_EQ(expandFramePattern("plate.##.exr", 7), "plate.07.exr");
    EXPECT_EQ(expandFramePattern("plate.%03d.exr", 7), "plate.007.exr");
    EXPECT_EQ(expandFramePattern("plate.$F4.exr", 7), "plate.0007.exr");
    EXPECT_EQ(expandFramePattern("plate.$F.exr", 7), "plate.7.exr");
    EXPECT_EQ(expandFramePattern("plate_${F3}_v2.exr", 12), "plate_012_v2.exr");
    EXPECT_EQ(expandFramePattern("plate.${F}.exr", 12), "plate.12.exr");
    EXPECT_EQ(expandFramePattern("plate.$FF.exr", 7), "plate.$FF.exr") << "$FF is Houdini's float frame, not a token";
    EXPECT_EQ(expandFramePattern("plate_$F3_v2.exr", 7), "plate_$F3_v2.exr") << "Houdini reads the variable F3_v2";
    EXPECT_EQ(expandFramePattern("/mnt/$Foo/p.#.exr", 7), "/mnt/$Foo/p.0007.exr");
    EXPECT_EQ(expandFramePattern("plate.#.exr", 12345), "plate.12345.exr");
    // Only the first token is a frame number.
    EXPECT_EQ(expandFramePattern("v#/plate.#.exr", 3), "v0003/plate.#.exr");

    EXPECT_EQ(expandFramePattern("plate.1001-1012#.exr", 1005), "plate.1005.exr");
    EXPECT_EQ(expandFramePattern("plate.1-12%04d.exr", 5), "plate.0005.exr");
    EXPECT_EQ(expandFramePattern("shot-3/plate.1-12@@.exr", 5), "shot-3/plate.05.exr");
    int first = 0, last = 0;
    ASSERT_TRUE(patternFrameRange("plate.1001-1012#.exr", &first, &last));
    EXPECT_EQ(first, 1001);
    EXPECT_EQ(last, 1012);
    ASSERT_TRUE(patternFrameRange("plate.12-1#.exr", &first, &last)) << "backward ranges are reordered";
    EXPECT_EQ(first, 1);
    EXPECT_EQ(last, 12);
    EXPECT_FALSE(patternFrameRange("plate.#.exr", &first, &last));
    EXPECT_FALSE(patternFrameRange("shot-1001.#.exr", &first, &last)) << "no digits before the '-': not a range";
    EXPECT_EQ(expandFramePattern("shot-1001.#.exr", 2), "shot-1001.0002.exr");
}

TEST(Sequence, RangePatternReadsItsFramesAndRefusesOthers) {
    ScratchDir dir("seq_range");
    for (int f = 1; f <= 3; ++f) writeImageAtomic(dir / cv::format("p.%04d.png", f), cv::Mat(8, 8, CV_8UC3, cv::Scalar::all(f)));
    PlateSequence seq(dir / "p.1-3#.png", 1, 3);
    EXPECT_NO_THROW(seq.checkAll());
    EXPECT_EQ(seq.readWorking(2).at<cv::Vec3b>(0, 0), cv::Vec3b(2, 2, 2));
    const std::string err = inputErrorOf([&] { PlateSequence(dir / "p.1-3#.png", 1, 4).checkAll(); });
    EXPECT_NE(err.find("frames 1..4: outside the pattern's frame range 1-3"), std::string::npos) << err;
}

TEST(Sequence, ColourSpacesAreCheckedBeforeAnyRead) {
    ScratchDir dir("seq_colour");
    writeImageAtomic(dir / "p.0001.png", cv::Mat(8, 8, CV_8UC3, cv::Scalar::all(9)));
    EXPECT_NO_THROW(PlateSequence(dir / "p.####.png", 1, 1, "linear").checkColorSpace());
    EXPECT_NO_THROW(PlateSequence(dir / "p.####.png", 1, 1, "auto").checkColorSpace());
    const std::string bogus = inputErrorOf([&] { PlateSequence(dir / "p.####.png", 1, 1, "bogus").checkAll(); });
    EXPECT_NE(bogus.find("--plate-colorspace: bogus: unknown colour space"), std::string::npos) << bogus;
    const std::string config = inputErrorOf(
        [&] { PlateSequence(dir / "p.####.png", 1, 1, "linear", dir / "none.ocio").checkColorSpace(); });
    EXPECT_NE(config.find("none.ocio: missing (--colorconfig)"), std::string::npos) << config;

    // A studio's own OCIO config: a space only it knows (scene-linear at half brightness).
    const std::string studioConfig = std::string(CCAP_SOURCE_DIR) + "/tests/data/studio.ocio";
    writeWindowedExr(dir / "hb.0001.exr", {8, 8}, {0, 0, 8, 8}, 0.09f, OIIO::TypeDesc::FLOAT, "zip");
    const PlateSequence studio(dir / "hb.####.exr", 1, 1, "half-bright", studioConfig);
    EXPECT_NO_THROW(studio.checkAll());
    EXPECT_NEAR(studio.readWorking(1).at<cv::Vec3b>(4, 4)[1], 118, 1) << "0.09 x 2 = 0.18 linear is 118/255 in sRGB";
    const std::string unknown = inputErrorOf([&] { PlateSequence(dir / "hb.####.exr", 1, 1, "half-bright").checkAll(); });
    EXPECT_NE(unknown.find("half-bright: unknown colour space"), std::string::npos) << unknown;
    EXPECT_EQ(resolveColorSpace("auto", "a.EXR"), "linear");
    EXPECT_EQ(resolveColorSpace("auto", "a.png"), "sRGB");
    EXPECT_EQ(resolveColorSpace("ACEScg", "a.png"), "ACEScg");
}

TEST(Sequence, ReadsEveryFormatAndChannelLayout) {
    ScratchDir dir("seq_formats");
    cv::Mat bgr(24, 32, CV_8UC3, cv::Scalar(10, 120, 240));  // B G R
    cv::Mat grey(24, 32, CV_8UC1, cv::Scalar(77));
    cv::Mat bgra(24, 32, CV_8UC4, cv::Scalar(10, 120, 240, 255));
    cv::Mat bgr16;
    bgr.convertTo(bgr16, CV_16UC3, 257.0);
    writeImageAtomic(dir / "rgb.0001.png", bgr);
    writeImageAtomic(dir / "grey.0001.png", grey);
    writeImageAtomic(dir / "rgba.0001.png", bgra);
    writeImageAtomic(dir / "rgb16.0001.png", bgr16);
    writeImageAtomic(dir / "rgb.0001.tif", bgr);
    writeImageAtomic(dir / "rgb.0001.jpg", bgr);
    for (const char* name : {"rgb.####.png", "rgba.####.png", "rgb16.####.png", "rgb.####.tif"}) {
        const cv::Mat w = PlateSequence(dir / name, 1, 1).readWorking(1);
        ASSERT_EQ(w.type(), CV_8UC3) << name;
        EXPECT_EQ(w.at<cv::Vec3b>(5, 5), cv::Vec3b(10, 120, 240)) << name;
    }
    const cv::Vec3b jpg = PlateSequence(dir / "rgb.####.jpg", 1, 1).readWorking(1).at<cv::Vec3b>(5, 5);
    EXPECT_NEAR(jpg[2], 240, 6);
    EXPECT_EQ(PlateSequence(dir / "grey.####.png", 1, 1).readWorking(1).at<cv::Vec3b>(3, 3), cv::Vec3b(77, 77, 77));
}

// The 8-bit fast path of readWorking must give exactly what the general float path gives.
TEST(Sequence, EightBitFastPathMatchesTheFloatPath) {
    ScratchDir dir("seq_fast");
    cv::Mat noise(37, 53, CV_8UC4);
    cv::randu(noise, 0, 256);
    cv::Mat bgr, grey;
    cv::cvtColor(noise, bgr, cv::COLOR_BGRA2BGR);
    cv::cvtColor(bgr, grey, cv::COLOR_BGR2GRAY);
    writeImageAtomic(dir / "rgba.0001.png", noise);
    writeImageAtomic(dir / "rgb.0001.tif", bgr);
    writeImageAtomic(dir / "grey.0001.png", grey);
    for (const char* name : {"rgba.####.png", "rgb.####.tif", "grey.####.png"}) {
        PlateSequence seq(dir / name, 1, 1);
        const cv::Mat fast = seq.readWorking(1);
        const cv::Mat plate = seq.readFloat(1);
        std::vector<cv::Mat> ch;
        cv::split(plate, ch);
        cv::Mat rgb, expected;
        if (ch.size() >= 3)
            cv::merge(std::vector<cv::Mat>{ch[2], ch[1], ch[0]}, rgb);
        else
            cv::merge(std::vector<cv::Mat>{ch[0], ch[0], ch[0]}, rgb);
        rgb.convertTo(expected, CV_8UC3, 255.0);
        ASSERT_EQ(fast.type(), CV_8UC3) << name;
        EXPECT_EQ(cv::norm(fast, expected, cv::NORM_INF), 0.0) << name;
    }
    // RGB input comes back unchanged (RGBA is premultiplied on read, so it differs from bgr).
    EXPECT_EQ(cv::norm(PlateSequence(dir / "rgb.####.tif", 1, 1).readWorking(1), bgr, cv::NORM_INF), 0.0);
}

TEST(Sequence, ExrDisplayWindowAndLinearToSrgb) {
    ScratchDir dir("seq_exr");
    // 0.18 scene-linear is about 118/255 in sRGB.
    writeWindowedExr(dir / "half.0001.exr", {40, 30}, {10, 5, 20, 10}, 0.18f, OIIO::TypeDesc::HALF, "piz");
    writeWindowedExr(dir / "float.0001.exr", {40, 30}, {10, 5, 20, 10}, 0.18f, OIIO::TypeDesc::FLOAT, "zip");
    for (const char* name : {"half.####.exr", "float.####.exr"}) {
        PlateSequence seq(dir / name, 1, 1);
        EXPECT_EQ(seq.size(), cv::Size(40, 30));
        const cv::Mat w = seq.readWorking(1);
        ASSERT_EQ(w.size(), cv::Size(40, 30));
        EXPECT_EQ(w.at<cv::Vec3b>(0, 0), cv::Vec3b(0, 0, 0)) << "outside the data window is black";
        EXPECT_NEAR(w.at<cv::Vec3b>(5 + 3, 10 + 3)[1], 118, 2);
        EXPECT_EQ(w.at<cv::Vec3b>(4, 12), cv::Vec3b(0, 0, 0));
        EXPECT_NE(w.at<cv::Vec3b>(5, 12), cv::Vec3b(0, 0, 0));
        // Asked to treat it as sRGB, values are taken as they are.
        const cv::Mat raw = PlateSequence(dir / name, 1, 1, "sRGB").readWorking(1);
        EXPECT_NEAR(raw.at<cv::Vec3b>(8, 13)[0], 46, 1);
    }
}

TEST(Sequence, MissingAndMismatchedFramesAreNamed) {
    ScratchDir dir("seq_bad");
    writeImageAtomic(dir / "s.0001.png", cv::Mat(20, 30, CV_8UC3, cv::Scalar::all(9)));
    writeImageAtomic(dir / "s.0002.png", cv::Mat(20, 31, CV_8UC3, cv::Scalar::all(9)));
    ccap_test::writeFile(dir / "s.0004.png", "not a png");
    PlateSequence seq(dir / "s.####.png", 1, 4);
    const std::string size = inputErrorOf([&] { seq.checkAll(); });
    EXPECT_NE(size.find("s.0002.png: frame 2: is 31x20; frame 1 is 30x20"), std::string::npos) << size;
    EXPECT_NE(inputErrorOf([&] { seq.readWorking(3); }).find("s.0003.png: frame 3: missing"), std::string::npos);
    EXPECT_NE(inputErrorOf([&] { seq.readWorking(4); }).find("frame 4: truncated or damaged PNG"), std::string::npos);
    EXPECT_NE(inputErrorOf([&] { seq.readWorking(2); }).find("frame 2"), std::string::npos);
}

TEST(Sequence, WriteImageRoundTripWithChannelNamesAndMetadata) {
    ScratchDir dir("seq_write");
    cv::Mat m(8, 9, CV_32FC3);
    cv::randu(m, 0.0, 1.0);
    writeImageAtomic(dir / "m.exr", m, {{"ccap/what", "test"}}, {"head", "arm", "A"});
    std::vector<std::string> names;
    ImageMetadata meta;
    const cv::Mat back = readImageFloat(dir / "m.exr", &names, &meta);
    // EXR keeps channels sorted by name; each named channel must hold what was written under that name.
    std::vector<std::string> sorted = names;
    std::sort(sorted.begin(), sorted.end());
    EXPECT_EQ(sorted, (std::vector<std::string>{"A", "arm", "head"}));
    EXPECT_EQ(meta["ccap/what"], "test");
    const std::vector<std::string> written = {"head", "arm", "A"};
    for (int c = 0; c < 3; ++c) {
        const int at = static_cast<int>(std::find(names.begin(), names.end(), written[c]) - names.begin());
        cv::Mat a, b;
        cv::extractChannel(m, a, c);
        cv::extractChannel(back, b, at);
        EXPECT_EQ(cv::norm(a, b, cv::NORM_INF), 0.0) << written[c];
    }
    EXPECT_EQ(ccap_test::listDir(dir.path()), (std::vector<std::string>{"m.exr"}));
}

// Found by fuzz/fuzz_image_headers: OpenEXR allocates a header attribute at the size the file claims
// (here 2 GB in a file of a few hundred bytes) before reading it. The header is walked first.
TEST(Sequence, ExrHeaderClaimingMoreThanTheFileHoldsIsRefusedBeforeOpenExrReadsIt) {
    ScratchDir dir("seq_exr_header");
    writeImageAtomic(dir / "f.exr", cv::Mat(6, 8, CV_32FC1, cv::Scalar(2.0f)), {{"ccap:note", "abc"}}, {"D"});
    ASSERT_EQ(readImageFloat(dir / "f.exr").at<float>(3, 4), 2.0f);  // the walk accepts what OpenImageIO writes
    std::string bytes = ccap_test::readFile(dir / "f.exr");
    const std::string attr("ccap:note\0string\0", 17);
    const size_t at = bytes.find(attr);
    ASSERT_NE(at, std::string::npos);
    const unsigned char huge[4] = {0x00, 0xff, 0xff, 0x7f};  // 2147483392, little-endian
    bytes.replace(at + attr.size(), 4, reinterpret_cast<const char*>(huge), 4);
    ccap_test::writeFile(dir / "f.exr", bytes);
    const std::string err = inputErrorOf([&] { readImageFloat(dir / "f.exr"); });
    EXPECT_NE(err.find("f.exr: damaged EXR header (attribute 'ccap:note' claims 2147483392 bytes; the file holds "),
              std::string::npos)
        << err;
    // Cut inside the header.
    ccap_test::writeFile(dir / "f.exr", bytes.substr(0, at + 5));
    EXPECT_NE(inputErrorOf([&] { readImageFloat(dir / "f.exr"); }).find("damaged EXR header"), std::string::npos);
}

// A cut first plate was opened for its size before the IEND check, so libpng printed its own line.
TEST(Sequence, TruncatedFirstPlateIsRefusedBeforeTheDecoderSeesIt) {
    ScratchDir dir("seq_cut_first");
    writeImageAtomic(dir / "s.0001.png", cv::Mat(20, 30, CV_8UC3, cv::Scalar::all(9)));
    const std::string whole = ccap_test::readFile(dir / "s.0001.png");
    ccap_test::writeFile(dir / "s.0001.png", whole.substr(0, whole.size() / 2));
    PlateSequence seq(dir / "s.####.png", 1, 1);
    EXPECT_NE(inputErrorOf([&] { seq.size(); }).find("s.0001.png: frame 1: truncated or damaged PNG"), std::string::npos);
    EXPECT_NE(inputErrorOf([&] { seq.checkAll(); }).find("frame 1: truncated or damaged PNG"), std::string::npos);
}

// The PNG data check that runs before OpenImageIO decodes (so libpng never prints): every legal
// layout passes (colour types 0/2/3/4/6, bit depths 1-16, Adam7 passes, IDAT split in two, 1x1), and
// each kind of damage inside a complete file is one InputError naming it.
TEST(Sequence, PngDataIsCheckedBeforeDecodingAndEveryLegalLayoutPasses) {
    const ScratchDir dir("png_check");
    const std::string source = CCAP_SOURCE_DIR;
    for (int i = 0; i <= 8; ++i) {
        const std::string from = source + "/tests/data/png/v" + std::to_string(i) + ".png";
        const std::string plate = dir / ("valid." + std::to_string(1000 + i) + ".png");
        std::filesystem::copy_file(from, plate, std::filesystem::copy_options::overwrite_existing);
        const PlateSequence seq(dir / "valid.####.png", 1000 + i, 1000 + i);
        EXPECT_EQ(inputErrorOf([&] { seq.checkAll(); }), "") << from;
        auto in = OIIO::ImageInput::open(plate);
        ASSERT_TRUE(in) << from;
        EXPECT_FALSE(seq.readWorking(1000 + i).empty()) << from;
    }
    const struct {
        const char* file;
        const char* problem;
    } damaged[] = {{"png-idat-crc-mismatch.png", "damaged PNG (CRC mismatch in chunk 'IDAT'"},
                   {"png-idat-zlib-broken.png", "damaged PNG (its image data does not inflate"},
                   {"png-row-filter-7.png", "damaged PNG (row filter type 7"}};
    for (const auto& d : damaged) {
        std::filesystem::copy_file(source + "/tests/bad/files/" + d.file, dir / "bad.0001.png",
                                   std::filesystem::copy_options::overwrite_existing);
        const PlateSequence seq(dir / "bad.####.png", 1, 1);
        const std::string err = inputErrorOf([&] { seq.checkAll(); });
        EXPECT_NE(err.find(d.problem), std::string::npos) << d.file << ": " << err;
        EXPECT_NE(inputErrorOf([&] { seq.readWorking(1); }).find(d.problem), std::string::npos) << d.file;
    }
}

// A plate checked once is not inflated again while it is unchanged, but a file rewritten since (another size or
// time) is checked again: damage after checkAll is still refused before the decoder sees it.
TEST(Sequence, PlateRewrittenAfterItsCheckIsCheckedAgain) {
    const ScratchDir dir("png_recheck");
    const std::string source = CCAP_SOURCE_DIR;
    const std::string plate = dir / "p.0001.png";
    writeImageAtomic(plate, cv::Mat(20, 30, CV_8UC3, cv::Scalar(9, 80, 200)));
    const PlateSequence seq(dir / "p.####.png", 1, 1);
    EXPECT_EQ(inputErrorOf([&] { seq.checkAll(); }), "");
    const cv::Mat first = seq.readWorking(1);
    EXPECT_EQ(cv::norm(first, seq.readWorking(1), cv::NORM_INF), 0.0);  // the second read skips the check, same pixels
    std::filesystem::copy_file(source + "/tests/bad/files/png-idat-crc-mismatch.png", plate,
                               std::filesystem::copy_options::overwrite_existing);
    std::filesystem::last_write_time(plate, std::filesystem::last_write_time(plate) + std::chrono::seconds(5));
    EXPECT_NE(inputErrorOf([&] { seq.readWorking(1); }).find("damaged PNG (CRC mismatch"), std::string::npos);
    EXPECT_NE(inputErrorOf([&] { seq.readFloat(1); }).find("damaged PNG (CRC mismatch"), std::string::npos);
}
