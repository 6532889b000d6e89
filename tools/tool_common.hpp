// What every ccap tool shares: the common flags, exit statuses, progress on stderr.
#ifndef CCAP_TOOLS_TOOL_COMMON_HPP
#define CCAP_TOOLS_TOOL_COMMON_HPP

#include <chrono>
#include <filesystem>
#include <functional>
#include <mutex>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include <opencv2/ccap/progress.hpp>

namespace ccap_tool {

enum ExitStatus { kOk = 0, kFailure = 1, kBadInput = 2 };

struct CommonOptions {
    bool quiet = false;
    int threads = 0;  //!< 0: all cores
};

/** @brief Keeps memory the process frees for reuse (glibc: up to 1 GiB) instead of handing each block
over 32 MiB back to the kernel. A solve's Levenberg-Marquardt runs free and allocate their Jacobian and
factor again and again, and faulting them in page by page was a sixth of a 200-frame solve's time
(docs/benchmarks.md, "Freed memory kept for reuse"). Called by the solve, the snap and (since its 4K
search is reduced, session 22) the pretrack, whose time it cut, and by the editor, which runs the same
re-solves in its process (not timed there). With MALLOC_MMAP_THRESHOLD_ or
MALLOC_TRIM_THRESHOLD_ in the environment it sets nothing (glibc follows the environment). Outputs do
not depend on it. */
void keepFreedMemoryForReuse();

/** @brief Runs a tool: adds --version, --quiet and -j to @p app, parses, applies -j, calls @p body,
and maps failures to exit statuses (usage and InputError: 2 with one line on stderr; anything else: 1). */
int runTool(CLI::App& app, CommonOptions& common, int argc, char** argv, const std::function<int()>& body);

/** @brief Option checks for numbers >= 0 and > 0. CLI11's NonNegativeNumber and PositiveNumber are
Ranges whose error message spells out DBL_MAX (300 digits) as the upper bound; these say in a few
words what is wrong with the value. */
/** Each --set NAME=VALUE handed to @p set(name, value) in order; InputError("option", "--set") when one
has no '=' or no name. */
void applySettings(const std::vector<std::string>& settings,
                   const std::function<void(const std::string&, const std::string&)>& set);
CLI::Validator nonNegativeNumber();
CLI::Validator positiveNumber();

//! A file a tool reads or writes, with the name the message gives it ("-o", "SHOT.json", "plate").
struct NamedPath {
    std::string role;
    std::string path;
};

//! The same file for any spelling: links resolved, and for existing files the same inode (hard links).
bool sameFile(const std::filesystem::path& a, const std::filesystem::path& b);

/** @brief Refuses (InputError, exit 2) an output that is one of the inputs or another output once
links and relative spellings are resolved, or that is an existing folder. Called by every tool
before it writes anything; empty paths are skipped. */
void refuseOutputsOverInputs(const std::vector<NamedPath>& outputs, const std::vector<NamedPath>& inputs);

//! Creates the folder of an output file when missing (every tool does, once the inputs are checked).
void prepareOutputFolder(const std::string& outPath);

//! Prints "NAME: message" on stderr unless quiet.
void info(const CommonOptions& common, const std::string& message);

//! Thread-safe "TOOL: frame i/N (what), ETA 12s" lines on stderr; silent when quiet.
class Progress {
public:
    Progress(const CommonOptions& common, std::string label);
    cv::ccap::ProgressFn callback();
    void report(int done, int total, const std::string& what);

private:
    bool quiet_;
    std::string label_;
    std::mutex mutex_;
    std::chrono::steady_clock::time_point start_;
    std::chrono::steady_clock::time_point lastPrint_;
};

}  // namespace ccap_tool

#endif
