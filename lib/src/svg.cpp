// SVG reading (a small XML reader, shapes, paths, transforms), rig import, and SVG writing.
#include <opencv2/ccap/svg.hpp>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <fstream>
#include <map>
#include <set>
#include <sstream>

#include <opencv2/ccap/error.hpp>
#include <opencv2/ccap/files.hpp>
#include <opencv2/ccap/render.hpp>

namespace cv {
namespace ccap {

namespace {

// SVG affine x' = a x + c y + e, y' = b x + d y + f.
struct Affine {
    double a = 1, b = 0, c = 0, d = 1, e = 0, f = 0;
    Affine operator*(const Affine& o) const {  // this applied after o
        return {a * o.a + c * o.b, b * o.a + d * o.b, a * o.c + c * o.d, b * o.c + d * o.d, a * o.e + c * o.f + e,
                b * o.e + d * o.f + f};
    }
    cv::Point2d apply(cv::Point2d p) const { return {a * p.x + c * p.y + e, b * p.x + d * p.y + f}; }
};

// ---- minimal XML ----------------------------------------------------------------------------

struct Element {
    std::string name;
    std::map<std::string, std::string> attrs;
    std::vector<Element> children;
    int line = 0;
};

class XmlReader {
public:
    XmlReader(const std::string& text, const std::string& file) : s_(text), file_(file) {}

    Element parseDocument() {
        Element root;
        bool haveRoot = false;
        while (true) {
            skipMisc();
            if (pos_ >= s_.size()) break;
            if (s_[pos_] != '<') fail("text outside the root element");
            if (haveRoot) fail("more than one root element");
            root = parseElement();
            haveRoot = true;
        }
        if (!haveRoot) fail("no root element");
        return root;
    }

private:
    [[noreturn]] void fail(const std::string& msg) const {
        throw InputError(file_, "line " + std::to_string(lineAt(pos_)), msg);
    }
    int lineAt(size_t p) const {
        return 1 + static_cast<int>(std::count(s_.begin(), s_.begin() + static_cast<long>(std::min(p, s_.size())), '\n'));
    }
    bool startsWith(const char* lit) const { return s_.compare(pos_, std::char_traits<char>::length(lit), lit) == 0; }
    void skipTo(const char* end) {
        const size_t e = s_.find(end, pos_);
        if (e == std::string::npos) fail(std::string("unterminated construct, '") + end + "' expected");
        pos_ = e + std::char_traits<char>::length(end);
    }
    void skipSpace() {
        while (pos_ < s_.size() && std::isspace(static_cast<unsigned char>(s_[pos_]))) ++pos_;
    }
    // Comments, processing instructions, doctype and whitespace between elements.
    void skipMisc() {
        while (true) {
            skipSpace();
            if (startsWith("<!--")) skipTo("-->");
            else if (startsWith("<?")) skipTo("?>");
            else if (startsWith("<!DOCTYPE") || startsWith("<!doctype")) skipDoctype();
            else return;
        }
    }
    void skipDoctype() {
        int depth = 0;
        for (; pos_ < s_.size(); ++pos_) {
            if (s_[pos_] == '[') ++depth;
            else if (s_[pos_] == ']') --depth;
            else if (s_[pos_] == '>' && depth <= 0) {
                ++pos_;
                return;
            }
        }
        fail("unterminated doctype");
    }
    std::string parseName() {
        const size_t start = pos_;
        while (pos_ < s_.size()) {
            const char ch = s_[pos_];
            if (std::isspace(static_cast<unsigned char>(ch)) || ch == '=' || ch == '>' || ch == '/' || ch == '<') break;
            ++pos_;
        }
        if (pos_ == start) fail("name expected");
        return s_.substr(start, pos_ - start);
    }
    std::string decode(const std::string& raw) const {
        std::string out;
        for (size_t i = 0; i < raw.size(); ++i) {
            if (raw[i] != '&') {
                out += raw[i];
                continue;
            }
            const size_t semi = raw.find(';', i);
            if (semi == std::string::npos) {
                out += raw[i];
                continue;
            }
            const std::string ent = raw.substr(i + 1, semi - i - 1);
            if (ent == "amp") out += '&';
            else if (ent == "lt") out += '<';
            else if (ent == "gt") out += '>';
            else if (ent == "quot") out += '"';
            else if (ent == "apos") out += '\'';
            else if (!ent.empty() && ent[0] == '#') {
                unsigned long code = 0;
                try {
                    code = ent.size() > 1 && (ent[1] == 'x' || ent[1] == 'X') ? std::stoul(ent.substr(2), nullptr, 16)
                                                                              : std::stoul(ent.substr(1));
                } catch (const std::exception&) {
                    out += raw.substr(i, semi - i + 1);
                    i = semi;
                    continue;
                }
                // UTF-8 encode.
                if (code < 0x80) out += static_cast<char>(code);
                else if (code < 0x800) {
                    out += static_cast<char>(0xC0 | (code >> 6));
                    out += static_cast<char>(0x80 | (code & 0x3F));
                } else if (code < 0x10000) {
                    out += static_cast<char>(0xE0 | (code >> 12));
                    out += static_cast<char>(0x80 | ((code >> 6) & 0x3F));
                    out += static_cast<char>(0x80 | (code & 0x3F));
                } else {
                    out += static_cast<char>(0xF0 | (code >> 18));
                    out += static_cast<char>(0x80 | ((code >> 12) & 0x3F));
                    out += static_cast<char>(0x80 | ((code >> 6) & 0x3F));
                    out += static_cast<char>(0x80 | (code & 0x3F));
                }
            } else {
                out += raw.substr(i, semi - i + 1);  // unknown entity: keep as written
            }
            i = semi;
        }
        return out;
    }
    // Elements nest at most this deep: the reader (and collect) recurse per level, so a hostile
    // file of nested <g> would otherwise overflow the stack.
    static constexpr int kMaxDepth = 256;

