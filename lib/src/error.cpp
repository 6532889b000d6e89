#include <opencv2/ccap/error.hpp>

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

}  // namespace ccap
}  // namespace cv
