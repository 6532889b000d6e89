#include "support.hpp"

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include <sys/wait.h>
#include <unistd.h>

#include <opencv2/imgproc.hpp>

namespace fs = std::filesystem;
using namespace cv::ccap;

namespace ccap_test {

namespace {
// Every test process (ctest runs each test in its own) makes its scratch folders under this one.
fs::path scratchBase() { return fs::temp_directory_path() / ("ccap-test-" + std::to_string(::getpid())); }
}  // namespace

ScratchDir::ScratchDir(const std::string& name) {
    path_ = (scratchBase() / name).string();
    fs::remove_all(path_);
    fs::create_directories(path_);
}

ScratchDir::~ScratchDir() {
    std::error_code ec;
    fs::remove_all(path_, ec);
    // The process's folder too once its last scratch folder is gone (remove refuses a non-empty one);
    // left behind, one empty folder per test run piled up in /tmp.
    fs::remove(scratchBase(), ec);
}

std::string readFile(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    if (!in) throw std::runtime_error("cannot read " + path);
    std::ostringstream ss;
    ss << in.rdbuf();
    return ss.str();
}

void writeFile(const std::string& path, const std::string& text) {
    fs::create_directories(fs::path(path).parent_path());
    std::ofstream out(path, std::ios::binary);
    out << text;
}

bool fileExists(const std::string& path) { return fs::exists(path); }

std::string inputErrorOf(const std::function<void()>& fn) {
    try {
        fn();
    } catch (const cv::ccap::InputError& e) {
        return e.what();
    }
    return "";
}

std::vector<std::string> listDir(const std::string& dir) {
    std::vector<std::string> names;
    if (!fs::exists(dir)) return names;
    for (const auto& e : fs::directory_iterator(dir)) names.push_back(e.path().filename().string());
    std::sort(names.begin(), names.end());
    return names;
}

std::string shellQuote(const std::string& s) {
    std::string out = "'";
    for (char c : s) out += (c == '\'') ? std::string("'\\''") : std::string(1, c);
    return out + "'";
}

ToolRun runTool(const std::string& tool, const std::vector<std::string>& args) {
    static int counter = 0;
    const std::string base = (fs::temp_directory_path() / ("ccap-run-" + std::to_string(::getpid()) + "-" +
                                                           std::to_string(counter++))).string();
    std::string cmd = shellQuote(std::string(CCAP_TOOLS_DIR) + "/" + tool);
    for (const auto& a : args) cmd += " " + shellQuote(a);
    cmd += " >" + shellQuote(base + ".out") + " 2>" + shellQuote(base + ".err") + " </dev/null";
    const int raw = std::system(cmd.c_str());
    ToolRun run;
    run.status = WIFEXITED(raw) ? WEXITSTATUS(raw) : -1;
    run.out = readFile(base + ".out");
    run.err = readFile(base + ".err");
    fs::remove(base + ".out");
    fs::remove(base + ".err");
    return run;
}

Rig twoPartRig() {
    return Rig({"tl", "tr", "br", "bl", "tip"}, {{"body", {0, 1, 2, 3}}, {"arm", {1, 4, 2}}});
}

Positions twoPartPositions(double dx, double dy) {
    Positions xy = {{30, 30}, {70, 30}, {70, 80}, {30, 80}, {100, 55}};
    for (auto& p : xy) p += cv::Point2d(dx, dy);
    return xy;
}

std::string writeTinyShot(const std::string& dir, int first, int last, const std::vector<int>& keys, double dx,
                          double dy, cv::Size size) {
    const Rig rig = twoPartRig();
    fs::create_directories(dir + "/plates");
    const cv::Scalar fills[] = {cv::Scalar(60, 160, 230), cv::Scalar(90, 200, 90)};
    for (int f = first; f <= last; ++f) {
        const Positions xy = twoPartPositions(dx * (f - first), dy * (f - first));
        cv::Mat img(size, CV_8UC3, cv::Scalar(235, 235, 235));
        for (int p = 0; p < rig.numParts(); ++p) {
            std::vector<cv::Point> poly;
            for (int i : rig.parts()[p].points)
                poly.emplace_back(static_cast<int>(std::lround(xy[i].x)), static_cast<int>(std::lround(xy[i].y)));
            cv::fillPoly(img, std::vector<std::vector<cv::Point>>{poly}, fills[p], cv::LINE_AA);
            cv::polylines(img, std::vector<std::vector<cv::Point>>{poly}, true, cv::Scalar(20, 20, 20), 2, cv::LINE_AA);
        }
        writeImageAtomic(expandFramePattern(dir + "/plates/shot.####.png", f), img);
    }
    RigLabels labels;
    labels.rig = rig;
    labels.plates = "plates/shot.####.png";
    labels.firstFrame = first;
    labels.lastFrame = last;
    labels.keys = keys;
    for (int k : keys) labels.positions[k] = twoPartPositions(dx * (k - first), dy * (k - first));
    const std::string rigPath = dir + "/rig.json";
    writeJsonAtomic(rigPath, rigToJson(labels));
    return rigPath;
}

}  // namespace ccap_test