    Element parseElement(int depth = 1) {
        Element el;
        el.line = lineAt(pos_);
        if (depth > kMaxDepth) fail("elements nested deeper than " + std::to_string(kMaxDepth) + " levels");
        ++pos_;  // '<'
        el.name = parseName();
        while (true) {
            skipSpace();
            if (pos_ >= s_.size()) fail("unterminated tag <" + el.name + ">");
            if (s_[pos_] == '/') {
                if (pos_ + 1 >= s_.size() || s_[pos_ + 1] != '>') fail("'>' expected");
                pos_ += 2;
                return el;
            }
            if (s_[pos_] == '>') {
                ++pos_;
                break;
            }
            const std::string key = parseName();
            skipSpace();
            if (pos_ >= s_.size() || s_[pos_] != '=') fail("'=' expected after attribute " + key);
            ++pos_;
            skipSpace();
            if (pos_ >= s_.size() || (s_[pos_] != '"' && s_[pos_] != '\'')) fail("quoted value expected for " + key);
            const char q = s_[pos_++];
            const size_t end = s_.find(q, pos_);
            if (end == std::string::npos) fail("unterminated value of " + key);
            el.attrs[key] = decode(s_.substr(pos_, end - pos_));
            pos_ = end + 1;
        }
        // Content: children, text (ignored), comments, CDATA, until the end tag.
        while (true) {
            if (pos_ >= s_.size()) fail("<" + el.name + "> is not closed");
            if (s_[pos_] != '<') {
                ++pos_;
                continue;
            }
            if (startsWith("<!--")) skipTo("-->");
            else if (startsWith("<![CDATA[")) skipTo("]]>");
            else if (startsWith("<?")) skipTo("?>");
            else if (startsWith("</")) {
                pos_ += 2;
                const std::string name = parseName();
                if (name != el.name) fail("</" + name + "> closes <" + el.name + ">");
                skipSpace();
                if (pos_ >= s_.size() || s_[pos_] != '>') fail("'>' expected");
                ++pos_;
                return el;
            } else {
                el.children.push_back(parseElement(depth + 1));
            }
        }
    }

