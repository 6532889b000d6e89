#include "tool_common.hpp"

#include <cmath>
#include <cstdio>
#include <exception>
#include <iostream>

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

CLI::Validator nonNegativeNumber() { return numberAbove(0, true, "NONNEGATIVE", "0 or more"); }
CLI::Validator positiveNumber() { return numberAbove(0, false, "POSITIVE", "more than 0"); }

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
    cv::setNumThreads(common.threads > 0 ? common.threads : cv::getNumberOfCPUs());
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
