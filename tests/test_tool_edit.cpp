// ccap-edit in a real window: an X server (Xvfb) started by the test, mouse and keys sent with xdotool,
// and the files the session saves checked against what those events must produce.
#include <chrono>
#include <filesystem>
#include <thread>

#include <gtest/gtest.h>
#include <csignal>
#include <memory>
#include <sys/wait.h>
#include <unistd.h>

#include <opencv2/ccap.hpp>

#include "support.hpp"

using namespace cv::ccap;
using namespace ccap_test;
namespace fs = std::filesystem;

namespace {

std::string quote(const std::string& s) { return shellQuote(s); }

int shell(const std::string& cmd) {
    const int raw = std::system(cmd.c_str());
    return WIFEXITED(raw) ? WEXITSTATUS(raw) : -1;
}

bool onPath(const std::string& program) { return shell("command -v " + program + " >/dev/null 2>&1") == 0; }

//! A shell command line run in the background as our own child, so that its exit is ours to wait for.
class Background {
public:
    explicit Background(const std::string& commandLine) {
        pid_ = ::fork();
        if (pid_ == 0) {
            ::execl("/bin/sh", "sh", "-c", ("exec " + commandLine).c_str(), static_cast<char*>(nullptr));
            ::_exit(127);
        }
    }
    ~Background() {
        if (running()) ::kill(pid_, SIGTERM);
        if (pid_ > 0 && !done_) ::waitpid(pid_, nullptr, 0);
    }
    Background(const Background&) = delete;
    Background& operator=(const Background&) = delete;
    bool running() {
        if (pid_ <= 0 || done_) return false;
        int status = 0;
        if (::waitpid(pid_, &status, WNOHANG) == pid_) {
            done_ = true;
            status_ = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
        }
        return !done_;
    }
    //! Waits up to @p seconds for the exit; its status, or -2 when still running.
    int wait(double seconds) {
        const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
        while (running() && std::chrono::steady_clock::now() < end) std::this_thread::sleep_for(std::chrono::milliseconds(100));
        return running() ? -2 : status_;
    }

private:
    pid_t pid_ = -1;
    bool done_ = false;
    int status_ = -1;
};

//! An X server on a free display for the test's life.
class VirtualDisplay {
public:
    VirtualDisplay() {
        for (int n = 90 + ::getpid() % 50; n < 400 && display_.empty(); ++n) {
            if (fs::exists("/tmp/.X" + std::to_string(n) + "-lock")) continue;
            server_ = std::make_unique<Background>("Xvfb :" + std::to_string(n) + " -screen 0 1280x800x24 -nolisten tcp >/dev/null 2>&1");
            for (int i = 0; i < 50 && server_->running(); ++i) {
                if (shell("DISPLAY=:" + std::to_string(n) + " xdotool getmouselocation >/dev/null 2>&1") == 0) {
                    display_ = ":" + std::to_string(n);
                    break;
                }
                std::this_thread::sleep_for(std::chrono::milliseconds(100));
            }
            if (display_.empty()) server_.reset();
        }
    }
    const std::string& name() const { return display_; }

private:
    std::string display_;
    std::unique_ptr<Background> server_;
};

//! Sends xdotool commands to the display; waits @p ms after each so highgui's loop takes one at a time.
void xdo(const std::string& display, const std::string& args, int ms = 200) {
    ASSERT_EQ(shell("DISPLAY=" + display + " xdotool " + args), 0) << args;
    std::this_thread::sleep_for(std::chrono::milliseconds(ms));
}

//! Waits until @p file contains @p text (the editor logs its status line on stderr).
bool waitFor(const std::string& file, const std::string& text, double seconds) {
    const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
    while (std::chrono::steady_clock::now() < end) {
        if (fileExists(file) && readFile(file).find(text) != std::string::npos) return true;
        std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    return false;
}

}  // namespace

// The session: label a new part on a key, drag a centre, pin a point, re-solve, save, quit.
TEST(ToolEdit, ARealWindowSessionLabelsMovesPinsResolvesAndSaves) {
    ASSERT_TRUE(onPath("Xvfb") && onPath("xdotool")) << "the window test needs Xvfb and xdotool (bash .ci/setup installs them)";
    ScratchDir dir("tool_edit");
    // The sample, copied: the editor saves over its RIG.json.
    fs::copy(std::string(CCAP_SOURCE_DIR) + "/data/sample", dir.path(), fs::copy_options::recursive);
    const std::string rig = dir / "rig.json", shot = dir / "SHOT.json", centresFile = dir / "CENTERS.json",
                      fields = dir / "fields", solved = dir / "SOLVED.json";
    ToolRun r = runTool("ccap-label", {rig, "-o", shot, "-q"});
    ASSERT_EQ(r.status, 0) << r.err;
    r = runTool("ccap-pretrack", {shot, "-o", centresFile, "--fields", fields, "-q", "--mode", "paper"});  // faster; any centres do
    ASSERT_EQ(r.status, 0) << r.err;
    r = runTool("ccap-solve", {shot, "--centers", centresFile, "--fields", fields, "-o", solved, "-q", "--no-timing"});
    ASSERT_EQ(r.status, 0) << r.err;
    const Shot before = readShotFile(shot);
    const Centres centresBefore = readCentresFile(centresFile, before);
    const Solved solvedBefore = readSolvedFile(solved, before);

    // 640x360 plate in a 640x416 window: zoom 1, image (x, y) at screen (x, y + 22).
    const int top = EditView::kStatusHeight;
    auto screen = [&](cv::Point2d xy) { return std::to_string(cvRound(xy.x)) + " " + std::to_string(cvRound(xy.y) + top); };
    // On frame 1005: the part whose centre is farthest from every control point (so the click takes the
    // centre), and the point farthest from every centre and other point (so the click takes the point).
    const Positions xy = solvedBefore.frames.at(1005).xy;
    const std::vector<PartCentre>& cs = centresBefore.frames.at(1005);
    auto nearestPoint = [&](cv::Point2d at, int skip) {
        double d = 1e9;
        for (size_t i = 0; i < xy.size(); ++i)
            if (static_cast<int>(i) != skip) d = std::min(d, cv::norm(xy[i] - at));
        return d;
    };
    int part = 0, point = 0;
    for (size_t j = 0; j < cs.size(); ++j)
        if (nearestPoint(cs[j].xy, -1) > nearestPoint(cs[static_cast<size_t>(part)].xy, -1)) part = static_cast<int>(j);
    double best = 0;
    for (size_t i = 0; i < xy.size(); ++i) {
        double d = nearestPoint(xy[i], static_cast<int>(i));
        for (const auto& c : cs) d = std::min(d, cv::norm(c.xy - xy[i]));
        if (d > best) {
            best = d;
            point = static_cast<int>(i);
        }
    }
    ASSERT_GT(nearestPoint(cs[static_cast<size_t>(part)].xy, -1), 10.0);
    ASSERT_GT(best, 10.0);

    VirtualDisplay x;
    ASSERT_FALSE(x.name().empty()) << "no Xvfb display came up";
    const std::string log = dir / "edit.stderr", picture = dir / "edit.png";
    const std::string runtime = dir / "xdg";
    fs::create_directories(runtime);
    fs::permissions(runtime, fs::perms::owner_all);
    Background editor("env DISPLAY=" + x.name() + " XDG_RUNTIME_DIR=" + quote(runtime) + " " +
                      quote(std::string(CCAP_TOOLS_DIR) + "/ccap-edit") + " " + quote(solved) + " --view 640x416 --screenshot " +
                      quote(picture) + " >/dev/null 2>" + quote(log) + " </dev/null");
    ASSERT_TRUE(waitFor(log, "h in the window for help", 30)) << readFile(log);
    std::string window;
    for (int i = 0; i < 50 && window.empty(); ++i) {
        shell("DISPLAY=" + x.name() + " xdotool search --name '^ccap-edit$' > " + quote(dir / "window.id") + " 2>/dev/null");
        window = readFile(dir / "window.id");
        if (window.empty()) std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    ASSERT_FALSE(window.empty());
    window = window.substr(0, window.find('\n'));
    xdo(x.name(), "mousemove 320 200");
    xdo(x.name(), "windowfocus --sync " + window);

    // Key frame 1001: a new part of three new points, named "prop".
    xdo(x.name(), "key p");
    const std::vector<cv::Point2d> prop = {{60, 300}, {110, 300}, {85, 340}};
    for (const auto& p : prop) xdo(x.name(), "mousemove " + screen(p) + " click 1");
    xdo(x.name(), "key Return");
    xdo(x.name(), "key n");
    xdo(x.name(), "type --delay 150 prop", 300);
    xdo(x.name(), "key Return");
    ASSERT_TRUE(waitFor(log, "part named prop", 10)) << readFile(log);
    // Frame 1005: drag the centre, then pin the point.
    for (int i = 0; i < 4; ++i) xdo(x.name(), "key period");
    const cv::Point2d c0 = cs[static_cast<size_t>(part)].xy;
    xdo(x.name(), "mousemove " + screen(c0) + " mousedown 1");
    xdo(x.name(), "mousemove " + screen(c0 + cv::Point2d(5, 3)));
    xdo(x.name(), "mousemove " + screen(c0 + cv::Point2d(10, 6)) + " mouseup 1");
    const cv::Point2d p0(cvRound(xy[static_cast<size_t>(point)].x), cvRound(xy[static_cast<size_t>(point)].y));
    xdo(x.name(), "mousemove " + screen(p0) + " mousedown 1");
    xdo(x.name(), "mousemove " + screen(p0 + cv::Point2d(4, 2)));
    xdo(x.name(), "mousemove " + screen(p0 + cv::Point2d(8, 5)) + " mouseup 1");
    xdo(x.name(), "key s");
    ASSERT_TRUE(waitFor(log, "re-solved 1001-1012", 120)) << readFile(log);
    xdo(x.name(), "key w");
    ASSERT_TRUE(waitFor(log, "saved ", 180)) << readFile(log);
    xdo(x.name(), "key q");
    ASSERT_EQ(editor.wait(20), 0) << "ccap-edit did not quit, or failed\n" << readFile(log);

    // RIG.json: the new part, its points where they were clicked on both keys (the last key has its own positions).
    const RigLabels labels = readRigFile(rig);
    ASSERT_EQ(labels.rig.numParts(), 11);
    EXPECT_EQ(labels.rig.parts().back().name, "prop");
    EXPECT_EQ(labels.rig.parts().back().points, (std::vector<int>{67, 68, 69}));
    for (int key : {1001, 1012})
        for (int i = 0; i < 3; ++i) EXPECT_EQ(labels.positions.at(key)[static_cast<size_t>(67 + i)], prop[static_cast<size_t>(i)]) << key;
    // SHOT.json re-made from it (ccap-label's checks passed), so CENTERS.json, PINS.json and SOLVED.json fit it.
    const Shot after = readShotFile(shot);
    ASSERT_EQ(after.rig.numParts(), 11);
    const Centres centres = readCentresFile(centresFile, after);
    const PartCentre& moved = centres.frames.at(1005)[static_cast<size_t>(part)];
    EXPECT_EQ(moved.xy, cv::Point2d(cvRound(c0.x) + 10, cvRound(c0.y) + 6));
    EXPECT_TRUE(moved.edited);
    EXPECT_EQ(moved.pretracked, cs[static_cast<size_t>(part)].pretracked);
    EXPECT_EQ(centres.partNames.back(), "prop");
    const std::vector<Pin> pins = readPinsFile(dir / "PINS.json", after);
    ASSERT_EQ(pins.size(), 1u);
    EXPECT_EQ(pins[0].frame, 1005);
    EXPECT_EQ(pins[0].point, point);
    EXPECT_EQ(pins[0].xy, p0 + cv::Point2d(8, 5));
    const Solved result = readSolvedFile(solved, after);
    EXPECT_EQ(result.frames.at(1005).xy[static_cast<size_t>(point)], pins[0].xy);
    EXPECT_EQ(result.frames.at(1005).state[static_cast<size_t>(point)], PointState::Pin);
    // The screenshot is kept beside the test binary's outputs.
    ASSERT_TRUE(fileExists(picture));
    const cv::Mat shotPng = readImageFloat(picture);
    EXPECT_EQ(shotPng.cols, 640);
    EXPECT_EQ(shotPng.rows, 416);
    fs::copy_file(picture, fs::path(CCAP_TOOLS_DIR).parent_path() / "tests" / "ccap-edit-session.png",
                  fs::copy_options::overwrite_existing);
}
