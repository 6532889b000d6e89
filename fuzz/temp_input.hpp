// The fuzz input as a file, for readers that take a path: a fixed name per process (in a folder of
// its own if asked), removed, folder and all, when the input is done.
#ifndef CCAP_FUZZ_TEMP_INPUT_HPP
#define CCAP_FUZZ_TEMP_INPUT_HPP

#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <string>

#include <unistd.h>

class TempInput {
public:
    //! /tmp/ccap-fuzz-PID<suffix>, or /tmp/ccap-fuzz-PID<folderSuffix>/<name> when a folder suffix is given.
    TempInput(const uint8_t* data, size_t size, const std::string& suffix, const std::string& folderSuffix = "") {
        const std::string base = "/tmp/ccap-fuzz-" + std::to_string(::getpid());
        if (folderSuffix.empty()) {
            path_ = base + suffix;
        } else {
            folder_ = base + folderSuffix;
            std::error_code ec;
            std::filesystem::create_directories(folder_, ec);
            path_ = folder_ + "/" + suffix;
        }
        if (std::FILE* f = std::fopen(path_.c_str(), "wb")) {
            std::fwrite(data, 1, size, f);
            std::fclose(f);
        }
    }
    ~TempInput() {
        std::error_code ec;
        std::filesystem::remove_all(folder_.empty() ? path_ : folder_, ec);
    }
    TempInput(const TempInput&) = delete;
    TempInput& operator=(const TempInput&) = delete;

    const std::string& path() const { return path_; }
    const std::string& folder() const { return folder_; }

private:
    std::string path_, folder_;
};

#endif
