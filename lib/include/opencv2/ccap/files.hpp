// Reading and writing ccap's JSON files: kinds, versions, schemas, atomic writes, paths.
#ifndef OPENCV_CCAP_FILES_HPP
#define OPENCV_CCAP_FILES_HPP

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

//! Validates a document against the embedded schema @p kind; throws InputError(file, pointer, ...).
void validateJson(const Json& doc, const std::string& kind, const std::string& file);
//! The embedded schema text of @p kind (throws std::out_of_range if there is none).
const char* schemaText(const std::string& kind);
//! Names of all embedded schemas.
std::vector<std::string> schemaKinds();

//! Writes bytes to path atomically: a temporary file in the same folder, then rename.
void writeFileAtomic(const std::string& path, const std::string& bytes);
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
