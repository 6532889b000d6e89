// The editing model behind ccap-edit: what each edit, click, drag and key does to the shot, undo and
// redo, the re-solve, and that a save writes what the tools would.
#include <filesystem>

#include <gtest/gtest.h>

#include <opencv2/ccap.hpp>
#include <opencv2/ccap/edit.hpp>

#include "support.hpp"

using namespace cv::ccap;
using namespace ccap_test;
namespace fs = std::filesystem;

namespace {

// The tiny two-part shot taken through label, pretrack and solve by the tools, once per test binary;
// each test gets its own copy (paths in the files are relative, so a copy is a shot of its own).
const std::string& solvedTinyShotOriginal() {
    static ScratchDir dir("edit_tiny_original");
    static const bool made = [] {
        const std::string rig = writeTinyShot(dir.path(), 1, 7, {1, 7});
        ToolRun r = runTool("ccap-label", {rig, "-o", dir / "SHOT.json", "-q"});
        EXPECT_EQ(r.status, 0) << r.err;
        // The paper's centre search: the tests need centres, not the best ones, and it is 10x faster here.
        r = runTool("ccap-pretrack", {dir / "SHOT.json", "-o", dir / "CENTERS.json", "--fields", dir / "fields", "-q", "--mode", "paper"});
        EXPECT_EQ(r.status, 0) << r.err;
        r = runTool("ccap-solve", {dir / "SHOT.json", "--centers", dir / "CENTERS.json", "--fields", dir / "fields", "-o",
                                   dir / "SOLVED.json", "-q", "--no-timing"});
        EXPECT_EQ(r.status, 0) << r.err;
        return true;
    }();
    (void)made;
    return dir.path();
}

struct SolvedTinyShot {
    std::string rig, shot, centres, fields, solved;
    explicit SolvedTinyShot(const ScratchDir& dir) {
        fs::copy(solvedTinyShotOriginal(), dir.path(), fs::copy_options::recursive | fs::copy_options::overwrite_existing);
        rig = dir / "rig.json";
        shot = dir / "SHOT.json";
        centres = dir / "CENTERS.json";
        fields = dir / "fields";
        solved = dir / "SOLVED.json";
    }
};

EditController::Services noServices() { return {}; }

}  // namespace

TEST(EditDocument, LabelsANewShotFromPlatesAndSavesWhatCcapLabelAccepts) {
    ScratchDir dir("edit_new");
    writeTinyShot(dir.path(), 1, 5, {1, 5});
    EditDocument doc = EditDocument::fromPlates(dir / "plates/shot.####.png", 1, 5, dir / "NEW.json");
    EXPECT_EQ(doc.imageSize(), cv::Size(160, 120));
    EXPECT_TRUE(doc.dirty());  // nothing on disk yet
    const Positions body = twoPartPositions();
    for (int i = 0; i < 4; ++i) EXPECT_EQ(doc.addPoint(1, body[static_cast<size_t>(i)]), i);
    // A draft: points in no part yet. Saved all the same, with ccap-label's verdict.
    EXPECT_NE(doc.labelCheck().find("NEW.json: /parts: missing"), std::string::npos) << doc.labelCheck();
    SaveReport draft = doc.save();
    ASSERT_EQ(draft.written, std::vector<std::string>{dir / "NEW.json"});
    EXPECT_FALSE(draft.labelCheck.empty());
    EditDocument reopened = EditDocument::open(dir / "NEW.json");
    EXPECT_EQ(reopened.numPoints(), 4);
    EXPECT_EQ(reopened.keyPositions(5), reopened.keyPositions(1));  // key 5 takes key 1's, as ccap-label does

    EXPECT_EQ(doc.addPart({0, 1, 2, 3}), 0);
    doc.renamePart(0, "body");
    doc.copyKeyToNext(1);
    for (int i = 0; i < 4; ++i) doc.movePoint(5, i, body[static_cast<size_t>(i)] + cv::Point2d(20, 5));
    EXPECT_EQ(doc.labelCheck(), "");
    const SaveReport ok = doc.save();
    EXPECT_EQ(ok.labelCheck, "");
    EXPECT_FALSE(doc.dirty());
    const RigLabels labels = readRigFile(dir / "NEW.json");
    ASSERT_EQ(labels.rig.numParts(), 1);
    EXPECT_EQ(labels.rig.parts()[0].name, "body");
    EXPECT_EQ(labels.rig.parts()[0].points, (std::vector<int>{0, 1, 2, 3}));
    EXPECT_EQ(labels.positions.at(5)[2], body[2] + cv::Point2d(20, 5));
    const ToolRun label = runTool("ccap-label", {dir / "NEW.json", "-o", dir / "SHOT.json", "-q"});
    EXPECT_EQ(label.status, 0) << label.err;
}

