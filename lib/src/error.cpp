#include <opencv2/ccap/error.hpp>

#include <glog/logging.h>

namespace cv {
namespace ccap {

namespace {
std::string compose(const std::string& file, const std::string& where, const std::string& message) {
    std::string line = file;
    if (!where.empty()) line += (line.empty() ? "" : ": ") + where;
    line += (line.empty() ? "" : ": ") + message;
    // One line, always: a message must never break a log parser.
    for (char& c : line)
        if (c == '\n' || c == '\r') c = ' ';
    return line;
}
}  // namespace

InputError::InputError(const std::string& file, const std::string& where, const std::string& message)
    : std::runtime_error(compose(file, where, message)), file_(file), where_(where), message_(message) {}

void require(bool cond, const std::string& file, const std::string& where, const std::string& message) {
    if (!cond) throw InputError(file, where, message);
}

void silenceLibraryLogging() {
    // Ceres reports through glog, which prints WARNING and above on stderr unless told otherwise;
    // ccap reports what matters itself (termination, non-finite costs) as one line.
    FLAGS_minloglevel = google::GLOG_FATAL;
    FLAGS_stderrthreshold = google::GLOG_FATAL;
}

}  // namespace ccap
}  // namespace cv