    const std::string& s_;
    std::string file_;
    size_t pos_ = 0;
};

// ---- numbers, transforms, paths -------------------------------------------------------------

class NumberScanner {
public:
    explicit NumberScanner(const std::string& s) : s_(s) {}
    void skipSep() {
        while (i_ < s_.size() && (std::isspace(static_cast<unsigned char>(s_[i_])) || s_[i_] == ',')) ++i_;
    }
    bool atNumber() {
        skipSep();
        if (i_ >= s_.size()) return false;
        const char c = s_[i_];
        return std::isdigit(static_cast<unsigned char>(c)) || c == '-' || c == '+' || c == '.';
    }
    bool number(double& v) {
        if (!atNumber()) return false;
        size_t j = i_;
        if (s_[j] == '+' || s_[j] == '-') ++j;
        bool dot = false, digits = false;
        while (j < s_.size() && (std::isdigit(static_cast<unsigned char>(s_[j])) || (s_[j] == '.' && !dot))) {
            if (s_[j] == '.') dot = true;
            else digits = true;
            ++j;
        }
        if (!digits) return false;
        if (j < s_.size() && (s_[j] == 'e' || s_[j] == 'E')) {
            size_t k = j + 1;
            if (k < s_.size() && (s_[k] == '+' || s_[k] == '-')) ++k;
            if (k < s_.size() && std::isdigit(static_cast<unsigned char>(s_[k]))) {
                while (k < s_.size() && std::isdigit(static_cast<unsigned char>(s_[k]))) ++k;
                j = k;
            }
        }
        const char* first = s_.data() + i_ + (s_[i_] == '+' ? 1 : 0);
        const auto res = std::from_chars(first, s_.data() + j, v);
        if (res.ec != std::errc()) return false;
        i_ = j;
        return true;
    }
    // Arc flags may be written without separators ("a1 1 0 01 5 5").
    bool flag(double& v) {
        skipSep();
        if (i_ < s_.size() && (s_[i_] == '0' || s_[i_] == '1')) {
            v = s_[i_++] == '1' ? 1 : 0;
            return true;
        }
        return false;
    }
    bool atEnd() {
        skipSep();
        return i_ >= s_.size();
    }
    char peek() {
        skipSep();
        return i_ < s_.size() ? s_[i_] : '\0';
    }
    char take() { return s_[i_++]; }
    size_t pos() const { return i_; }

private:
    const std::string& s_;
    size_t i_ = 0;
};

Affine parseTransform(const std::string& t, const std::string& file, int line) {
    Affine m;
    size_t i = 0;
    auto bad = [&](const std::string& msg) {
        throw InputError(file, "line " + std::to_string(line), "transform '" + t + "': " + msg);
    };
    while (true) {
        while (i < t.size() && (std::isspace(static_cast<unsigned char>(t[i])) || t[i] == ',')) ++i;
        if (i >= t.size()) break;
        const size_t open = t.find('(', i), close = t.find(')', i);
        if (open == std::string::npos || close == std::string::npos || close < open) bad("malformed");
        std::string name = t.substr(i, open - i);
        while (!name.empty() && std::isspace(static_cast<unsigned char>(name.back()))) name.pop_back();
        const std::string args = t.substr(open + 1, close - open - 1);
        NumberScanner sc(args);
        std::vector<double> v;
        double x = 0;
        while (sc.number(x)) v.push_back(x);
        if (!sc.atEnd()) bad("bad number in " + name);
        Affine n;
        const size_t k = v.size();
        if (name == "matrix") {
            if (k != 6) bad("matrix needs 6 numbers");
            n = {v[0], v[1], v[2], v[3], v[4], v[5]};
        } else if (name == "translate") {
            if (k != 1 && k != 2) bad("translate needs 1 or 2 numbers");
            n.e = v[0];
            n.f = k == 2 ? v[1] : 0;
        } else if (name == "scale") {
            if (k != 1 && k != 2) bad("scale needs 1 or 2 numbers");
            n.a = v[0];
            n.d = k == 2 ? v[1] : v[0];
        } else if (name == "rotate") {
            if (k != 1 && k != 3) bad("rotate needs 1 or 3 numbers");
            const double r = v[0] * CV_PI / 180, cs = std::cos(r), sn = std::sin(r);
            n = {cs, sn, -sn, cs, 0, 0};
            if (k == 3) n = Affine{1, 0, 0, 1, v[1], v[2]} * n * Affine{1, 0, 0, 1, -v[1], -v[2]};
        } else if (name == "skewX") {
            if (k != 1) bad("skewX needs 1 number");
            n.c = std::tan(v[0] * CV_PI / 180);
        } else if (name == "skewY") {
            if (k != 1) bad("skewY needs 1 number");
            n.b = std::tan(v[0] * CV_PI / 180);
        } else {
            bad("unknown transform '" + name + "'");
        }
        m = m * n;
        i = close + 1;
    }
    return m;
}

std::vector<cv::Point2d> parsePoints(const std::string& s, const std::string& file, int line) {
    NumberScanner sc(s);
    std::vector<double> v;
    double x = 0;
    while (sc.number(x)) v.push_back(x);
    if (!sc.atEnd() || v.size() % 2 != 0)
        throw InputError(file, "line " + std::to_string(line), "points: an even list of numbers expected");
    std::vector<cv::Point2d> pts;
    for (size_t i = 0; i + 1 < v.size(); i += 2) pts.emplace_back(v[i], v[i + 1]);
    return pts;
}

std::vector<cv::Point2d> parsePathData(const std::string& d, const std::string& file, int line, const std::string& id) {
    auto bad = [&](const std::string& msg) {
        throw InputError(file, "line " + std::to_string(line), "path '" + id + "': " + msg);
    };
    NumberScanner sc(d);
    std::vector<cv::Point2d> pts;
    cv::Point2d cur(0, 0), start(0, 0);
    char cmd = 0;
    int subpaths = 0;
    bool closed = false;
    auto need = [&](double& v) {
        if (!sc.number(v)) bad(std::string("number expected after '") + cmd + "'");
    };
    while (!sc.atEnd()) {
        const char c = sc.peek();
        if (std::isalpha(static_cast<unsigned char>(c))) {
            cmd = sc.take();
        } else if (cmd == 0) {
            bad("path data must start with a command");
        } else if (cmd == 'Z' || cmd == 'z') {
            bad("numbers after 'Z'");
        }
        const bool rel = std::islower(static_cast<unsigned char>(cmd)) != 0;
        const char up = static_cast<char>(std::toupper(static_cast<unsigned char>(cmd)));
        const cv::Point2d base = rel ? cur : cv::Point2d(0, 0);
        double x = 0, y = 0, t = 0;
        switch (up) {
            case 'M': {
                need(x);
                need(y);
                if (!pts.empty() && (subpaths > 1 || closed || pts.size() > 1)) bad("more than one subpath");
                if (pts.size() == 1) pts.clear();  // a bare moveto before the real start
                cur = base + cv::Point2d(x, y);
                start = cur;
                pts.push_back(cur);
                ++subpaths;
                closed = false;
                cmd = rel ? 'l' : 'L';  // further pairs are lineto
                break;
            }
            case 'L':
            case 'T':
                need(x);
                need(y);
                cur = base + cv::Point2d(x, y);
                pts.push_back(cur);
                break;
            case 'H':
                need(x);
                cur.x = (rel ? cur.x : 0) + x;
                pts.push_back(cur);
                break;
            case 'V':
                need(y);
                cur.y = (rel ? cur.y : 0) + y;
                pts.push_back(cur);
                break;
            case 'C':
                for (int k = 0; k < 2; ++k) {
                    need(t);
                    need(t);
                }
                need(x);
                need(y);
                cur = base + cv::Point2d(x, y);
                pts.push_back(cur);
                break;
            case 'S':
            case 'Q':
                need(t);
                need(t);
                need(x);
                need(y);
                cur = base + cv::Point2d(x, y);
                pts.push_back(cur);
                break;
            case 'A': {
                double rx = 0, ry = 0, rot = 0, large = 0, sweep = 0;
                need(rx);
                need(ry);
                need(rot);
                if (!sc.flag(large) || !sc.flag(sweep)) bad("arc flags expected");
                need(x);
                need(y);
                cur = base + cv::Point2d(x, y);
                pts.push_back(cur);
                break;
            }
            case 'Z':
                cur = start;
                closed = true;
                break;
            default:
                bad(std::string("unknown command '") + cmd + "'");
        }
        if (pts.empty()) bad("drawing before a moveto");
    }
    return pts;
}

std::vector<std::string> splitStyle(const std::string& style) {
    std::vector<std::string> out;
    std::stringstream ss(style);
    std::string item;
    while (std::getline(ss, item, ';')) out.push_back(item);
    return out;
}

bool hidden(const Element& el) {
    auto it = el.attrs.find("display");
    if (it != el.attrs.end() && it->second == "none") return true;
    it = el.attrs.find("style");
    if (it == el.attrs.end()) return false;
    for (auto s : splitStyle(it->second)) {
        s.erase(std::remove_if(s.begin(), s.end(), [](char ch) { return std::isspace(static_cast<unsigned char>(ch)); }),
                s.end());
        if (s == "display:none") return true;
    }
    return false;
}

std::string localName(const std::string& name) {
    const size_t colon = name.find(':');
    return colon == std::string::npos ? name : name.substr(colon + 1);
}

void collect(const Element& el, const Affine& parent, const std::string& file, std::vector<SvgShape>& out) {
    static const std::set<std::string> skipped{"defs", "clipPath", "mask", "symbol", "pattern", "marker", "metadata",
                                               "style", "title", "desc", "image", "text"};
    const std::string name = localName(el.name);
    if (skipped.count(name) || hidden(el)) return;
    Affine m = parent;
    auto tr = el.attrs.find("transform");
    if (tr != el.attrs.end()) m = parent * parseTransform(tr->second, file, el.line);
    const auto attr = [&](const char* k) {
        auto it = el.attrs.find(k);
        return it == el.attrs.end() ? std::string() : it->second;
    };
    std::vector<cv::Point2d> pts;
    bool shape = true;
    const std::string id = attr("id");
    if (name == "polygon" || name == "polyline") {
        pts = parsePoints(attr("points"), file, el.line);
    } else if (name == "path") {
        pts = parsePathData(attr("d"), file, el.line, id);
    } else if (name == "rect") {
        double v[4] = {0, 0, 0, 0};
        const char* keys[4] = {"x", "y", "width", "height"};
        for (int k = 0; k < 4; ++k) {
            const std::string s = attr(keys[k]);
            if (s.empty()) continue;
            NumberScanner sc(s);
            if (!sc.number(v[k]))
                throw InputError(file, "line " + std::to_string(el.line), std::string("rect ") + keys[k] + ": number expected");
        }
        pts = {{v[0], v[1]}, {v[0] + v[2], v[1]}, {v[0] + v[2], v[1] + v[3]}, {v[0], v[1] + v[3]}};
    } else {
        shape = false;
    }
    if (shape) {
        if (pts.size() >= 2 && cv::norm(pts.front() - pts.back()) < 1e-9) pts.pop_back();
        SvgShape s;
        s.id = id;
        s.label = attr("inkscape:label");
        for (const auto& p : pts) {
            const cv::Point2d q = m.apply(p) - cv::Point2d(0.5, 0.5);
            // Within JSON's bounds, so that what is read here can be written to (and read back from) RIG/SHOT.json.
            if (!(std::abs(q.x) <= kMaxJsonNumber && std::abs(q.y) <= kMaxJsonNumber))
                throw InputError(file, "line " + std::to_string(el.line),
                                 "shape '" + id + "' has a vertex beyond +-1e15 or not finite (after its transforms)");
            s.vertices.push_back(q);
        }
        out.push_back(std::move(s));
        return;
    }
    for (const auto& ch : el.children) collect(ch, m, file, out);
}

bool pxLength(const std::string& s, double& v) {
    NumberScanner sc(s);
    if (!sc.number(v)) return false;
    const std::string rest = s.substr(sc.pos());
    return rest.empty() || rest == "px";
}

std::string readWhole(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    if (!in) throw InputError(path, "", "cannot open SVG file");
    std::ostringstream ss;
    ss << in.rdbuf();
    return ss.str();
}

std::string xmlEscape(const std::string& s) {
    std::string out;
    for (char c : s) {
        switch (c) {
            case '&': out += "&amp;"; break;
            case '<': out += "&lt;"; break;
            case '>': out += "&gt;"; break;
            case '"': out += "&quot;"; break;
            case '\'': out += "&apos;"; break;
            default: out += c;
        }
    }
    return out;
}

std::string num(double v) {
    char buf[48];
    std::snprintf(buf, sizeof buf, "%.3f", v);
    std::string s(buf);
    while (!s.empty() && s.back() == '0') s.pop_back();
    if (!s.empty() && s.back() == '.') s.pop_back();
    if (s == "-0") s = "0";
    return s;
}

std::string hexColour(const cv::Scalar& bgr) {
    char buf[16];
    auto ch = [](double v) { return static_cast<int>(std::lround(std::min(255.0, std::max(0.0, v)))); };
    std::snprintf(buf, sizeof buf, "#%02x%02x%02x", ch(bgr[2]), ch(bgr[1]), ch(bgr[0]));
    return buf;
}

}  // namespace

std::vector<SvgShape> parseSvgShapes(const std::string& text, const std::string& file) {
    XmlReader reader(text, file);
    const Element root = reader.parseDocument();
    if (localName(root.name) != "svg") throw InputError(file, "line " + std::to_string(root.line), "root element is not <svg>");
    Affine base;
    auto vb = root.attrs.find("viewBox");
    if (vb != root.attrs.end()) {
        NumberScanner sc(vb->second);
        double v[4];
        for (double& x : v)
            if (!sc.number(x)) throw InputError(file, "viewBox", "four numbers expected");
        double w = 0, h = 0;
        auto wi = root.attrs.find("width"), hi = root.attrs.find("height");
        const bool px = wi != root.attrs.end() && hi != root.attrs.end() && pxLength(wi->second, w) &&
                        pxLength(hi->second, h) && v[2] > 0 && v[3] > 0;
        const double sx = px ? w / v[2] : 1.0, sy = px ? h / v[3] : 1.0;
        base = Affine{sx, 0, 0, sy, -v[0] * sx, -v[1] * sy};
    }
    std::vector<SvgShape> shapes;
    for (const auto& ch : root.children) collect(ch, base, file, shapes);
    return shapes;
}

std::vector<SvgShape> readSvgShapes(const std::string& path) { return parseSvgShapes(readWhole(path), path); }

RigLabels rigFromSvg(const std::vector<std::pair<int, std::string>>& keyFrameSvgs, double mergeTolerance,
                     bool layersFromOrder) {
    require(!keyFrameSvgs.empty(), "", "--from-svg", "no SVG key frames given");
    require(mergeTolerance >= 0, "", "merge tolerance", "must not be negative");
    for (size_t i = 1; i < keyFrameSvgs.size(); ++i)
        require(keyFrameSvgs[i].first > keyFrameSvgs[i - 1].first, keyFrameSvgs[i].second, "",
                "key frames must be given in increasing frame order (frame " + std::to_string(keyFrameSvgs[i].first) +
                    " after " + std::to_string(keyFrameSvgs[i - 1].first) + ")");
    const std::string& firstFile = keyFrameSvgs[0].second;
    std::vector<SvgShape> first;
    for (auto& s : readSvgShapes(firstFile))
        if (!s.id.empty()) first.push_back(std::move(s));
    require(!first.empty(), firstFile, "", "no shape with an id (one closed path or polygon per part, id = part name)");
    require(first.size() <= static_cast<size_t>(kMaxRigParts), firstFile, "",
            std::to_string(first.size()) + " shapes with an id; ccap reads rigs of at most " + std::to_string(kMaxRigParts) + " parts");
    std::set<std::string> ids;
    for (const auto& s : first) {
        require(ids.insert(s.id).second, firstFile, "#" + s.id, "id used by more than one shape");
        require(s.vertices.size() >= 3, firstFile, "#" + s.id,
                "has " + std::to_string(s.vertices.size()) + " vertices; a part needs at least 3");
    }

    // Merge vertices of different parts into shared control points.
    struct Occurrence {
        int part, vertex;
    };
    std::vector<std::vector<Occurrence>> occ;
    std::vector<cv::Point2d> seed;  // position of each point's first occurrence
    std::vector<std::string> names;
    std::vector<Part> parts;
    for (int p = 0; p < static_cast<int>(first.size()); ++p) {
        Part part;
        part.name = first[p].id;
        for (int v = 0; v < static_cast<int>(first[p].vertices.size()); ++v) {
            const cv::Point2d q = first[p].vertices[v];
            int best = -1;
            double bestD = mergeTolerance;
            for (int i = 0; i < static_cast<int>(seed.size()); ++i) {
                if (occ[i][0].part == p) continue;  // never merge within one part
                const double d = cv::norm(seed[i] - q);
                if (d <= bestD) {
                    bestD = d;
                    best = i;
                }
            }
            if (best >= 0) {
                for (const auto& o : occ[best])
                    require(o.part != p, firstFile, "#" + part.name,
                            "vertices " + std::to_string(o.vertex) + " and " + std::to_string(v) +
                                " both merge with point " + names[best] + " (closer than the merge tolerance)");
                occ[best].push_back({p, v});
                part.points.push_back(best);
            } else {
                // Checked while merging: the merge is quadratic in the points, a hostile file must not make it long.
                require(seed.size() < static_cast<size_t>(kMaxRigPoints), firstFile, "#" + part.name,
                        "more than " + std::to_string(kMaxRigPoints) + " points; ccap reads rigs of at most " +
                            std::to_string(kMaxRigPoints));
                part.points.push_back(static_cast<int>(seed.size()));
                seed.push_back(q);
                occ.push_back({{p, v}});
                names.push_back(part.name + "." + std::to_string(v));
            }
        }
        parts.push_back(std::move(part));
    }

    RigLabels labels;
    labels.rig = Rig(names, parts, firstFile);
    labels.path = firstFile;
    for (const auto& [frame, file] : keyFrameSvgs) {
        std::map<std::string, const SvgShape*> byId;
        std::vector<SvgShape> shapes = frame == keyFrameSvgs[0].first ? first : readSvgShapes(file);
        for (const auto& s : shapes)
            if (!s.id.empty()) byId[s.id] = &s;
        Positions xy(seed.size());
        for (int i = 0; i < static_cast<int>(seed.size()); ++i) {
            cv::Point2d sum(0, 0);
            std::vector<cv::Point2d> at;
            for (const auto& o : occ[i]) {
                const std::string& id = parts[o.part].name;
                auto it = byId.find(id);
                require(it != byId.end(), file, "#" + id, "part '" + id + "' of " + firstFile + " is missing");
                const auto& verts = it->second->vertices;
                require(verts.size() == first[o.part].vertices.size(), file, "#" + id,
                        "has " + std::to_string(verts.size()) + " vertices; " + firstFile + " has " +
                            std::to_string(first[o.part].vertices.size()));
                at.push_back(verts[o.vertex]);
                sum += verts[o.vertex];
            }
            const cv::Point2d mean = sum * (1.0 / static_cast<double>(at.size()));
            // Copies of one control point must stay together; blame the one furthest from the first.
            size_t worst = 0;
            for (size_t k = 1; k < at.size(); ++k)
                if (cv::norm(at[k] - at[0]) > cv::norm(at[worst] - at[0])) worst = k;
            const double apart = cv::norm(at[worst] - at[0]);
            if (apart > mergeTolerance + 1e-9) {
                const auto& o = occ[i][worst];
                const auto& o0 = occ[i][0];
                throw InputError(file, "#" + parts[o.part].name,
                                 "vertex " + std::to_string(o.vertex) + " should coincide with vertex " +
                                     std::to_string(o0.vertex) + " of '" + parts[o0.part].name +
                                     "' (one control point) but lies " + cv::format("%.2f", apart) +
                                     " px from it (merge tolerance " + cv::format("%.2f", mergeTolerance) + ")");
            }
            xy[i] = mean;
        }
        labels.rig.validatePositions(xy, file, "key frame " + std::to_string(frame));
        labels.positions[frame] = xy;
        if (layersFromOrder) {
            std::map<std::string, int> rank;
            for (const auto& sh : shapes)
                if (!sh.id.empty()) rank.emplace(sh.id, int(rank.size()));
            std::vector<int> layer;
            for (const auto& part : parts) layer.push_back(rank.at(part.name));
            labels.layers[frame] = layer;
        }
        labels.keys.push_back(frame);
    }
    labels.firstFrame = labels.keys.front();
    labels.lastFrame = labels.keys.back();
    return labels;
}

std::string svgDocument(const std::vector<std::string>& ids, const std::vector<std::vector<cv::Point2d>>& outlines,
                        cv::Size size, const SvgWriteOptions& options) {
    CV_Assert(ids.size() == outlines.size());
    std::ostringstream o;
    const std::string W = std::to_string(size.width), H = std::to_string(size.height);
    o << "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n"
      << "<svg xmlns=\"http://www.w3.org/2000/svg\" xmlns:xlink=\"http://www.w3.org/1999/xlink\"\n"
      << "     xmlns:inkscape=\"http://www.inkscape.org/namespaces/inkscape\"\n"
      << "     xmlns:sodipodi=\"http://sodipodi.sourceforge.net/DTD/sodipodi-0.dtd\"\n"
      << "     width=\"" << W << "\" height=\"" << H << "\" viewBox=\"0 0 " << W << " " << H << "\">\n";
    if (!options.title.empty()) o << "  <title>" << xmlEscape(options.title) << "</title>\n";
    o << "  <!-- ccap: SVG coordinate = ccap pixel-centre coordinate + 0.5 -->\n";
    if (!options.plateHref.empty()) {
        const std::string href = xmlEscape(options.plateHref);
        o << "  <g id=\"plate\" inkscape:groupmode=\"layer\" inkscape:label=\"plate\" sodipodi:insensitive=\"true\">\n"
          << "    <image x=\"0\" y=\"0\" width=\"" << W << "\" height=\"" << H << "\" href=\"" << href
          << "\" xlink:href=\"" << href << "\" preserveAspectRatio=\"none\"/>\n"
          << "  </g>\n";
    }
    o << "  <g id=\"parts\" inkscape:groupmode=\"layer\" inkscape:label=\"parts\">\n";
    for (size_t i = 0; i < ids.size(); ++i) {
        const cv::Scalar c = i < options.colours.size() ? options.colours[i] : partColour(static_cast<int>(i));
        const std::string col = hexColour(c);
        o << "    <path id=\"" << xmlEscape(ids[i]) << "\" inkscape:label=\"" << xmlEscape(ids[i]) << "\" style=\"fill:"
          << col << ";fill-opacity:" << num(options.fillOpacity) << ";stroke:" << col
          << ";stroke-width:" << num(options.strokeWidth) << ";stroke-linejoin:round\" d=\"";
        const auto& pts = outlines[i];
        for (size_t k = 0; k < pts.size(); ++k)
            o << (k == 0 ? "M " : k == 1 ? " L " : " ") << num(pts[k].x + 0.5) << "," << num(pts[k].y + 0.5);
        if (!pts.empty()) o << " Z";
        o << "\"/>\n";
    }
    o << "  </g>\n</svg>\n";
    return o.str();
}

void writeSvgFile(const std::string& path, const std::vector<std::string>& ids,
                  const std::vector<std::vector<cv::Point2d>>& outlines, cv::Size size, const SvgWriteOptions& options) {
    writeFileAtomic(path, svgDocument(ids, outlines, size, options));
}

}  // namespace ccap
}  // namespace cv