TEST(EditDocument, RefusesEditsThatBreakTheFilesRulesAndLeavesTheStateAlone) {
    ScratchDir dir("edit_refuse");
    const std::string rig = writeTinyShot(dir.path(), 1, 5, {1, 5});
    EditDocument doc = EditDocument::open(rig);
    EXPECT_NE(inputErrorOf([&] { doc.addPart({0, 1}); }).find("at least 3 points"), std::string::npos);
    EXPECT_NE(inputErrorOf([&] { doc.addPart({0, 1, 1}); }).find("twice"), std::string::npos);
    EXPECT_NE(inputErrorOf([&] { doc.addPoint(3, {1, 1}); }).find("key frames"), std::string::npos);
    EXPECT_NE(inputErrorOf([&] { doc.removePin(3, 0); }).find("no pin"), std::string::npos);
    EXPECT_NE(inputErrorOf([&] { doc.renamePart(0, "arm"); }).find("taken"), std::string::npos);
    EXPECT_NE(inputErrorOf([&] { doc.movePoint(3, 9, {1, 1}); }).find("no such point"), std::string::npos);
    EXPECT_FALSE(doc.canUndo());
    EXPECT_FALSE(doc.dirty());
}

TEST(EditDocument, UndoAndRedoWalkEveryEditAndADragIsOneStep) {
    ScratchDir dir("edit_undo");
    const std::string rig = writeTinyShot(dir.path(), 1, 7, {1, 7});
    EditDocument doc = EditDocument::open(rig);
    const EditState start = doc.state();
    // A drag: five moves, one step.
    for (int i = 0; i < 5; ++i) doc.movePoint(1, 4, {100.0 + i, 55}, i > 0);
    doc.movePoint(4, 0, {40, 40});  // a pin
    doc.makeKey(3);
    const int p = doc.addPoint(1, {120, 20});
    doc.addPart({1, 4, p}, "fin");
    doc.raisePart(1, 2, 1);
    doc.deletePoint(3);
    const EditState end = doc.state();
    int steps = 0;
    while (doc.undo()) ++steps;
    EXPECT_EQ(steps, 7);
    EXPECT_EQ(doc.state().keys, start.keys);
    EXPECT_EQ(doc.state().keyPositions, start.keyPositions);
    EXPECT_TRUE(doc.state().pins.empty());
    EXPECT_FALSE(doc.dirty());
    while (doc.redo()) --steps;
    EXPECT_EQ(steps, 0);
    EXPECT_EQ(doc.state().keys, end.keys);
    EXPECT_EQ(doc.state().keyPositions, end.keyPositions);
    EXPECT_EQ(doc.state().pointNames.size(), end.pointNames.size());
    // Deleting point 3 renumbered the points after it in every part; each kept 3 points.
    ASSERT_EQ(doc.state().parts.size(), 3u);
    EXPECT_EQ(doc.state().parts[0].points, (std::vector<int>{0, 1, 2}));
    EXPECT_EQ(doc.state().parts[1].points, (std::vector<int>{1, 3, 2}));  // arm: tip 4 -> 3
    EXPECT_EQ(doc.state().parts[2].points, (std::vector<int>{1, 3, 4}));  // fin: tip 4 -> 3, new 5 -> 4
    EXPECT_EQ(doc.layersAt(1), (std::vector<int>{0, 0, 1}));
    EXPECT_EQ(doc.layersAt(3), (std::vector<int>{0, 0, 1}));  // a key without layers takes the key before's
    ASSERT_EQ(doc.state().pins.size(), 1u);
    EXPECT_EQ(doc.state().pins[0].frame, 4);
    // A new edit after undo drops the redo steps.
    doc.undo();
    doc.movePoint(1, 0, {31, 31});
    EXPECT_FALSE(doc.canRedo());
}

