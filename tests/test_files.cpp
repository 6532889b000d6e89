#include <gtest/gtest.h>

#include <filesystem>

#include <unistd.h>

#include "support.hpp"

using namespace cv::ccap;
using ccap_test::ScratchDir;
using ccap_test::inputErrorOf;

namespace {

Shot tinyShot(const ScratchDir& dir) {
    const std::string rig = ccap_test::writeTinyShot(dir.path(), 1, 5, {1, 3, 5});
    const RigLabels labels = readRigFile(rig);
    return makeShot(labels, resolveRelativeTo(rig, labels.plates), {160, 120});
}
}  // namespace

TEST(Files, RigRoundTrip) {
    ScratchDir dir("files_rig");
    const std::string rig = ccap_test::writeTinyShot(dir.path(), 1001, 1004, {1001, 1004});
    const RigLabels a = readRigFile(rig);
    writeJsonAtomic(dir / "again.json", rigToJson(a));
    const RigLabels b = readRigFile(dir / "again.json");
    EXPECT_EQ(rigToJson(a), rigToJson(b));
    EXPECT_EQ(a.rig.numPoints(), 5);
    EXPECT_EQ(a.keys, (std::vector<int>{1001, 1004}));
}

TEST(Files, ReadsThePipelineContractExample) {
    // The RIG.json of shared/PIPELINE.md, made topologically valid (its part refers to points 4 and 5).
    ScratchDir dir("files_contract");
    ccap_test::writeFile(dir / "rig.json", R"({
      "ccap": "rig", "version": 1, "plates": "plates/shot.####.png", "frames": [1001, 1016],
      "keys": [1001, 1008, 1016],
      "points": [{"name": "shoulder_top"}, {"name": "elbow_top"}, {}, {}, {"name": "x"}, {}],
      "parts": [{"name": "upper_arm", "points": [0, 1, 5, 4]}, {"name": "rest", "points": [1, 2, 3, 5]}],
      "positions": {"1001": [[412.5, 300.0], [455.0, 310.25], [500, 310], [500, 360], [412, 350], [455, 360]]}})");
    const RigLabels l = readRigFile(dir / "rig.json");
    EXPECT_EQ(l.rig.pointNames()[1], "elbow_top");
    EXPECT_EQ(l.keys.size(), 3u);
    EXPECT_EQ(l.positions.at(1001)[1], cv::Point2d(455.0, 310.25));
    const Shot s = makeShot(l, "/x/plates/shot.####.png", {640, 480});
    EXPECT_EQ(s.keyPositions.at(1016), s.keyPositions.at(1001));
}

TEST(Files, ShotRoundTripIsByteIdentical) {
    ScratchDir dir("files_shot");
    const Shot shot = tinyShot(dir);
    writeShotFile(dir / "shot.json", shot);
    const Shot back = readShotFile(dir / "shot.json");
    EXPECT_EQ(back.plates, shot.plates);
    EXPECT_EQ(back.keys, shot.keys);
    EXPECT_EQ(back.imageSize, shot.imageSize);
    EXPECT_EQ(back.keyPositions, shot.keyPositions);
    writeShotFile(dir / "shot2.json", back);
    EXPECT_EQ(ccap_test::readFile(dir / "shot.json"), ccap_test::readFile(dir / "shot2.json"));
    // Paths inside are relative to the file.
    const Json doc = Json::parse(ccap_test::readFile(dir / "shot.json"));
    EXPECT_EQ(doc["plates"], "plates/shot.####.png");
    EXPECT_EQ(doc["rig"], "rig.json");
}

TEST(Files, LayersRoundTripThroughRigAndShot) {
    ScratchDir dir("files_layers");
    const std::string rig = ccap_test::writeTinyShot(dir.path(), 1, 5, {1, 3, 5});
    Json doc = Json::parse(ccap_test::readFile(rig));
    const size_t parts = doc["parts"].size();
    std::vector<int> backToFront(parts), frontToBack(parts);
    for (size_t i = 0; i < parts; ++i) backToFront[i] = int(i), frontToBack[i] = int(parts - 1 - i);
    doc["layers"] = {{"1", backToFront}, {"5", frontToBack}};
    ccap_test::writeFile(dir / "layered.json", doc.dump());
    const RigLabels labels = readRigFile(dir / "layered.json");
    EXPECT_EQ(labels.layers.size(), 2u);
    EXPECT_EQ(rigToJson(labels)["layers"], doc["layers"]);
    const Shot shot = makeShot(labels, resolveRelativeTo(rig, labels.plates), {160, 120});
    EXPECT_EQ(shot.keyLayers.at(3), backToFront);
    writeShotFile(dir / "shot.json", shot);
    const Shot back = readShotFile(dir / "shot.json");
    EXPECT_EQ(back.keyLayers, shot.keyLayers);
    // Not an integer: refused by the schema, naming the field.
    doc["layers"]["1"][0] = 0.5;
    ccap_test::writeFile(dir / "bad.json", doc.dump());
    EXPECT_NE(inputErrorOf([&] { readRigFile(dir / "bad.json"); }).find("/layers/1/0"), std::string::npos);
}

