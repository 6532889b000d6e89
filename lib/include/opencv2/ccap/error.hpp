// Errors that name the file and the field or frame at fault.
#ifndef OPENCV_CCAP_ERROR_HPP
#define OPENCV_CCAP_ERROR_HPP

#include <stdexcept>
#include <string>

namespace cv {
namespace ccap {

//! Bad input: a file, field, frame or argument the user can fix. Tools exit with status 2.
//! what() is one line: "FILE: WHERE: MESSAGE" (WHERE omitted when empty).
class InputError : public std::runtime_error {
public:
    InputError(const std::string& file, const std::string& where, const std::string& message);
    const std::string& file() const noexcept { return file_; }
    const std::string& where() const noexcept { return where_; }
    const std::string& message() const noexcept { return message_; }

private:
    std::string file_, where_, message_;
};

//! Throws InputError(file, where, message) when cond is false.
void require(bool cond, const std::string& file, const std::string& where, const std::string& message);

/** @brief Stops the libraries ccap uses from writing their own text to stderr (Ceres' glog
messages, OpenImageIO's and libpng's warnings), so that a failure is the one line ccap prints.
Tools call it once at start. */
void silenceLibraryLogging();

}  // namespace ccap
}  // namespace cv

#endif