TEST(EditDocument, PinsCentresAndASaveThatWritesWhatTheToolsWrite) {
    ScratchDir dir("edit_save");
    const SolvedTinyShot s(dir);
    EditDocument doc = EditDocument::open(s.solved);
    EXPECT_EQ(doc.files().centres, s.centres);
    EXPECT_EQ(doc.files().fields, fs::absolute(s.fields).lexically_normal().string());
    ASSERT_TRUE(doc.state().hasCentres);
    ASSERT_EQ(doc.state().solution.size(), 5u);
    // Intermediate frames: a drag pins, a centre drag edits the centre.
    const cv::Point2d pin(75, 70);
    doc.movePoint(4, 2, pin - cv::Point2d(3, 3));
    doc.movePoint(4, 2, pin, true);
    ASSERT_EQ(doc.state().pins.size(), 1u);
    EXPECT_EQ(doc.positionsAt(4)[2], pin);
    const cv::Point2d centre = doc.centreAt(3, 1)->xy + cv::Point2d(2, -1);
    doc.moveCentre(3, 1, centre);
    EXPECT_TRUE(isEdited(*doc.centreAt(3, 1)));
    EXPECT_NE(inputErrorOf([&] { doc.moveCentre(1, 0, {1, 1}); }).find("no centre"), std::string::npos);

    // What the tools write for the same pins and centres, from the SOLVED.json as it was.
    const std::string expected = dir / "expected.json";
    fs::copy_file(s.solved, dir / "before.json");
    const std::string oldSolved = readFile(s.solved);

    const EditController::Services services = editServices(doc);
    ASSERT_TRUE(static_cast<bool>(services.resolve));
    const SaveReport r = doc.save([&](const Shot& shot) { return services.solveForSave(doc, shot); });
    EXPECT_EQ(r.labelCheck, "");
    EXPECT_EQ(r.written, (std::vector<std::string>{s.centres, dir / "PINS.json", s.solved}));
    const std::vector<Pin> pins = readPinsFile(dir / "PINS.json", readShotFile(s.shot));
    ASSERT_EQ(pins.size(), 1u);
    EXPECT_EQ(pins[0].frame, 4);
    EXPECT_EQ(pins[0].point, 2);
    EXPECT_EQ(pins[0].xy, pin);
    const Centres c = readCentresFile(s.centres);
    EXPECT_EQ(c.frames.at(3)[1].xy, centre);
    EXPECT_TRUE(c.frames.at(3)[1].edited);
    const ToolRun tool = runTool("ccap-solve", {s.shot, "--centers", s.centres, "--fields", s.fields, "--pins", dir / "PINS.json",
                                                "--init", dir / "before.json", "-o", expected, "-q", "--no-timing"});
    ASSERT_EQ(tool.status, 0) << tool.err;
    // The file records its own --init path; everything else is the same bytes.
    Json a = parseJsonText(readFile(s.solved), s.solved), b = parseJsonText(readFile(expected), expected);
    a.erase("init");
    b.erase("init");
    EXPECT_EQ(a.dump(), b.dump());
    EXPECT_NE(readFile(s.solved), oldSolved);
    EXPECT_EQ(doc.positionsAt(4)[2], pin);
    EXPECT_FALSE(doc.dirty());
}

TEST(EditDocument, AReSolveHonoursThePinsAndStartsFromTheLastSolution) {
    ScratchDir dir("edit_resolve");
    const SolvedTinyShot s(dir);
    EditDocument doc = EditDocument::open(s.solved);
    const EditController::Services services = editServices(doc);
    const Positions before = doc.positionsAt(4), before3 = doc.positionsAt(3);
    const cv::Point2d pin = before[4] + cv::Point2d(6, -4);
    doc.movePoint(4, 4, pin);
    const std::map<int, Positions> frames = services.resolve(doc, 4);
    ASSERT_EQ(frames.size(), 5u);
    EXPECT_EQ(frames.begin()->first, 2);
    EXPECT_EQ(frames.at(4)[4], pin);  // a pin is a hard constraint
    // Its neighbours on the arm follow it (the solve moved more than the pinned point).
    EXPECT_GT(cv::norm(frames.at(3)[4] - before[4]) + cv::norm(frames.at(5)[4] - doc.positionsAt(5)[4]), 0.5);
    doc.setSolution(frames, "re-solve");
    EXPECT_EQ(doc.lastEdit(), "re-solve");
    // A second re-solve starts where the first ended: it barely moves.
    const std::map<int, Positions> again = services.resolve(doc, 4);
    for (const auto& [f, xy] : again)
        for (size_t i = 0; i < xy.size(); ++i) EXPECT_LT(cv::norm(xy[i] - frames.at(f)[i]), 0.05) << f << " " << i;
    doc.undo();
    EXPECT_EQ(doc.positionsAt(3), before3);
}