TEST(Files, RefusesWrongKindNewerVersionAndSchemaViolations) {
    ScratchDir dir("files_bad");
    const Shot shot = tinyShot(dir);
    writeShotFile(dir / "shot.json", shot);
    Json doc = Json::parse(ccap_test::readFile(dir / "shot.json"));

    Json newer = doc;
    newer["version"] = 2;
    ccap_test::writeFile(dir / "newer.json", newer.dump());
    EXPECT_NE(inputErrorOf([&] { readShotFile(dir / "newer.json"); }).find("/version: is 2; this ccap reads shot files up to version 1"),
              std::string::npos);

    EXPECT_NE(inputErrorOf([&] { readRigFile(dir / "shot.json"); }).find("expected a rig file"), std::string::npos);

    Json badType = doc;
    badType["parts"][1]["points"][0] = "one";
    ccap_test::writeFile(dir / "badtype.json", badType.dump());
    EXPECT_NE(inputErrorOf([&] { readShotFile(dir / "badtype.json"); }).find("/parts/1/points/0"), std::string::npos);

    Json edited = doc;
    edited["segments"][0] = {0, 2};
    ccap_test::writeFile(dir / "edited.json", edited.dump());
    EXPECT_NE(inputErrorOf([&] { readShotFile(dir / "edited.json"); }).find("/segments"), std::string::npos);

    ccap_test::writeFile(dir / "broken.json", "{\"ccap\": \"shot\", ");
    EXPECT_NE(inputErrorOf([&] { readShotFile(dir / "broken.json"); }).find("not valid JSON"), std::string::npos);
    EXPECT_NE(inputErrorOf([&] { readShotFile(dir / "missing.json"); }).find("no such file"), std::string::npos);
}

TEST(Files, PinsRoundTripAndValidation) {
    ScratchDir dir("files_pins");
    const Shot shot = tinyShot(dir);
    writePinsFile(dir / "pins.json", {{2, 4, {101.5, 57.25}}, {4, 0, {33, 31}}});
    const auto pins = readPinsFile(dir / "pins.json", shot);
    ASSERT_EQ(pins.size(), 2u);
    EXPECT_EQ(pins[0].xy, cv::Point2d(101.5, 57.25));
    EXPECT_EQ(pins[1].point, 0);

    auto bad = [&](int frame, int point) {
        writePinsFile(dir / "bad.json", {{frame, point, {1, 1}}});
        return inputErrorOf([&] { readPinsFile(dir / "bad.json", shot); });
    };
    EXPECT_NE(bad(3, 0).find("is a key frame"), std::string::npos);
    EXPECT_NE(bad(9, 0).find("outside the shot"), std::string::npos);
    EXPECT_NE(bad(2, 5).find("/pins/0/point"), std::string::npos);
    writePinsFile(dir / "twice.json", {{2, 1, {1, 1}}, {2, 1, {2, 2}}});
    EXPECT_NE(inputErrorOf([&] { readPinsFile(dir / "twice.json", shot); }).find("twice"), std::string::npos);
}

TEST(Files, AtomicWriteLeavesNoTemporaryAndReplacesWhole) {
    ScratchDir dir("files_atomic");
    writeFileAtomic(dir / "a.txt", "first");
    writeFileAtomic(dir / "a.txt", "second");
    EXPECT_EQ(ccap_test::readFile(dir / "a.txt"), "second");
    EXPECT_EQ(ccap_test::listDir(dir.path()), (std::vector<std::string>{"a.txt"}));
    EXPECT_THROW(writeFileAtomic(dir / "no/such/dir/a.txt", "x"), std::runtime_error);
}

TEST(Files, OutputBatchRenamesOnCommitOnlyAndCleansUpOtherwise) {
    ScratchDir dir("files_batch");
    writeFileAtomic(dir / "main.json", "old main");
    {
        OutputBatch batch;
        writeFileAtomic(dir / "side.txt", "side");
        writeJsonAtomic(dir / "main.json", Json{{"new", true}});
        // Nothing is in place before the commit: the old main file is untouched, the side file absent.
        EXPECT_EQ(ccap_test::readFile(dir / "main.json"), "old main");
        EXPECT_FALSE(ccap_test::fileExists(dir / "side.txt"));
    }  // destroyed uncommitted (a failure): temps removed, nothing changed
    EXPECT_EQ(ccap_test::listDir(dir.path()), (std::vector<std::string>{"main.json"}));
    EXPECT_EQ(ccap_test::readFile(dir / "main.json"), "old main");
    {
        OutputBatch batch;
        writeFileAtomic(dir / "side.txt", "first");
        writeFileAtomic(dir / "side.txt", "second");  // a second write of the same file replaces the staged one
        writeFileAtomic(dir / "main.json", "new main");
        batch.commit(dir / "main.json");
    }
    EXPECT_EQ(ccap_test::listDir(dir.path()), (std::vector<std::string>{"main.json", "side.txt"}));
    EXPECT_EQ(ccap_test::readFile(dir / "side.txt"), "second");
    EXPECT_EQ(ccap_test::readFile(dir / "main.json"), "new main");
    // Without a batch, writes go straight into place again.
    writeFileAtomic(dir / "side.txt", "third");
    EXPECT_EQ(ccap_test::readFile(dir / "side.txt"), "third");
}

