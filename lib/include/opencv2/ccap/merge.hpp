// Farm slices (--subsequence K, --frames A-B) of pretrack, solve and snap, and their merge into exactly
// the bytes of the whole run (docs/farm.md, docs/formats/slices.md).
#ifndef OPENCV_CCAP_MERGE_HPP
#define OPENCV_CCAP_MERGE_HPP

#include <string>
#include <utility>
#include <vector>

#include <opencv2/ccap/files.hpp>
#include <opencv2/ccap/pretrack.hpp>
#include <opencv2/ccap/shot.hpp>
#include <opencv2/ccap/snap.hpp>
#include <opencv2/ccap/solver.hpp>

namespace cv {
namespace ccap {

//! The slice of subsequence @p index of @p shot: its two keys and the frames between, in a run over the
//! whole shot. InputError("option", "--subsequence") when the shot has no such subsequence.
Slice subsequenceSlice(const Shot& shot, int index);
//! The slice of frames @p first..@p last in a run over @p wholeFirst..@p wholeLast (the frames of a
//! SOLVED.json); InputError("option", "--frames") when it is not inside.
Slice frameSlice(int first, int last, int wholeFirst, int wholeLast);
//! "A-B" (--frames) as {A, B}; InputError("option", "--frames") for anything else or A > B.
std::pair<int, int> parseFrameRange(const std::string& text);

/** @brief The frames whose side outputs (distance fields, edge maps, overlays, mattes, SVG) a slice
writes. A key two subsequence slices share belongs to the one it starts, so it is written once: a
subsequence slice owns its first key up to the frame before its last key, and its last key too when
that is the last frame of the run. A --frames slice owns its frames; no slice, the whole run. */
std::pair<int, int> ownedFrames(const Slice& slice);

/** @brief The whole run's CENTERS.json from its subsequence slices (in any order). InputError naming
the slice file and field when a file is not a slice, the slices are of different runs (shot, fields,
parameters, parts), or they do not make up the shot exactly once (a missing, duplicated or
overlapping slice). @p files names each slice in the messages. */
Centres mergeCentres(const std::vector<Centres>& slices, const std::vector<std::string>& files);
[[deprecated("use mergeCentres")]] inline Centres mergeCenters(const std::vector<Centres>& slices, const std::vector<std::string>& files) { return mergeCentres(slices, files); }
//! The same for SOLVED.json (options must agree but for "subsequence", which the whole run has not).
Solved mergeSolved(const std::vector<Solved>& slices, const std::vector<std::string>& files);
/** @brief The same for SNAPPED.json (subsequence or frame slices, disjoint). @p mergedPath is the file the
merge writes: slices whose mattes name another SNAPPED.json (slice "merged") are refused. */
Snapped mergeSnapped(const std::vector<Snapped>& slices, const std::vector<std::string>& files,
                     const std::string& mergedPath);

/** @brief Reads the slice files (all CENTERS.json, all SOLVED.json or all SNAPPED.json, told by the
first one's "ccap"), checks and merges them: the document the whole run writes to @p outPath (paths
inside relative to its folder), so that writeJsonAtomic(outPath, ...) gives the whole run's bytes.
CENTERS.json: as ccap-pretrack keeps the edits of the CENTERS.json it replaces, the merge keeps
those of an existing @p outPath (keepEdits; their number in @p keptEdits) unless @p overwriteEdits,
so a farm re-run of the pretrack gives the bytes a local re-run gives. Reads only; bad input is an
InputError naming the slice file (or the existing output) and the field. */
Json mergeSliceFiles(const std::vector<std::string>& slicePaths, const std::string& outPath, bool overwriteEdits = false,
                     int* keptEdits = nullptr);

}  // namespace ccap
}  // namespace cv

#endif
