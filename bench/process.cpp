// Runs a stage tool as its own process: wall clock around posix_spawn + wait4, and that child's
// peak resident memory from its rusage.
#include "bench_core.hpp"

#include <chrono>
#include <fstream>
#include <stdexcept>

#include <cstdio>

#include <fcntl.h>
#include <unistd.h>
#include <spawn.h>
#include <sys/resource.h>
#include <sys/wait.h>

extern char** environ;

namespace ccap_bench {

RunResult runProcess(const std::vector<std::string>& argv, const std::string& logFile) {
    RunResult r;
    r.log = logFile;
    for (const auto& a : argv) r.command += (r.command.empty() ? "" : " ") + a;
    {
        std::ofstream log(logFile, std::ios::app);
        log << "$ " << r.command << "\n";
    }
    // Peak memory through /usr/bin/time: a child spawned from this (large) process inherits its
    // high-water mark at exec, so wait4's ru_maxrss would report ccap-bench's own size for small tools.
    const std::string timeFile = logFile + ".time";
    std::vector<std::string> full = argv;
    const bool useTime = access("/usr/bin/time", X_OK) == 0;
    if (useTime) full.insert(full.begin(), {"/usr/bin/time", "-o", timeFile, "-f", "ccap-bench-maxrss %M"});
    std::vector<char*> args;
    for (const auto& a : full) args.push_back(const_cast<char*>(a.c_str()));
    args.push_back(nullptr);

    posix_spawn_file_actions_t actions;
    posix_spawn_file_actions_init(&actions);
    posix_spawn_file_actions_addopen(&actions, 1, logFile.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
    posix_spawn_file_actions_adddup2(&actions, 1, 2);
    posix_spawn_file_actions_addopen(&actions, 0, "/dev/null", O_RDONLY, 0);

    const auto t0 = std::chrono::steady_clock::now();
    pid_t pid = 0;
    const int rc = posix_spawn(&pid, args[0], &actions, nullptr, args.data(), environ);
    posix_spawn_file_actions_destroy(&actions);
    if (rc != 0) {
        std::ofstream log(logFile, std::ios::app);
        log << "cannot start " << argv[0] << "\n";
        r.exitCode = 127;
        return r;
    }
    int status = 0;
    struct rusage ru {};
    while (wait4(pid, &status, 0, &ru) < 0) {
        if (errno != EINTR) throw std::runtime_error("wait4 failed for " + argv[0]);
    }
    r.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    r.peakMiB = static_cast<double>(ru.ru_maxrss) / 1024.0;  // Linux: kilobytes
    if (WIFEXITED(status)) {
        r.exitCode = WEXITSTATUS(status);
    } else if (WIFSIGNALED(status)) {
        r.signalled = true;
        r.exitCode = 128 + WTERMSIG(status);
    }
    if (useTime) {
        // GNU time exits with the command's status; a signal shows as "Command terminated by signal N".
        std::ifstream in(timeFile);
        std::string line;
        while (std::getline(in, line)) {
            const std::string tag = "ccap-bench-maxrss ", sig = "Command terminated by signal ";
            if (line.rfind(tag, 0) == 0) r.peakMiB = std::stod(line.substr(tag.size())) / 1024.0;
            if (line.rfind(sig, 0) == 0) {
                r.signalled = true;
                r.exitCode = 128 + std::stoi(line.substr(sig.size()));
            }
            if (line.rfind("time: cannot run", 0) == 0) r.exitCode = 127;
        }
        std::remove(timeFile.c_str());
    }
    return r;
}

std::string lastLine(const std::string& file) {
    std::ifstream in(file);
    std::string line, last;
    while (std::getline(in, line))
        if (!line.empty()) last = line;
    return last;
}

}  // namespace ccap_bench
