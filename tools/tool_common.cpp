#include "tool_common.hpp"

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <filesystem>
#include <iostream>
#include <map>

#include <sys/stat.h>
#include <unistd.h>
#if defined(__GLIBC__)
#include <malloc.h>
#endif

#include <opencv2/ccap/error.hpp>
#include <opencv2/ccap/files.hpp>
#include <opencv2/core/utility.hpp>

namespace ccap_tool {

namespace {
std::string g_toolName = "ccap";
}

namespace {
CLI::Validator numberAbove(double lowest, bool orEqual, const std::string& name, const std::string& needs) {
    return CLI::Validator(
        [=](std::string& in) -> std::string {
            double v = 0;
            if (!cv::ccap::parseFiniteNumber(in, v)) return "'" + in + "' is not a number";
            if (orEqual ? v < lowest : v <= lowest) return "'" + in + "' must be " + needs;
            return std::string();
        },
        name);
}
}  // namespace

void applySettings(const std::vector<std::string>& settings,
                   const std::function<void(const std::string&, const std::string&)>& set) {
    for (const std::string& kv : settings) {
        const size_t eq = kv.find('=');
        cv::ccap::require(eq != std::string::npos && eq > 0, "option", "--set", "'" + kv + "' is not NAME=VALUE");
        set(kv.substr(0, eq), kv.substr(eq + 1));
    }
}

CLI::Validator nonNegativeNumber() { return numberAbove(0, true, "NONNEGATIVE", "0 or more"); }
CLI::Validator positiveNumber() { return numberAbove(0, false, "POSITIVE", "more than 0"); }

// mallopt sets the whole process, so only a tool's main calls this; the library never does.
void keepFreedMemoryForReuse() {
#if defined(__GLIBC__)
    // Both or neither: a high mmap threshold with a low trim threshold trims and regrows the heap's top
    // on every large allocation (the 4K pretrack took 55 s instead of 20).
    if (std::getenv("MALLOC_MMAP_THRESHOLD_") || std::getenv("MALLOC_TRIM_THRESHOLD_")) return;
    constexpr int kOneGiB = 1 << 30;
    mallopt(M_MMAP_THRESHOLD, kOneGiB);
    mallopt(M_TRIM_THRESHOLD, kOneGiB);
#endif
}

int runTool(CLI::App& app, CommonOptions& common, int argc, char** argv, const std::function<int()>& body) {
    g_toolName = app.get_name();
    app.set_version_flag("--version", std::string(app.get_name()) + " " + CCAP_VERSION);
    app.add_flag("-q,--quiet", common.quiet, "No progress or summary on stderr");
    app.add_option("-j,--threads", common.threads, "Worker threads (0: all cores); results are identical for any value")
        ->check(nonNegativeNumber());
    try {
        app.parse(argc, argv);
    } catch (const CLI::CallForHelp& e) {
        return app.exit(e);
    } catch (const CLI::CallForAllHelp& e) {
        return app.exit(e);
    } catch (const CLI::CallForVersion& e) {
        return app.exit(e);
    } catch (const CLI::ParseError& e) {
        std::cerr << g_toolName << ": " << e.what() << " (see --help)\n";
        return kBadInput;
    }
    // More workers than cores gains nothing, and TBB warns on stderr (and crashed at shutdown for
    // -j 100000); results do not depend on the count, so it is clamped.
    const int cores = std::max(1, cv::getNumberOfCPUs());
    if (common.threads > cores) {
        info(common, "-j " + std::to_string(common.threads) + ": this machine has " + std::to_string(cores) +
                         " cores; using " + std::to_string(cores));
        common.threads = cores;
    }
    cv::setNumThreads(common.threads > 0 ? common.threads : cores);
    cv::ccap::silenceLibraryLogging();
    try {
        return body();
    } catch (const cv::ccap::InputError& e) {
        std::cerr << g_toolName << ": " << e.what() << "\n";
        return kBadInput;
    } catch (const std::exception& e) {
        std::cerr << g_toolName << ": error: " << e.what() << "\n";
        return kFailure;
    }
}

bool sameFile(const std::filesystem::path& a, const std::filesystem::path& b) {
    namespace fs = std::filesystem;
    std::error_code ec1, ec2;
    if (fs::weakly_canonical(fs::absolute(a), ec1) == fs::weakly_canonical(fs::absolute(b), ec2) && !ec1 && !ec2)
        return true;
    std::error_code ec;
    return fs::exists(a, ec) && fs::exists(b, ec) && fs::equivalent(a, b, ec) && !ec;
}

namespace {
// Identities of a file: its canonical path (links resolved) and, when it exists, its inode (hard links).
struct FileIdentity {
    std::string canonical;
    bool exists = false;
    std::pair<dev_t, ino_t> inode{0, 0};
};
FileIdentity identify(const std::string& path) {
    namespace fs = std::filesystem;
    FileIdentity id;
    std::error_code ec;
    id.canonical = fs::weakly_canonical(fs::absolute(path), ec).string();
    if (ec) id.canonical = fs::absolute(path).lexically_normal().string();
    struct stat st {};
    if (::stat(path.c_str(), &st) == 0) {
        id.exists = true;
        id.inode = {st.st_dev, st.st_ino};
    }
    return id;
}
}  // namespace

void refuseOutputsOverInputs(const std::vector<NamedPath>& outputs, const std::vector<NamedPath>& inputs) {
    namespace fs = std::filesystem;
    // Indexed once: a shot of thousands of frames lists thousands of plates and per-frame outputs.
    std::map<std::string, const NamedPath*> byPath;
    std::map<std::pair<dev_t, ino_t>, const NamedPath*> byInode;
    for (const NamedPath& in : inputs) {
        if (in.path.empty()) continue;
        const FileIdentity id = identify(in.path);
        byPath.emplace(id.canonical, &in);
        if (id.exists) byInode.emplace(id.inode, &in);
    }
    std::map<std::string, const NamedPath*> outputsByPath;
    for (const NamedPath& out : outputs) {
        if (out.path.empty()) continue;
        std::error_code ec;
        cv::ccap::require(!fs::is_directory(out.path, ec), out.path, out.role, "is a folder; expected a file name");
        // Found now, not after minutes of work (a missing folder is made by prepareOutputFolder).
        const fs::path parent = fs::absolute(out.path).parent_path();
        if (fs::is_directory(parent, ec) && ::access(parent.c_str(), W_OK) != 0)
            throw std::runtime_error("cannot write " + out.path + ": folder " + parent.string() + " is not writable");
        const FileIdentity id = identify(out.path);
        const NamedPath* in = byPath.count(id.canonical) ? byPath.at(id.canonical) : nullptr;
        if (!in && id.exists && byInode.count(id.inode)) in = byInode.at(id.inode);
        if (in)
            throw cv::ccap::InputError(out.path, out.role,
                                       "is the input " + in->role + " (" + in->path + "); writing it would destroy it");
        const auto earlier = outputsByPath.emplace(id.canonical, &out);
        if (!earlier.second) throw cv::ccap::InputError(out.path, out.role, "is also the output " + earlier.first->second->role);
    }
}

void prepareOutputFolder(const std::string& outPath) {
    cv::ccap::ensureDirectory(std::filesystem::absolute(outPath).parent_path().string());
}

void info(const CommonOptions& common, const std::string& message) {
    if (!common.quiet) std::cerr << g_toolName << ": " << message << "\n";
}

Progress::Progress(const CommonOptions& common, std::string label)
    : quiet_(common.quiet), label_(std::move(label)), start_(std::chrono::steady_clock::now()), lastPrint_() {}

cv::ccap::ProgressFn Progress::callback() {
    return [this](int done, int total, const std::string& what) { report(done, total, what); };
}

void Progress::report(int done, int total, const std::string& what) {
    if (quiet_) return;
    std::lock_guard<std::mutex> lock(mutex_);
    const auto now = std::chrono::steady_clock::now();
    // At most a few lines a second, but always the last one.
    if (done < total && now - lastPrint_ < std::chrono::milliseconds(250)) return;
    lastPrint_ = now;
    const double elapsed = std::chrono::duration<double>(now - start_).count();
    const double eta = done > 0 ? elapsed / done * (total - done) : 0.0;
    char line[256];
    std::snprintf(line, sizeof line, "%s: %s %d/%d%s%s, elapsed %.1fs, ETA %.1fs", g_toolName.c_str(), label_.c_str(),
                  done, total, what.empty() ? "" : " ", what.c_str(), elapsed, eta);
    std::cerr << line << "\n";
}

}  // namespace ccap_tool
