// Reading and writing ccap's JSON files: kinds, versions, schemas, atomic writes, paths.
#ifndef OPENCV_CCAP_FILES_HPP
#define OPENCV_CCAP_FILES_HPP

#include <map>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include <opencv2/ccap/shot.hpp>

namespace cv {
namespace ccap {

using Json = nlohmann::ordered_json;

/** @brief Reads a ccap JSON file: parses it, checks `"ccap": kind` and that `version` is at most
@p maxVersion, and validates it against the embedded schema `kind` (data/schema/KIND.schema.json).
Every failure is an InputError naming the file and the field (a JSON pointer such as /parts/2/points). */
Json readJsonFile(const std::string& path, const std::string& kind, int maxVersion);

//! Limits on every JSON file ccap reads (docs/formats.md): size, and the magnitude of any number.
constexpr unsigned long long kMaxJsonBytes = 1ull << 30;
constexpr double kMaxJsonNumber = 1e15;

/** @brief Parses JSON text read from @p file. Refuses, as InputError naming the JSON pointer, what
nlohmann's DOM parser would let through or report without a place: duplicate keys, numbers that do
not fit a double or exceed kMaxJsonNumber in magnitude, nesting deeper than 64 levels. */
Json parseJsonText(const std::string& text, const std::string& file);

//! Validates a document against the embedded schema @p kind; throws InputError(file, pointer, ...).
void validateJson(const Json& doc, const std::string& kind, const std::string& file);
//! The embedded schema text of @p kind (throws std::out_of_range if there is none).
const char* schemaText(const std::string& kind);
//! Names of all embedded schemas.
std::vector<std::string> schemaKinds();

//! Writes bytes to path atomically: a temporary file in the same folder, then rename (or, while an
//! OutputBatch is open, staged until its commit).
void writeFileAtomic(const std::string& path, const std::string& bytes);

/** @brief Makes a stage's outputs one unit. While a batch is open, every atomic write
(writeFileAtomic, writeJsonAtomic, writeImageAtomic) leaves its temp file in place; commit() then
renames them all, the main file last, so a failure or a kill before commit() changes no output.
A batch that is destroyed uncommitted removes its temp files. One batch at a time per process. */
class OutputBatch {
public:
    OutputBatch();
    ~OutputBatch();
    OutputBatch(const OutputBatch&) = delete;
    OutputBatch& operator=(const OutputBatch&) = delete;
    void commit(const std::string& mainPath);
    //! Internal (the writers): takes ownership of @p temp, to be renamed to @p path on commit.
    void stage(const std::string& temp, const std::string& path);

private:
    std::vector<std::string> order_;
    std::map<std::string, std::string> staged_;  // target -> temp
};

//! A fresh temp name beside @p path (".NAME.ccaptmpPID_N", the extension kept last when asked, for
//! writers that pick the format from it); first removes stale temps of dead processes in that folder.
std::string tempPathFor(const std::string& path, bool keepExtension);
//! Renames a finished temp file into place, or stages it when an OutputBatch is open.
void commitTempFile(const std::string& temp, const std::string& path);
//! Removes the temp files (".*.ccaptmpPID_*") that killed runs left in @p dir; once per folder per process.
void removeStaleTempFiles(const std::string& dir);
//! ccap's JSON layout: 2-space indent, keys in insertion order, arrays of scalars and of
//! coordinate pairs on one line, trailing newline. Deterministic.
std::string formatJson(const Json& doc);
//! Serialises with formatJson and writes atomically.
void writeJsonAtomic(const std::string& path, const Json& doc);
//! Creates a folder and its parents; InputError if it exists and is not a folder.
void ensureDirectory(const std::string& dir);

//! Absolute form of @p p, taken relative to the folder of @p jsonFile when relative.
std::string resolveRelativeTo(const std::string& jsonFile, const std::string& p);
//! @p target written relative to the folder of @p jsonFile (for paths stored inside JSON).
std::string relativeTo(const std::string& jsonFile, const std::string& target);

//! A frame number used as a JSON object key ("1004"); InputError(file, where) if it is not an integer.
int parseFrameKey(const std::string& key, const std::string& file, const std::string& where);

//! True when all of @p text is one finite number (std::stod's syntax), then stored in @p value.
bool parseFiniteNumber(const std::string& text, double& value);

//! Point arrays as JSON: [[x, y], ...].
Json positionsToJson(const Positions& xy);
Positions positionsFromJson(const Json& j);

/** @brief What part of a stage's run a slice file holds (written with --subsequence K or --frames A-B,
merged by ccap-merge into the whole run's bytes; docs/farm.md, docs/formats/slices.md). A whole run's
file has none (present false). */
struct Slice {
    bool present = false;
    int subsequence = -1;               //!< the subsequence index (--subsequence), -1 for --frames
    int firstFrame = 0, lastFrame = 0;  //!< the frames this file holds (a subsequence: its two keys and between)
    int wholeFirst = 0, wholeLast = 0;  //!< the frames of the whole run the slices together make up
    std::string merged;                 //!< absolute; the merged file its side outputs name (SNAPPED.json with mattes)
};
//! The "slice" object of a slice file (paths relative to @p jsonFile).
Json sliceToJson(const Slice& slice, const std::string& jsonFile);
//! Reads a "slice" object (schema-checked already); InputError(file, "/slice/...") when its ranges are wrong.
Slice sliceFromJson(const Json& j, const std::string& jsonFile);

// RIG.json (input of ccap-label), version 1, format of shared/PIPELINE.md.
RigLabels readRigFile(const std::string& path);
//! Reads only plates, frames and keys of a RIG.json (labels come from elsewhere, e.g. SVG).
RigLabels readRigHeader(const std::string& path);
Json rigToJson(const RigLabels& labels);

// SHOT.json (output of ccap-label), version 1, docs/formats.md.
constexpr int kShotVersion = 1;
Shot readShotFile(const std::string& path);
Json shotToJson(const Shot& shot, const std::string& shotPath);
void writeShotFile(const std::string& path, const Shot& shot);

// PINS.json (input of ccap-solve), version 1, format of shared/PIPELINE.md.
struct Pin {
    int frame = 0;
    int point = 0;
    cv::Point2d xy;
};
//! Reads and checks pins against the shot: no key frame, known point, frame inside the shot,
//! at most one pin per (frame, point).
std::vector<Pin> readPinsFile(const std::string& path, const Shot& shot);
void writePinsFile(const std::string& path, const std::vector<Pin>& pins);

}  // namespace ccap
}  // namespace cv

#endif