TEST(EditController, ClicksDragsAndKeysEditTheShot) {
    ScratchDir dir("edit_controller");
    const SolvedTinyShot s(dir);
    EditDocument doc = EditDocument::open(s.solved);
    EditController c(doc, noServices(), {320, 240 + EditView::kStatusHeight + EditView::kTimelineHeight});
    EditView& v = c.view();
    EXPECT_DOUBLE_EQ(v.zoom(), 2.0);  // 160x120 fitted into 320x240
    const cv::Point2d image(33.25, 41.5);
    EXPECT_NEAR(cv::norm(v.toImage(v.toScreen(image)) - image), 0, 1e-12);
    auto at = [&](cv::Point2d img) {
        const cv::Point2d p = v.toScreen(img);
        return cv::Point(cvRound(p.x), cvRound(p.y));
    };
    // Timeline: a click on the fourth of seven cells goes to frame 4.
    const cv::Rect t = v.timelineArea();
    c.mouse(EditController::LeftDown, {t.x + t.width * 7 / 14, t.y + t.height / 2});
    c.mouse(EditController::LeftUp, {t.x + t.width * 7 / 14, t.y + t.height / 2});
    EXPECT_EQ(c.frame(), 4);
    // Drag point 4 (the arm's tip) on frame 4: a pin where the mouse let go.
    const Positions xy = doc.positionsAt(4);
    const cv::Point grab = at(xy[4]);
    c.mouse(EditController::LeftDown, grab);
    c.mouse(EditController::Move, grab + cv::Point(4, 2));
    c.mouse(EditController::Move, grab + cv::Point(8, 4));
    c.mouse(EditController::LeftUp, grab + cv::Point(8, 4));
    ASSERT_EQ(doc.state().pins.size(), 1u);
    EXPECT_NEAR(cv::norm(doc.state().pins[0].xy - v.toImage(cv::Point2d(grab + cv::Point(8, 4)))), 0, 1e-9);
    EXPECT_EQ(doc.lastEdit(), "pin point 4 on 4");
    c.key('u');
    EXPECT_TRUE(doc.state().pins.empty());
    c.key('y');
    EXPECT_EQ(doc.state().pins.size(), 1u);
    // Right click on the pin removes it.
    c.mouse(EditController::RightDown, at(doc.state().pins[0].xy));
    EXPECT_TRUE(doc.state().pins.empty());
    // Keys: next frame, previous key, overlays, quit asks while edits are unsaved.
    c.key('.');
    EXPECT_EQ(c.frame(), 5);
    c.key('[');
    EXPECT_EQ(c.frame(), 1);
    EXPECT_TRUE(c.layerShown(EditLayer::Polygons));
    c.key('1');
    EXPECT_FALSE(c.layerShown(EditLayer::Polygons));
    // On the key: make a part by clicking two new points and a shared one, then name it.
    c.key('p');
    c.mouse(EditController::LeftDown, at({120, 20}));
    c.mouse(EditController::LeftDown, at({140, 40}));
    c.mouse(EditController::LeftDown, at(doc.positionsAt(1)[4]));
    c.key(13);
    ASSERT_EQ(doc.state().parts.size(), 3u);
    EXPECT_EQ(doc.state().parts[2].points, (std::vector<int>{5, 6, 4}));
    c.key('n');
    for (char ch : std::string("fin")) c.key(ch);
    c.key(13);
    EXPECT_EQ(doc.state().parts[2].name, "fin");
    EXPECT_EQ(doc.state().centres.partNames.back(), "fin");
    EXPECT_EQ(doc.state().centres.frames.at(4).size(), 3u);
    c.key('f');
    EXPECT_EQ(doc.layersAt(1), (std::vector<int>{0, 0, 1}));
    EXPECT_EQ(doc.labelCheck(), "");
    c.key('q');
    EXPECT_FALSE(c.quitRequested());
    c.key('x');  // any other key: stay
    EXPECT_FALSE(c.quitRequested());
    c.key('q');
    c.key('q');
    EXPECT_TRUE(c.quitRequested());
    // Every overlay draws on a frame with centres.
    c.setFrame(4);
    for (char k : std::string("1234567h")) c.key(k);
    const cv::Mat shown = c.render();
    EXPECT_EQ(shown.size(), v.canvasSize());
    EXPECT_EQ(shown.type(), CV_8UC3);
}

