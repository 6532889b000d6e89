#include <opencv2/ccap/sequence.hpp>

#include <algorithm>
#include <atomic>
#include <cctype>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <functional>
#include <map>

#include <unistd.h>

#include <mutex>

#include <zlib.h>

#include <OpenImageIO/color.h>
#include <OpenImageIO/imagebuf.h>
#include <OpenImageIO/imagebufalgo.h>
#include <OpenImageIO/imageio.h>

#include <opencv2/ccap/error.hpp>
#include <opencv2/ccap/files.hpp>
#include <opencv2/imgproc.hpp>

namespace fs = std::filesystem;
namespace OIIO = OIIO_NAMESPACE;

namespace cv {
namespace ccap {

namespace {

// The frame token of a pattern, oiiotool's rules (docs/formats.md, "Frame patterns"): a run of '#'
// and '@' (a lone '#' is 4 digits, '@' one digit each, '#' in a mixed run 4; a run of two or more
// '#' alone is one digit per '#', the ccap contract's '####'), printf '%0Nd' / '%d', Houdini '$FN' /
// '$F' / '${FN}', each optionally preceded by a frame range 'FIRST-LAST' (oiiotool's 'plate.1-12#.exr').
struct FrameToken {
    size_t begin = std::string::npos, length = 0;  //!< the token, range included
    int padding = 0;
    bool hasRange = false;
    int rangeFirst = 0, rangeLast = 0;
};

bool isDigit(char c) { return std::isdigit(static_cast<unsigned char>(c)) != 0; }

// Length of the wildcard starting at i (0 if none) and its padding.
size_t wildcardAt(const std::string& p, size_t i, int* padding) {
    if (p[i] == '#' || p[i] == '@') {
        size_t j = i;
        int hashes = 0, ats = 0;
        for (; j < p.size() && (p[j] == '#' || p[j] == '@'); ++j) (p[j] == '#' ? hashes : ats)++;
        *padding = ats == 0 && hashes >= 2 ? hashes : 4 * hashes + ats;
        return j - i;
    }
    if (p[i] == '%') {
        size_t j = i + 1;
        while (j < p.size() && isDigit(p[j])) ++j;
        if (j < p.size() && p[j] == 'd') {
            *padding = j > i + 1 ? std::stoi(p.substr(i + 1, j - i - 1)) : 0;
            return j + 1 - i;
        }
        return 0;
    }
    // Houdini: $F / $F4 end where the variable name ends ($FF, $F4_v2, $Foo are other variables);
    // ${F} / ${F4} can be followed by anything.
    const bool braced = p.compare(i, 3, "${F") == 0;
    if (braced || p.compare(i, 2, "$F") == 0) {
        size_t j = i + (braced ? 3 : 2);
        const size_t digits = j;
        while (j < p.size() && isDigit(p[j])) ++j;
        *padding = j > digits ? std::stoi(p.substr(digits, j - digits)) : 0;
        if (braced) return j < p.size() && p[j] == '}' ? j + 1 - i : 0;
        const bool nameGoesOn = j < p.size() && (std::isalnum(static_cast<unsigned char>(p[j])) || p[j] == '_');
        return nameGoesOn ? 0 : j - i;
    }
    return 0;
}

FrameToken findFrameToken(const std::string& pattern) {
    FrameToken tok;
    for (size_t i = 0; i < pattern.size(); ++i) {
        int padding = 0;
        const size_t length = wildcardAt(pattern, i, &padding);
        if (length == 0) continue;
        tok.begin = i;
        tok.length = length;
        tok.padding = std::min(padding, 18);
        // A range 'FIRST-LAST' right before the wildcard (digits, '-', digits; no negative frames).
        size_t b = i;
        while (b > 0 && isDigit(pattern[b - 1])) --b;
        if (b < i && b > 0 && pattern[b - 1] == '-') {
            size_t a = b - 1;
            while (a > 0 && isDigit(pattern[a - 1])) --a;
            if (a < b - 1) {
                try {
                    tok.rangeFirst = std::stoi(pattern.substr(a, b - 1 - a));
                    tok.rangeLast = std::stoi(pattern.substr(b, i - b));
                    tok.hasRange = true;
                    tok.begin = a;
                    tok.length = i + length - a;
                } catch (const std::exception&) {
                    // out of int range: not a frame range, the digits are part of the name
                }
            }
        }
        break;
    }
    return tok;
}

std::string displayLabel(int frame) { return "frame " + std::to_string(frame); }

std::string lowerExtension(const std::string& path) {
    std::string ext = fs::path(path).extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
    return ext;
}

bool isSceneLinearFormat(const std::string& path) {
    const std::string ext = lowerExtension(path);
    return ext == ".exr" || ext == ".hdr" || ext == ".sxr" || ext == ".mxr";
}

// A plate must have the first frame's display window size.
void requireSize(cv::Size got, cv::Size expected, int firstFrame, const std::string& path, const std::string& where) {
    require(got == expected, path, where,
            "is " + std::to_string(got.width) + "x" + std::to_string(got.height) + "; frame " + std::to_string(firstFrame) +
                " is " + std::to_string(expected.width) + "x" + std::to_string(expected.height));
}

// An image size within ccap's limits (both windows of a header count).
void requireSaneSize(long long width, long long height, const std::string& path, const std::string& where) {
    const std::string size = std::to_string(width) + "x" + std::to_string(height);
    require(width > 0 && height > 0, path, where, "image is " + size + " (empty)");
    require(width <= kMaxImageSide && height <= kMaxImageSide && width * height <= kMaxImagePixels, path, where,
            "image is " + size + "; ccap reads images of at most " + std::to_string(kMaxImageSide) + " px per side and " +
                std::to_string(kMaxImagePixels) + " pixels");
}

uint32_t bigEndian32(const unsigned char* b) {
    return static_cast<uint32_t>(b[0]) << 24 | static_cast<uint32_t>(b[1]) << 16 | static_cast<uint32_t>(b[2]) << 8 | b[3];
}
int32_t littleEndian32(const unsigned char* b) {
    return static_cast<int32_t>(static_cast<uint32_t>(b[0]) | static_cast<uint32_t>(b[1]) << 8 |
                                static_cast<uint32_t>(b[2]) << 16 | static_cast<uint32_t>(b[3]) << 24);
}

// libpng prints its own "libpng error: ..." on stderr before OpenImageIO reports a cut file, and
// allocates a chunk at the length it claims (a 505-byte file claiming a 1.8 GB tEXt chunk took a
// minute, found by fuzz/fuzz_image_headers). So the chunks are walked first (length, type, data,
// CRC; seeks only): each must fit in the file, and the walk must reach IEND.
void requireCompletePng(const std::string& path, const std::string& where) {
    std::error_code ec;
    const long long bytes = static_cast<long long>(fs::file_size(path, ec));
    std::FILE* f = ec ? nullptr : std::fopen(path.c_str(), "rb");
    if (!f) return;  // OpenImageIO reports it
    std::string problem = "it does not end with an IEND chunk";
    unsigned char head[8];
    if (std::fread(head, 1, 8, f) == 8) {  // the signature: OpenImageIO judges it
        for (long long at = 8; at + 12 <= bytes && std::fseek(f, static_cast<long>(at), SEEK_SET) == 0;) {
            if (std::fread(head, 1, 8, f) != 8) break;
            const long long length = bigEndian32(head);
            const std::string type(reinterpret_cast<const char*>(head + 4), 4);
            if (length > bytes - at - 12) {
                problem = "chunk '" + type + "' at byte " + std::to_string(at) + " claims " + std::to_string(length) +
                          " bytes; the file holds " + std::to_string(bytes);
                break;
            }
            if (type == "IEND") {
                problem.clear();
                break;
            }
            at += 12 + length;
        }
    }
    std::fclose(f);
    require(problem.empty(), path, where, "truncated or damaged PNG (" + problem + ")");
}

// OpenEXR allocates each header attribute at the size the file claims before reading it (a 314-byte
// file claiming a 1.7 GB string), and its line buffers at the data window's width while opening (a
// 16 M px wide window took minutes); both found by fuzz/fuzz_image_headers. So the header's attributes
// (name, type, size, value; an empty name ends a header, an empty header ends a multi-part file) are
// walked here first: each size checked against the bytes the file holds, the windows and tile size
// against ccap's limits.
void requireSaneExrHeader(const std::string& path, const std::string& where) {
    std::error_code ec;
    const long long bytes = static_cast<long long>(fs::file_size(path, ec));
    std::FILE* f = ec ? nullptr : std::fopen(path.c_str(), "rb");
    if (!f) return;  // OpenImageIO reports it
    unsigned char head[8];
    static const unsigned char magic[4] = {0x76, 0x2f, 0x31, 0x01};
    if (std::fread(head, 1, 8, f) != 8 || std::memcmp(head, magic, 4) != 0) {
        std::fclose(f);
        return;  // not an EXR: OpenImageIO says what it is
    }
    const bool multiPart = (head[5] & 0x10) != 0;  // version flags, bit 12
    // A null-terminated name of at most 255 characters; false at end of file or when longer.
    auto readName = [&](std::string& name) {
        name.clear();
        for (int c; (c = std::fgetc(f)) != 0;) {
            if (c == EOF || name.size() >= 255) return false;
            name += static_cast<char>(c);
        }
        return true;
    };
    std::string problem;
    std::vector<long long> sizes;  // width, height of each window, tile sizes
    auto shown = [](std::string name) {  // a hostile name must not break the one-line message
        for (char& c : name)
            if (!std::isprint(static_cast<unsigned char>(c))) c = '?';
        return name;
    };
    for (bool more = true; more && problem.empty();) {
        int attributes = 0;
        for (std::string name, type; problem.empty(); ++attributes) {
            unsigned char value[16];
            if (!readName(name)) {
                problem = "header ends early";
                break;
            }
            if (name.empty()) break;  // end of this header
            if (!readName(type) || std::fread(value, 1, 4, f) != 4) {
                problem = "attribute '" + shown(name) + "' is cut";
                break;
            }
            const long long size = littleEndian32(value);
            const long long at = std::ftell(f);
            if (size < 0 || at < 0 || size > bytes - at) {
                problem = "attribute '" + shown(name) + "' claims " + std::to_string(size) + " bytes; the file holds " +
                          std::to_string(bytes);
            } else if (type == "box2i" && size == 16 && (name == "dataWindow" || name == "displayWindow")) {
                if (std::fread(value, 1, 16, f) != 16) problem = "attribute '" + shown(name) + "' is cut";
                sizes.push_back(static_cast<long long>(littleEndian32(value + 8)) - littleEndian32(value) + 1);
                sizes.push_back(static_cast<long long>(littleEndian32(value + 12)) - littleEndian32(value + 4) + 1);
            } else if (type == "tiledesc" && size == 9) {
                if (std::fread(value, 1, 9, f) != 9) problem = "attribute '" + shown(name) + "' is cut";
                sizes.push_back(static_cast<uint32_t>(littleEndian32(value)));
                sizes.push_back(static_cast<uint32_t>(littleEndian32(value + 4)));
            } else if (std::fseek(f, static_cast<long>(size), SEEK_CUR) != 0) {
                problem = "attribute '" + shown(name) + "' is cut";
            }
        }
        more = multiPart && attributes > 0;
    }
    std::fclose(f);
    require(problem.empty(), path, where, "damaged EXR header (" + problem + ")");
    for (size_t i = 0; i + 1 < sizes.size(); i += 2) requireSaneSize(sizes[i], sizes[i + 1], path, where);
}

/* libpng also prints its own line for damage inside a complete file (a CRC mismatch, a broken zlib
stream, a bad row filter), because OpenImageIO 2.4 keeps libpng's default error and warning printers.
So, before OpenImageIO decodes a PNG, the data is checked as libpng would check it: every chunk's
CRC (zlib's crc32), IHDR's fields, and the IDAT stream inflated (zlib, in pieces: nothing of image
size is allocated) to exactly the rows IHDR implies, each starting with a filter type 0-4 (Adam7
passes for interlaced files). Written here because no library offers this check without printing. */
void requireIntactPng(const std::string& path, const std::string& where) {
    std::FILE* f = std::fopen(path.c_str(), "rb");
    if (!f) return;  // OpenImageIO reports it
    std::vector<unsigned char> file;
    unsigned char buf[1 << 16];
    for (size_t n; (n = std::fread(buf, 1, sizeof buf, f)) > 0;) file.insert(file.end(), buf, buf + n);
    std::fclose(f);
    auto fail = [&](const std::string& problem) { require(false, path, where, "damaged PNG (" + problem + ")"); };
    // Structure: requireCompletePng walked it (every chunk fits, IEND reached).
    long long width = 0, height = 0;
    z_stream z{};
    if (inflateInit(&z) != Z_OK) return;
    struct ZEnd {
        z_stream* z;
        ~ZEnd() { inflateEnd(z); }
    } zEnd{&z};
    // Row bookkeeping: the rows of each Adam7 pass (one pass when not interlaced).
    std::vector<std::pair<long long, long long>> passes;  // (row bytes without the filter byte, rows)
    size_t pass = 0;
    long long rowLeft = 0, rowsLeft = 0;  // bytes left in the current row, rows left in the pass
    bool streamEnded = false, sawIdat = false;
    auto nextPass = [&]() {
        while (pass < passes.size() && (passes[pass].first == 0 || passes[pass].second == 0)) ++pass;
        rowsLeft = pass < passes.size() ? passes[pass].second : 0;
    };
    bool needFilter = true;
    auto finishRow = [&]() {
        needFilter = true;
        if (--rowsLeft == 0) {
            ++pass;
            nextPass();
        }
    };
    std::vector<unsigned char> out(1 << 16);
    for (size_t at = 8; at + 12 <= file.size();) {
        const uint32_t length = bigEndian32(&file[at]);
        const std::string type(reinterpret_cast<const char*>(&file[at + 4]), 4);
        const unsigned char* data = &file[at + 8];
        const uint32_t crc = static_cast<uint32_t>(crc32(crc32(0L, Z_NULL, 0), &file[at + 4], length + 4));
        if (crc != bigEndian32(&file[at + 8 + length])) fail("CRC mismatch in chunk '" + type + "' at byte " + std::to_string(at));
        if (type == "IHDR") {
            if (length != 13 || !passes.empty()) fail("IHDR is " + std::to_string(length) + " bytes, not 13, or repeated");
            width = bigEndian32(data);
            height = bigEndian32(data + 4);
            const int bitDepth = data[8], colourType = data[9], interlace = data[12];
            static const int channelsOf[7] = {1, 0, 3, 1, 2, 0, 4};
            const bool low = bitDepth == 1 || bitDepth == 2 || bitDepth == 4;
            const bool depthOk = (colourType == 0 && (low || bitDepth == 8 || bitDepth == 16)) ||
                                 (colourType == 3 && (low || bitDepth == 8)) ||
                                 ((colourType == 2 || colourType == 4 || colourType == 6) && (bitDepth == 8 || bitDepth == 16));
            if (!depthOk || data[10] != 0 || data[11] != 0 || interlace > 1)
                fail("IHDR: colour type " + std::to_string(colourType) + ", bit depth " + std::to_string(bitDepth) +
                     ", compression " + std::to_string(data[10]) + ", filter " + std::to_string(data[11]) + ", interlace " +
                     std::to_string(interlace));
            requireSaneSize(width, height, path, where);
            const long long bitsPerPixel = static_cast<long long>(channelsOf[colourType]) * bitDepth;
            auto rowBytes = [&](long long w) { return (w * bitsPerPixel + 7) / 8; };
            if (interlace == 0) {
                passes.push_back({rowBytes(width), height});
            } else {
                static const int x0[7] = {0, 4, 0, 2, 0, 1, 0}, dx[7] = {8, 8, 4, 4, 2, 2, 1};
                static const int y0[7] = {0, 0, 4, 0, 2, 0, 1}, dy[7] = {8, 8, 8, 4, 4, 2, 2};
                for (int i = 0; i < 7; ++i) {
                    const long long w = width > x0[i] ? (width - x0[i] + dx[i] - 1) / dx[i] : 0;
                    const long long h = height > y0[i] ? (height - y0[i] + dy[i] - 1) / dy[i] : 0;
                    passes.push_back({rowBytes(w), h});
                }
            }
            nextPass();
        } else if (type == "IDAT") {
            if (passes.empty()) fail("IDAT before IHDR");
            sawIdat = true;
            z.next_in = const_cast<unsigned char*>(data);
            z.avail_in = length;
            while (z.avail_in > 0) {
                if (streamEnded) fail("image data after the end of its zlib stream");
                z.next_out = out.data();
                z.avail_out = static_cast<uInt>(out.size());
                const int rc = inflate(&z, Z_NO_FLUSH);
                if (rc != Z_OK && rc != Z_STREAM_END)
                    fail("its image data does not inflate (zlib: " + std::string(z.msg ? z.msg : "error") + ")");
                const size_t got = out.size() - z.avail_out;
                for (size_t i = 0; i < got;) {
                    if (rowsLeft == 0)
                        fail("more image data than IHDR's " + std::to_string(width) + "x" + std::to_string(height) + " needs");
                    if (needFilter) {
                        if (out[i] > 4) fail("row filter type " + std::to_string(out[i]) + " (0-4 are defined)");
                        ++i;
                        needFilter = false;
                        rowLeft = passes[pass].first;
                    } else {
                        const long long take = std::min<long long>(rowLeft, static_cast<long long>(got - i));
                        rowLeft -= take;
                        i += static_cast<size_t>(take);
                    }
                    if (!needFilter && rowLeft == 0) finishRow();
                }
                if (rc == Z_STREAM_END) streamEnded = true;
            }
        } else if (type == "IEND") {
            break;
        }
        at += 12 + length;
    }
    if (!sawIdat) fail("no image data (IDAT)");
    if (!streamEnded || rowsLeft > 0) fail("less image data than IHDR's " + std::to_string(width) + "x" + std::to_string(height) + " needs");
}

// Checks of the file's structure that keep hostile or cut files away from the decoders.
void requireSaneContainer(const std::string& path, const std::string& where) {
    const std::string ext = lowerExtension(path);
    if (ext == ".png") {
        requireCompletePng(path, where);
        requireIntactPng(path, where);
    }
    requireSaneExrHeader(path, where);  // by magic: OpenImageIO opens an EXR under any name
}

// Hostile headers (100000x100000) are refused before any allocation; both windows count.
void requireSaneSpec(const OIIO::ImageSpec& spec, const std::string& path, const std::string& where) {
    requireSaneSize(spec.width, spec.height, path, where);
    requireSaneSize(spec.full_width, spec.full_height, path, where);
    require(spec.depth <= 1, path, where, "is a volume image (depth " + std::to_string(spec.depth) + ")");
    require(spec.nchannels >= 1 && spec.nchannels <= kMaxImageChannels, path, where,
            "has " + std::to_string(spec.nchannels) + " channels; ccap reads 1 to " + std::to_string(kMaxImageChannels));
}

// Reads a file into a float buffer covering exactly its display window (outside the data window: 0).
// ImageInput, not ImageBuf(filename): the latter goes through OpenImageIO's shared ImageCache, which
// would hand back stale pixels for a file rewritten under the same name (every re-run does that).
OIIO::ImageBuf readDisplayWindow(const std::string& path, const std::string& who, const std::string& where,
                                 const std::function<void()>& checkContainer = {}) {
    std::error_code ec;
    if (!fs::exists(path, ec)) throw InputError(path, where, "missing (" + who + ")");
    if (checkContainer) checkContainer();
    else requireSaneContainer(path, where);
    auto in = OIIO::ImageInput::open(path);
    auto fail = [&](std::string err) {
        std::replace(err.begin(), err.end(), '\n', ' ');
        throw InputError(path, where, "unreadable: " + err);
    };
    if (!in) fail(OIIO::geterror());
    requireSaneSpec(in->spec(), path, where);
    OIIO::ImageSpec spec = in->spec();
    spec.set_format(OIIO::TypeDesc::FLOAT);
    OIIO::ImageBuf data(spec);
    if (!in->read_image(0, 0, 0, spec.nchannels, OIIO::TypeDesc::FLOAT, data.localpixels())) fail(in->geterror());
    in->close();
    const OIIO::ROI full = data.roi_full();
    OIIO::ImageBuf out = data.roi() == full ? std::move(data) : OIIO::ImageBufAlgo::crop(data, full);
    if (out.has_error()) throw InputError(path, where, "cannot crop to the display window: " + out.geterror());
    // Place the display window's origin at pixel (0, 0).
    out.set_origin(0, 0);
    out.set_full(0, full.width(), 0, full.height(), 0, 1);
    return out;
}

// The common case (8-bit sRGB PNG/JPEG/TIFF whose data window is the display window) read
// straight into 8 bits: the float path costs ~10x the decode at 1080p, and for 8-bit input it
// gives exactly these values (v / 255 * 255 rounds back to v). Empty when the file needs the
// general path.
cv::Mat readWorking8Bit(const std::string& path, const std::string& where, const std::string& pattern, cv::Size expected,
                        int firstFrame, const std::function<void()>& checkContainer) {
    std::error_code ec;
    if (!fs::exists(path, ec)) throw InputError(path, where, "missing (plate of pattern " + pattern + ")");
    checkContainer();
    auto in = OIIO::ImageInput::open(path);
    if (!in) return {};  // the general path reports the error
    const OIIO::ImageSpec& spec = in->spec();
    requireSaneSpec(spec, path, where);
    const bool dataIsDisplay = spec.x == spec.full_x && spec.y == spec.full_y && spec.width == spec.full_width &&
                               spec.height == spec.full_height && spec.depth <= 1;
    if (spec.format != OIIO::TypeDesc::UINT8 || !dataIsDisplay || spec.nchannels < 1) return {};
    requireSize({spec.width, spec.height}, expected, firstFrame, path, where);
    const int used = spec.nchannels >= 3 ? 3 : 1;
    cv::Mat pixels(spec.height, spec.width, CV_8UC(used));
    if (!in->read_image(0, 0, 0, used, OIIO::TypeDesc::UINT8, pixels.data)) {
        std::string err = in->geterror();
        std::replace(err.begin(), err.end(), '\n', ' ');
        throw InputError(path, where, "unreadable: " + err);
    }
    cv::Mat bgr8;
    cv::cvtColor(pixels, bgr8, used == 3 ? cv::COLOR_RGB2BGR : cv::COLOR_GRAY2BGR);
    return bgr8;
}

}  // namespace

bool hasFrameToken(const std::string& pattern) { return findFrameToken(pattern).begin != std::string::npos; }

bool patternFrameRange(const std::string& pattern, int* first, int* last) {
    const FrameToken tok = findFrameToken(pattern);
    if (!tok.hasRange) return false;
    if (first) *first = std::min(tok.rangeFirst, tok.rangeLast);
    if (last) *last = std::max(tok.rangeFirst, tok.rangeLast);
    return true;
}

std::string expandFramePattern(const std::string& pattern, int frame) {
    const FrameToken tok = findFrameToken(pattern);
    if (tok.begin == std::string::npos) return pattern;
    char digits[32];
    std::snprintf(digits, sizeof digits, "%0*d", tok.padding, frame);
    return pattern.substr(0, tok.begin) + digits + pattern.substr(tok.begin + tok.length);
}

std::string resolveColorSpace(const std::string& requested, const std::string& path) {
    if (requested.empty() || requested == "auto") return isSceneLinearFormat(path) ? "linear" : "sRGB";
    return requested;
}

// The plates whose container (requireSaneContainer) was checked, with the size and modification time they had then:
// the PNG check inflates the whole file, and every stage reads a plate two or three times (checkAll, the fields,
// the centre search, the overlay). A file rewritten since (other size or time) is checked again.
struct PlateSequence::CheckedFiles {
    std::mutex mutex;
    std::map<std::string, std::pair<std::uintmax_t, fs::file_time_type>> stamps;
};

void PlateSequence::requireSanePlate(const std::string& path, const std::string& where) const {
    std::error_code sizeEc, timeEc;
    const std::uintmax_t bytes = fs::file_size(path, sizeEc);
    const fs::file_time_type time = fs::last_write_time(path, timeEc);
    const bool stamped = !sizeEc && !timeEc;
    if (stamped) {
        std::lock_guard<std::mutex> lock(checked_->mutex);
        const auto it = checked_->stamps.find(path);
        if (it != checked_->stamps.end() && it->second == std::make_pair(bytes, time)) return;
    }
    requireSaneContainer(path, where);
    if (stamped) {
        std::lock_guard<std::mutex> lock(checked_->mutex);
        checked_->stamps[path] = {bytes, time};
    }
}

struct PlateSequence::ColorState {
    std::mutex mutex;
    std::unique_ptr<OIIO::ColorConfig> config;
    std::map<std::string, OIIO::ColorProcessorHandle> processors;  // source space -> to sRGB
};

PlateSequence::PlateSequence(std::string pattern, int firstFrame, int lastFrame, std::string colorSpace,
                             std::string colorConfig)
    : pattern_(std::move(pattern)),
      first_(firstFrame),
      last_(lastFrame),
      colorSpace_(std::move(colorSpace)),
      colorConfig_(std::move(colorConfig)),
      color_(std::make_shared<ColorState>()),
      checked_(std::make_shared<CheckedFiles>()) {}

// The processor converting @p space to sRGB (a ColorProcessor*), made once per space; InputError
// when the config is unreadable or does not know the name.
const void* PlateSequence::processorFor(const std::string& space, const std::string& option) const {
    std::lock_guard<std::mutex> lock(color_->mutex);
    if (!color_->config) {
        std::error_code ec;
        if (!colorConfig_.empty() && !fs::exists(colorConfig_, ec))
            throw InputError(colorConfig_, "", "missing (--colorconfig)");
        auto config = std::make_unique<OIIO::ColorConfig>(colorConfig_);
        // Without a file and without $OCIO the error only says so; the built-in spaces still work.
        const char* env = std::getenv("OCIO");
        const bool named = !colorConfig_.empty() || (env && *env);
        std::string err = config->error() ? config->geterror() : std::string();
        if (named && !err.empty()) {
            std::replace(err.begin(), err.end(), '\n', ' ');
            throw InputError(colorConfig_.empty() ? "$OCIO" : colorConfig_, "", "unreadable colour config: " + err);
        }
        color_->config = std::move(config);
    }
    auto it = color_->processors.find(space);
    if (it == color_->processors.end()) {
        OIIO::ColorProcessorHandle p = color_->config->createColorProcessor(space, "sRGB");
        color_->config->geterror();  // clear: the refusal below says it
        if (!p)
            throw InputError(option, space,
                             "unknown colour space (not convertible to sRGB with " +
                                 (colorConfig_.empty() ? std::string("$OCIO or OpenImageIO's built-in spaces")
                                                       : "the colour config " + colorConfig_) +
                                 ")");
        it = color_->processors.emplace(space, p).first;
    }
    return it->second.get();
}

void PlateSequence::checkColorSpace(const std::string& option) const {
    const std::string space = resolveColorSpace(colorSpace_, framePath(first_));
    if (space != "sRGB" && space != "srgb") processorFor(space, option);
}

cv::Size PlateSequence::size() const {
    if (size_.area() > 0) return size_;
    const std::string path = framePath(first_);
    std::error_code ec;
    if (!fs::exists(path, ec)) throw InputError(path, displayLabel(first_), "missing plate (pattern " + pattern_ + ")");
    requireSanePlate(path, displayLabel(first_));
    auto in = OIIO::ImageInput::open(path);
    if (!in) {
        std::string err = OIIO::geterror();
        std::replace(err.begin(), err.end(), '\n', ' ');
        throw InputError(path, displayLabel(first_), "unreadable plate: " + err);
    }
    const OIIO::ImageSpec& spec = in->spec();
    requireSaneSpec(spec, path, displayLabel(first_));
    size_ = cv::Size(spec.full_width, spec.full_height);
    in->close();
    return size_;
}

void requirePlateSize(const PlateSequence& plates, cv::Size expected, const std::string& file, const std::string& where) {
    const cv::Size size = plates.size();
    require(size == expected, file, where,
            "plates are " + std::to_string(size.width) + "x" + std::to_string(size.height) + ", SHOT.json says " +
                std::to_string(expected.width) + "x" + std::to_string(expected.height));
}

void PlateSequence::checkAll() const {
    int lo = 0, hi = 0;
    if (patternFrameRange(pattern_, &lo, &hi))
        require(first_ >= lo && last_ <= hi, pattern_, "frames " + std::to_string(first_) + ".." + std::to_string(last_),
                "outside the pattern's frame range " + std::to_string(lo) + "-" + std::to_string(hi));
    checkColorSpace();
    const cv::Size expected = size();
    for (int f = first_; f <= last_; ++f) {
        const std::string path = framePath(f);
        std::error_code ec;
        if (!fs::exists(path, ec)) throw InputError(path, displayLabel(f), "missing plate (pattern " + pattern_ + ")");
        requireSanePlate(path, displayLabel(f));
        auto in = OIIO::ImageInput::open(path);
        if (!in) {
            std::string err = OIIO::geterror();
            std::replace(err.begin(), err.end(), '\n', ' ');
            throw InputError(path, displayLabel(f), "unreadable plate: " + err);
        }
        const OIIO::ImageSpec& spec = in->spec();
        requireSaneSpec(spec, path, displayLabel(f));
        requireSize({spec.full_width, spec.full_height}, expected, first_, path, displayLabel(f));
    }
}

cv::Mat PlateSequence::readFloat(int frame) const {
    const std::string path = framePath(frame);
    require(frame >= first_ && frame <= last_, path, displayLabel(frame), "is outside the plate range");
    OIIO::ImageBuf buf = readDisplayWindow(path, "plate of pattern " + pattern_, displayLabel(frame),
                                           [&] { requireSanePlate(path, displayLabel(frame)); });
    const OIIO::ImageSpec& spec = buf.spec();
    const cv::Size expected = size();
    requireSize({spec.width, spec.height}, expected, first_, path, displayLabel(frame));
    cv::Mat out(spec.height, spec.width, CV_32FC(spec.nchannels));
    buf.get_pixels(buf.roi(), OIIO::TypeDesc::FLOAT, out.data);
    return out;
}

cv::Mat PlateSequence::readWorking(int frame) const {
    const std::string path = framePath(frame);
    const std::string space = resolveColorSpace(colorSpace_, path);
    const bool isSrgb = space == "sRGB" || space == "srgb";
    if (isSrgb) {
        require(frame >= first_ && frame <= last_, path, displayLabel(frame), "is outside the plate range");
        cv::Mat fast = readWorking8Bit(path, displayLabel(frame), pattern_, size(), first_,
                                       [&] { requireSanePlate(path, displayLabel(frame)); });
        if (!fast.empty()) return fast;
    }
    cv::Mat plate = readFloat(frame);
    const int n = plate.channels();
    // Grey (1-2 channels) is replicated; alpha and any extra channels are dropped (premultiplied: over black).
    cv::Mat rgb;
    if (n >= 3) {
        std::vector<cv::Mat> ch;
        cv::split(plate, ch);
        cv::merge(std::vector<cv::Mat>{ch[0], ch[1], ch[2]}, rgb);
    } else {
        cv::Mat grey;
        cv::extractChannel(plate, grey, 0);
        cv::merge(std::vector<cv::Mat>{grey, grey, grey}, rgb);
    }
    if (!isSrgb) {
        OIIO::ImageSpec spec(rgb.cols, rgb.rows, 3, OIIO::TypeDesc::FLOAT);
        OIIO::ImageBuf src(spec, rgb.data);
        OIIO::ImageBuf dst;
        const auto* processor = static_cast<const OIIO::ColorProcessor*>(processorFor(space, "--plate-colorspace"));
        if (!OIIO::ImageBufAlgo::colorconvert(dst, src, processor, true))
            throw InputError(path, displayLabel(frame), "cannot convert colour space '" + space + "' to sRGB: " + dst.geterror());
        cv::Mat converted(rgb.rows, rgb.cols, CV_32FC3);
        dst.get_pixels(dst.roi(), OIIO::TypeDesc::FLOAT, converted.data);
        rgb = converted;
    }
    cv::Mat bgr8;
    rgb.convertTo(bgr8, CV_8UC3, 255.0);  // saturates: out-of-range scene values clip
    cv::cvtColor(bgr8, bgr8, cv::COLOR_RGB2BGR);
    return bgr8;
}

void writeImageAtomic(const std::string& path, const cv::Mat& image, const ImageMetadata& metadata,
                      const std::vector<std::string>& channelNames) {
    CV_Assert(!image.empty() && image.isContinuous());
    OIIO::TypeDesc type;
    switch (image.depth()) {
        case CV_8U: type = OIIO::TypeDesc::UINT8; break;
        case CV_16U: type = OIIO::TypeDesc::UINT16; break;
        case CV_16F: type = OIIO::TypeDesc::HALF; break;
        case CV_32F: type = OIIO::TypeDesc::FLOAT; break;
        default: throw std::invalid_argument("writeImageAtomic: unsupported depth for " + path);
    }
    // OpenCV colour order to file order, into a new buffer (never in place: the caller's image is const);
    // named channels are written as given.
    cv::Mat pixels;
    if (channelNames.empty() && image.channels() == 3)
        cv::cvtColor(image, pixels, cv::COLOR_BGR2RGB);
    else if (channelNames.empty() && image.channels() == 4)
        cv::cvtColor(image, pixels, cv::COLOR_BGRA2RGBA);
    else
        pixels = image;
    OIIO::ImageSpec spec(image.cols, image.rows, image.channels(), type);
    if (!channelNames.empty()) {
        CV_Assert(static_cast<int>(channelNames.size()) == image.channels());
        spec.channelnames = channelNames;
        spec.alpha_channel = -1;
        for (int c = 0; c < image.channels(); ++c)
            if (channelNames[c] == "A") spec.alpha_channel = c;
    }
    // OpenImageIO stamps files with the current time unless DateTime is set; re-runs must be byte-identical.
    spec.attribute("DateTime", "");
    for (const auto& kv : metadata) spec.attribute(kv.first, kv.second);

    // Keep the extension last: OpenImageIO picks the format from it.
    const std::string temp = tempPathFor(path, true);
    auto out = OIIO::ImageOutput::create(temp);
    if (!out) throw std::runtime_error("no image writer for " + path + ": " + OIIO::geterror());
    bool ok = out->open(temp, spec) && out->write_image(type, pixels.data) && out->close();
    if (!ok) {
        std::string err = out->geterror();
        std::replace(err.begin(), err.end(), '\n', ' ');
        std::error_code ec;
        fs::remove(temp, ec);
        throw std::runtime_error("cannot write " + path + ": " + err);
    }
    commitTempFile(temp, path);
}

cv::Mat readImageFloat(const std::string& path, std::vector<std::string>* channelNames, ImageMetadata* metadata) {
    OIIO::ImageBuf buf = readDisplayWindow(path, "image", "");
    const OIIO::ImageSpec& spec = buf.spec();
    cv::Mat out(spec.height, spec.width, CV_32FC(spec.nchannels));
    buf.get_pixels(buf.roi(), OIIO::TypeDesc::FLOAT, out.data);
    if (channelNames) *channelNames = spec.channelnames;
    if (metadata) {
        metadata->clear();
        for (const auto& p : spec.extra_attribs)
            if (p.type() == OIIO::TypeDesc::STRING) (*metadata)[p.name().string()] = p.get_string();
    }
    return out;
}

}  // namespace ccap
}  // namespace cv