TEST(Files, StaleTempFilesOfDeadProcessesAreRemovedLiveOnesKept) {
    ScratchDir dir("files_stale");
    // pid_max is at most 2^22 on Linux: 99999999 is never a live process.
    const std::string stale = ".distance.1001.ccaptmp99999999_3.exr";
    const std::string live = ".shot.json.ccaptmp" + std::to_string(::getppid()) + "_0";
    ccap_test::writeFile(dir / stale, "partial");
    ccap_test::writeFile(dir / live, "being written");
    ccap_test::writeFile(dir / "user.ccaptmp1_0", "not ours: no leading dot");
    // Another host's (a farm task writing into the same shared folder): its pid means nothing here.
    const std::string otherHost = ".matte.1001.ccaptmp99999999@0000000g_0.exr";
    ccap_test::writeFile(dir / otherHost, "being written elsewhere");
    writeFileAtomic(dir / "a.txt", "x");
    EXPECT_EQ(ccap_test::listDir(dir.path()), (std::vector<std::string>{otherHost, live, "a.txt", "user.ccaptmp1_0"}));
}

TEST(Files, JsonReaderRefusesDuplicatesOverflowDepthAndNamesThePointer) {
    EXPECT_EQ(inputErrorOf([] { parseJsonText(R"({"a": {"b": 1, "b": 2}})", "f.json"); }),
              "f.json: /a/b: duplicate key \"b\"");
    EXPECT_NE(inputErrorOf([] { parseJsonText(R"({"p": {"1004": [[1, 2], [3, 1e999]]}})", "f.json"); })
                  .find("f.json: /p/1004/1/1: number out of range"),
              std::string::npos);
    EXPECT_NE(inputErrorOf([] { parseJsonText(R"({"x": [0, -2e15]})", "f.json"); }).find("f.json: /x/1: number out of range"),
              std::string::npos);
    EXPECT_NE(inputErrorOf([] { parseJsonText(R"({"a~/b": [1e999]})", "f.json"); }).find("f.json: /a~0~1b/0: "),
              std::string::npos);
    EXPECT_NE(inputErrorOf([] { parseJsonText(std::string(65, '[') + std::string(65, ']'), "f.json"); })
                  .find("nested deeper than 64 levels"),
              std::string::npos);
    EXPECT_NE(inputErrorOf([] { parseJsonText("{\"a\": 1", "f.json"); }).find("f.json: byte 8: not valid JSON"),
              std::string::npos);
    // Equal keys in different objects, and numbers at the bound, are fine.
    const Json ok = parseJsonText(R"({"a": {"k": 1e15}, "b": {"k": -1000000000000000}})", "f.json");
    EXPECT_EQ(ok.at("a").at("k").get<double>(), 1e15);
    EXPECT_NO_THROW(parseJsonText(std::string(64, '[') + std::string(64, ']'), "f.json"));
}

TEST(Files, RelativePaths) {
    EXPECT_EQ(resolveRelativeTo("/a/b/shot.json", "plates/p.####.png"), "/a/b/plates/p.####.png");
    EXPECT_EQ(resolveRelativeTo("/a/b/shot.json", "/abs/x.png"), "/abs/x.png");
    EXPECT_EQ(relativeTo("/a/b/shot.json", "/a/c/p.png"), "../c/p.png");
    EXPECT_EQ(relativeTo("/a/b/shot.json", "/a/b/f/d.exr"), "f/d.exr");
}

TEST(Files, EveryEmbeddedSchemaIsValidJson) {
    const auto kinds = schemaKinds();
    for (const char* k : {"rig", "shot", "pins"})
        EXPECT_NE(std::find(kinds.begin(), kinds.end(), k), kinds.end()) << k;
    for (const auto& k : kinds) {
        Json parsed;
        EXPECT_NO_THROW(parsed = Json::parse(schemaText(k))) << k;
        EXPECT_TRUE(parsed.is_object()) << k;
    }
}

TEST(Files, ParseFiniteNumberTakesOnlyAWholeFiniteNumber) {
    double v = -7;
    EXPECT_TRUE(parseFiniteNumber("0.25", v));
    EXPECT_EQ(v, 0.25);
    EXPECT_TRUE(parseFiniteNumber("-3e2", v));
    EXPECT_EQ(v, -300.0);
    for (const char* bad : {"", "abc", "1.5x", "nan", "inf", "1e999", " "}) {
        v = 42;
        EXPECT_FALSE(parseFiniteNumber(bad, v)) << bad;
        EXPECT_EQ(v, 42.0) << bad;  // left alone on failure
    }
}