TEST(EditView, ZoomKeepsThePointUnderTheCursorAndPansByScreenPixels) {
    EditView v({3840, 2160}, {1600, 900 + EditView::kStatusHeight + EditView::kTimelineHeight});
    EXPECT_NEAR(v.zoom(), 1600.0 / 3840, 1e-12);
    const cv::Point2d cursor(700.5, 400);
    const cv::Point2d under = v.toImage(cursor);
    v.zoomAt(cursor, 3.0);
    EXPECT_NEAR(cv::norm(v.toImage(cursor) - under), 0, 1e-9);
    v.pan({10, -4});
    EXPECT_NEAR(cv::norm(v.toScreen(under) - (cursor + cv::Point2d(10, -4))), 0, 1e-9);
    // The view of a 4K plate is the window's size, and a plate pixel lands where toScreen says.
    cv::Mat plate(2160, 3840, CV_8UC3, cv::Scalar(0, 0, 0));
    plate(cv::Rect(2000, 1000, 4, 4)).setTo(cv::Scalar(255, 255, 255));
    v.fit();
    v.zoomAt(v.toScreen({2001.5, 1001.5}), 8.0 / v.zoom());  // 8x: nearest-pixel blocks
    const cv::Mat shown = v.viewOf(plate);
    EXPECT_EQ(shown.size(), v.plateArea().size());
    const cv::Point2d s = v.toScreen({2001.5, 1001.5}) - cv::Point2d(v.plateArea().tl());
    EXPECT_EQ(shown.at<cv::Vec3b>(cvRound(s.y), cvRound(s.x))[0], 255);
    const cv::Point2d off = v.toScreen({2010, 1001.5}) - cv::Point2d(v.plateArea().tl());
    EXPECT_EQ(shown.at<cv::Vec3b>(cvRound(off.y), cvRound(off.x))[0], 0);
}

TEST(EditDocument, TheFastReSolveHoldsThePinAndLandsNearTheExactOne) {
    ScratchDir dir("edit_fast");
    const SolvedTinyShot s(dir);
    EditDocument doc = EditDocument::open(s.solved);
    const EditController::Services exact = editServices(doc), fast = editServices(doc, true);
    const cv::Point2d pin = doc.positionsAt(4)[4] + cv::Point2d(5, -3);
    doc.movePoint(4, 4, pin);
    const std::map<int, Positions> a = exact.resolve(doc, 4), b = fast.resolve(doc, 4);
    ASSERT_EQ(a.size(), b.size());
    EXPECT_EQ(b.at(4)[4], pin);
    double worst = 0;
    for (const auto& [f, xy] : a)
        for (size_t i = 0; i < xy.size(); ++i) worst = std::max(worst, cv::norm(xy[i] - b.at(f)[i]));
    EXPECT_LT(worst, 2.0);
    // A second pin: the fast path starts from its own last result and still holds both.
    doc.setSolution(b, "re-solve");
    const cv::Point2d pin2 = doc.positionsAt(5)[0] + cv::Point2d(-2, 2);
    doc.movePoint(5, 0, pin2);
    const std::map<int, Positions> c = fast.resolve(doc, 5);
    EXPECT_EQ(c.at(4)[4], pin);
    EXPECT_EQ(c.at(5)[0], pin2);
}

TEST(EditDocument, ASaveKeepsThePlatesColourSpaceInShotJson) {
    ScratchDir dir("edit_colour");
    const std::string rig = writeTinyShot(dir.path(), 1, 5, {1, 5});
    const ToolRun r = runTool("ccap-label", {rig, "-o", dir / "SHOT.json", "--plate-colorspace", "sRGB", "-q"});
    ASSERT_EQ(r.status, 0) << r.err;
    EditDocument doc = EditDocument::open(dir / "SHOT.json");
    EXPECT_EQ(doc.plateColorSpace(), "sRGB");
    doc.movePoint(5, 4, {112, 70});
    const SaveReport saved = doc.save();
    EXPECT_EQ(saved.written, (std::vector<std::string>{rig, dir / "SHOT.json"}));
    const Shot shot = readShotFile(dir / "SHOT.json");
    EXPECT_EQ(shot.colorSpace, "sRGB");
    EXPECT_EQ(shot.keyPositions.at(5)[4], cv::Point2d(112, 70));
}

TEST(EditDocument, ARenameRewritesCentresSoThatTheyStillFitTheShot) {
    ScratchDir dir("edit_rename");
    const SolvedTinyShot s(dir);
    EditDocument doc = EditDocument::open(s.solved);
    doc.renamePart(1, "limb");
    const EditController::Services services = editServices(doc);
    const SaveReport r = doc.save([&](const Shot& shot) { return services.solveForSave(doc, shot); });
    EXPECT_EQ(r.labelCheck, "");
    EXPECT_EQ(r.written, (std::vector<std::string>{s.rig, s.shot, s.centres, s.solved}));
    const Shot shot = readShotFile(s.shot);
    EXPECT_EQ(shot.rig.parts()[1].name, "limb");
    EXPECT_EQ(readCentresFile(s.centres, shot).partNames[1], "limb");  // checked against the shot on read
    EXPECT_NO_THROW(readSolvedFile(s.solved, shot));
}
