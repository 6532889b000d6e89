// Shared test fixtures: scratch folders, tiny plate sequences and rigs, running the tools.
#ifndef CCAP_TESTS_SUPPORT_HPP
#define CCAP_TESTS_SUPPORT_HPP

#include <functional>
#include <string>
#include <vector>

#include <opencv2/ccap.hpp>
#include <opencv2/ccap/synth.hpp>

namespace ccap_test {

//! A fresh folder under the build tree's temp area, removed when the object dies.
class ScratchDir {
public:
    explicit ScratchDir(const std::string& name);
    ~ScratchDir();
    ScratchDir(const ScratchDir&) = delete;
    ScratchDir& operator=(const ScratchDir&) = delete;
    const std::string& path() const { return path_; }
    std::string operator/(const std::string& name) const { return path_ + "/" + name; }

private:
    std::string path_;
};

std::string readFile(const std::string& path);
void writeFile(const std::string& path, const std::string& text);
bool fileExists(const std::string& path);
//! Files in a folder (names only, sorted).
std::vector<std::string> listDir(const std::string& dir);
//! The message of the cv::ccap::InputError that fn throws; empty when it throws none.
std::string inputErrorOf(const std::function<void()>& fn);

//! @p s in single quotes for /bin/sh.
std::string shellQuote(const std::string& s);

//! Result of running a tool from the build tree.
struct ToolRun {
    int status = -1;
    std::string out, err;
};
//! Runs CCAP_TOOLS_DIR/tool with the arguments (each shell-quoted); captures stdout and stderr.
ToolRun runTool(const std::string& tool, const std::vector<std::string>& args);

//! A 4-point square "body" and a triangle "arm" sharing points 1 and 2: the smallest two-part rig.
cv::ccap::Rig twoPartRig();
//! Positions for twoPartRig() shifted by (dx, dy).
cv::ccap::Positions twoPartPositions(double dx = 0, double dy = 0);
//! Writes PNG plates DIR/plates/shot.####.png (flat colours, ink outlines) of twoPartRig moving
//! linearly by (dx, dy) per frame, and DIR/rig.json with the given keys. Returns the rig path.
std::string writeTinyShot(const std::string& dir, int first, int last, const std::vector<int>& keys,
                          double dx = 6, double dy = 2, cv::Size size = {160, 120});

}  // namespace ccap_test

#endif
