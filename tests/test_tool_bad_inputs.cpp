// The bad-input corpus (tests/bad/cases.txt): every case must be refused with its exit status and
// a one-line message matching its pattern, and must neither create nor change any file.
//
// A tiny synthetic shot is made once (ccap-synth, then every stage with every output in place);
// each case runs in a fresh copy of it, after its setup steps have damaged one input.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <regex>
#include <set>
#include <sstream>

#include <sys/wait.h>

#include <OpenImageIO/imageio.h>
#include <nlohmann/json.hpp>

#include "support.hpp"

namespace fs = std::filesystem;
using namespace ccap_test;

namespace {

const std::string kCorpusDir = std::string(CCAP_SOURCE_DIR) + "/tests/bad";

std::string shellQuote(const std::string& s) {
    std::string out = "'";
    for (char c : s) out += c == '\'' ? std::string("'\\''") : std::string(1, c);
    return out + "'";
}

// Runs a shell command line in @p dir; returns the exit status (-1 for a signal) and stderr.
int runIn(const std::string& dir, const std::string& commandLine, std::string& err) {
    const std::string errFile = dir + "/../" + fs::path(dir).filename().string() + ".stderr";
    const std::string cmd = "cd " + shellQuote(dir) + " && " + commandLine + " >/dev/null 2>" + shellQuote(errFile) +
                            " </dev/null";
    const int raw = std::system(cmd.c_str());
    err = readFile(errFile);
    fs::remove(errFile);
    if (WIFSIGNALED(raw)) return -1;
    return WIFEXITED(raw) ? WEXITSTATUS(raw) : -1;
}

std::string tool(const std::string& name) { return shellQuote(std::string(CCAP_TOOLS_DIR) + "/" + name); }

// Words of a manifest line: blanks separate, "..." groups (inside: \n, \xHH, \" and \\), # starts a comment.
std::vector<std::string> splitWords(const std::string& line) {
    std::vector<std::string> out;
    size_t i = 0;
    while (i < line.size()) {
        while (i < line.size() && std::isspace(static_cast<unsigned char>(line[i]))) ++i;
        if (i >= line.size() || line[i] == '#') break;
        std::string w;
        if (line[i] == '"') {
            for (++i; i < line.size() && line[i] != '"'; ++i) {
                if (line[i] != '\\' || i + 1 >= line.size()) {
                    w += line[i];
                    continue;
                }
                const char e = line[++i];
                if (e == 'n') w += '\n';
                else if (e == 'x' && i + 2 < line.size()) {
                    w += static_cast<char>(std::stoi(line.substr(i + 1, 2), nullptr, 16));
                    i += 2;
                } else if (e == '"' || e == '\\') {
                    w += e;
                } else {
                    w += '\\';  // a regex escape such as \( stays as written
                    w += e;
                }
            }
            ++i;
        } else {
            while (i < line.size() && !std::isspace(static_cast<unsigned char>(line[i]))) w += line[i++];
        }
        out.push_back(w);
    }
    return out;
}

struct Case {
    std::string name;
    int line = 0;
    std::vector<std::vector<std::string>> setup;
    std::vector<std::string> run;
    int status = -1;
    std::string pattern;
};

std::vector<Case> readManifest(const std::string& path) {
    std::ifstream in(path);
    std::vector<Case> cases;
    std::string line;
    int n = 0;
    while (std::getline(in, line)) {
        ++n;
        const auto w = splitWords(line);
        if (w.empty()) continue;
        if (w[0] == "case") {
            cases.push_back(Case{});
            cases.back().name = w.at(1);
            cases.back().line = n;
        } else if (cases.empty()) {
            ADD_FAILURE() << path << ":" << n << ": '" << w[0] << "' before any case";
        } else if (w[0] == "run") {
            cases.back().run.assign(w.begin() + 1, w.end());
        } else if (w[0] == "expect") {
            cases.back().status = std::stoi(w.at(1));
            cases.back().pattern = w.at(2);
        } else {
            cases.back().setup.push_back(w);
        }
    }
    return cases;
}

// Content hash of every file (and link target) under @p dir, by relative path.
std::map<std::string, std::string> snapshot(const std::string& dir) {
    std::map<std::string, std::string> out;
    for (auto it = fs::recursive_directory_iterator(dir); it != fs::recursive_directory_iterator(); ++it) {
        const std::string rel = fs::relative(it->path(), dir).string();
        if (it->is_symlink()) {
            out[rel] = "link:" + fs::read_symlink(it->path()).string();
        } else if (it->is_regular_file()) {
            const std::string bytes = readFile(it->path().string());
            out[rel] = std::to_string(bytes.size()) + ":" + std::to_string(std::hash<std::string>{}(bytes));
        } else if (it->is_directory()) {
            out[rel] = "dir";
        }
    }
    return out;
}

// A PNG whose header claims w x h (the pixels are never there): hostile sizes must be refused on the header.
std::string pngHeader(unsigned w, unsigned h) {
    auto crc = [](const std::string& s) {
        unsigned long c = 0xffffffffUL;
        for (unsigned char b : s) {
            c ^= b;
            for (int k = 0; k < 8; ++k) c = (c >> 1) ^ (0xedb88320UL & (0UL - (c & 1)));
        }
        return c ^ 0xffffffffUL;
    };
    auto be32 = [](unsigned long v) {
        std::string s(4, '\0');
        for (int i = 0; i < 4; ++i) s[size_t(i)] = static_cast<char>((v >> (24 - 8 * i)) & 0xff);
        return s;
    };
    auto chunk = [&](const std::string& type, const std::string& data) {
        return be32(data.size()) + type + data + be32(crc(type + data));
    };
    const std::string ihdr = be32(w) + be32(h) + std::string("\x08\x02\x00\x00\x00", 5);
    return std::string("\x89PNG\r\n\x1a\n", 8) + chunk("IHDR", ihdr) + chunk("IDAT", std::string("\x78\x9c\x03\x00\x00\x00\x00\x01", 8)) +
           chunk("IEND", "");
}

void writeExr(const std::string& path, int w, int h, const std::string& channel, float value) {
    OIIO::ImageSpec spec(w, h, 1, OIIO::TypeDesc::FLOAT);
    spec.channelnames = {channel};
    std::vector<float> pixels(size_t(w) * size_t(h), 0.0f);
    pixels[size_t(h / 2) * size_t(w) + size_t(w / 2)] = value;
    auto out = OIIO::ImageOutput::create(path);
    ASSERT_TRUE(out && out->open(path, spec) && out->write_image(OIIO::TypeDesc::FLOAT, pixels.data()) && out->close())
        << path;
}

nlohmann::ordered_json::json_pointer pointerOf(const std::string& p) { return nlohmann::ordered_json::json_pointer(p); }

// Applies one setup step in the case folder; a step that does not apply fails the case (a stale corpus).
void applyStep(const std::string& dir, const std::vector<std::string>& w, const std::string& where) {
    const std::string& op = w.at(0);
    auto file = [&](size_t i) { return dir + "/" + w.at(i); };
    // The case folder is a tree of hard links to the base shot: a step that changes a file first
    // gives the case its own copy, so that the base stays intact.
    if (op != "symlink" && op != "hardlink" && op != "mkdir" && op != "remove" && op != "copy") {
        const std::string target = file(1);
        std::error_code ec;
        if (fs::is_regular_file(target, ec)) {
            const std::string bytes = readFile(target);
            fs::remove(target);
            writeFile(target, bytes);
        }
    }
    if (op == "copy") fs::remove(file(2));
    if (op == "replace" || op == "replace-all") {
        std::string text = readFile(file(1));
        const size_t at = text.find(w.at(2));
        ASSERT_NE(at, std::string::npos) << where << ": '" << w.at(2) << "' not in " << w.at(1);
        if (op == "replace") {
            text.replace(at, w.at(2).size(), w.at(3));
        } else {
            for (size_t p = at; p != std::string::npos; p = text.find(w.at(2), p + w.at(3).size()))
                text.replace(p, w.at(2).size(), w.at(3));
        }
        writeFile(file(1), text);
    } else if (op == "json-set" || op == "json-remove") {
        auto doc = nlohmann::ordered_json::parse(readFile(file(1)));
        const auto ptr = pointerOf(w.at(2));
        ASSERT_TRUE(op == "json-set" || doc.contains(ptr)) << where << ": no " << w.at(2) << " in " << w.at(1);
        if (op == "json-set") {
            doc[ptr] = nlohmann::ordered_json::parse(w.at(3));
        } else {
            auto& parent = doc[ptr.parent_pointer()];
            if (parent.is_array()) parent.erase(size_t(std::stoul(ptr.back())));
            else parent.erase(ptr.back());
        }
        writeFile(file(1), doc.dump(1) + "\n");
    } else if (op == "write") {
        writeFile(file(1), w.at(2));
    } else if (op == "copy") {
        const std::string src = w.at(1).rfind("@bad/", 0) == 0 ? kCorpusDir + "/files/" + w.at(1).substr(5) : file(1);
        fs::copy_file(src, file(2), fs::copy_options::overwrite_existing);
    } else if (op == "remove") {
        fs::remove_all(file(1));
    } else if (op == "mkdir") {
        fs::create_directories(file(1));
    } else if (op == "truncate") {
        fs::resize_file(file(1), std::stoull(w.at(2)));
    } else if (op == "symlink") {
        fs::create_symlink(w.at(1), file(2));
    } else if (op == "hardlink") {
        fs::create_hard_link(file(1), file(2));
    } else if (op == "png-header") {
        writeFile(file(1), pngHeader(unsigned(std::stoul(w.at(2))), unsigned(std::stoul(w.at(3)))));
    } else if (op == "exr") {
        writeExr(file(1), std::stoi(w.at(2)), std::stoi(w.at(3)), w.at(4), std::stof(w.at(5)));
    } else {
        FAIL() << where << ": unknown setup step '" << op << "'";
    }
}

// The base shot, made once per test run: plates, rig, and every stage's outputs.
class BadInputs : public ::testing::Test {
protected:
    static void SetUpTestSuite() {
        base_ = new ScratchDir("bad_inputs_base");
        const std::string b = base_->path();
        std::string err;
        auto stage = [&](const std::string& cmd) {
            const int st = runIn(b, cmd, err);
            ASSERT_EQ(st, 0) << cmd << "\n" << err;
        };
        stage(tool("ccap-synth") + " -q -o . --width 320 --height 180 --frames 7 --keys 1001,1004,1007");
        stage(tool("ccap-label") + " -q rig.json -o shot.json --overlay labels");
        stage(tool("ccap-pretrack") + " -q shot.json -o centers.json --fields fields");
        writeFile(b + "/pins.json", R"({"ccap": "pins", "version": 1, "pins": [{"frame": 1002, "point": 3, "xy": [150.5, 90.25]}]})");
        stage(tool("ccap-solve") + " -q shot.json --centers centers.json --fields fields -o solved.json");
        stage(tool("ccap-snap") + " -q solved.json -o snapped.json --mattes mattes --svg svg");
    }
    static void TearDownTestSuite() {
        delete base_;
        base_ = nullptr;
    }
    static ScratchDir* base_;
};
ScratchDir* BadInputs::base_ = nullptr;

TEST_F(BadInputs, CorpusRefusedCleanlyAndNothingChanged) {
    ASSERT_TRUE(base_);
    const std::vector<Case> cases = readManifest(kCorpusDir + "/cases.txt");
    ASSERT_GE(cases.size(), 80u);
    ScratchDir work("bad_inputs_cases");
    int passed = 0;
    std::set<std::string> names;
    for (const Case& c : cases) {
        const std::string where = "tests/bad/cases.txt:" + std::to_string(c.line) + " (" + c.name + ")";
        EXPECT_TRUE(names.insert(c.name).second) << where << ": case name used twice";
        ASSERT_FALSE(c.run.empty()) << where << ": no run line";
        ASSERT_GE(c.status, 0) << where << ": no expect line";
        const std::string dir = work / c.name;
        // Hard links: the tools replace files by rename, never in place, so the base is shared safely
        // (a tool that wrote in place would show up as a changed hash here).
        fs::copy(base_->path(), dir, fs::copy_options::recursive | fs::copy_options::create_hard_links);
        const auto* result = ::testing::UnitTest::GetInstance()->current_test_info()->result();
        const int failuresBefore = result->total_part_count();
        for (const auto& step : c.setup) applyStep(dir, step, where);
        if (result->total_part_count() != failuresBefore) continue;  // a step did not apply: reported
        const auto before = snapshot(dir);
        std::string cmd = tool(c.run.at(0));
        for (size_t i = 1; i < c.run.size(); ++i) cmd += " " + shellQuote(c.run[i]);
        std::string err;
        const int status = runIn(dir, cmd, err);
        const auto after = snapshot(dir);
        bool ok = true;
        if (status != c.status) {
            ADD_FAILURE() << where << ": exit " << status << ", expected " << c.status << "; stderr: " << err;
            ok = false;
        }
        const bool oneLine = !err.empty() && err.back() == '\n' && std::count(err.begin(), err.end(), '\n') == 1;
        if (!oneLine) {
            ADD_FAILURE() << where << ": stderr is not exactly one line: [" << err << "]";
            ok = false;
        }
        if (!std::regex_search(err, std::regex(c.pattern))) {
            ADD_FAILURE() << where << ": stderr [" << err << "] does not match /" << c.pattern << "/";
            ok = false;
        }
        const std::map<std::string, std::string>& expected = before;
        if (after != expected) {
            std::string diff;
            for (const auto& kv : after)
                if (!expected.count(kv.first) || expected.at(kv.first) != kv.second) diff += " +" + kv.first;
            for (const auto& kv : expected)
                if (!after.count(kv.first)) diff += " -" + kv.first;
            ADD_FAILURE() << where << ": files created, changed or removed:" << diff;
            ok = false;
        }
        if (ok) {
            ++passed;
            fs::remove_all(dir);
        }
    }
    std::cout << "bad-input corpus: " << passed << "/" << cases.size() << " cases passed\n";
}

}  // namespace

namespace {

// Not bad input, but what the hardening promised beside the corpus: any -j is quiet and safe, and the
// outputs hold no absolute paths.
TEST_F(BadInputs, AnyThreadCountRunsQuietlyAndIsClampedToTheCores) {
    ASSERT_TRUE(base_);
    ScratchDir work("bad_inputs_threads");
    const std::string dir = work / "shot";
    fs::copy(base_->path(), dir, fs::copy_options::recursive);
    std::string err;
    for (const std::string j : {"3", "100000"}) {
        EXPECT_EQ(runIn(dir, tool("ccap-label") + " -q -j " + j + " rig.json -o shot.json", err), 0) << err;
        EXPECT_EQ(err, "") << "-j " << j;
        EXPECT_EQ(runIn(dir, tool("ccap-snap") + " -q -j " + j + " solved.json -o snapped.json --mattes mattes", err), 0) << err;
        EXPECT_EQ(err, "") << "-j " << j;
    }
    EXPECT_EQ(runIn(dir, tool("ccap-label") + " -j 100000 rig.json -o shot.json", err), 0) << err;
    EXPECT_NE(err.find("ccap-label: -j 100000: this machine has"), std::string::npos) << err;
}

TEST_F(BadInputs, ImageHeadersHoldPathsRelativeToTheirFolder) {
    ASSERT_TRUE(base_);
    for (const std::string file : {"fields/distance.1003.exr", "mattes/matte.1003.exr"}) {
        auto in = OIIO::ImageInput::open(base_->path() + "/" + file);
        ASSERT_TRUE(in) << file;
        for (const auto& p : in->spec().extra_attribs) {
            if (p.type() != OIIO::TypeDesc::STRING) continue;
            EXPECT_EQ(p.get_string().find(base_->path()), std::string::npos) << file << " " << p.name() << " = " << p.get_string();
        }
    }
    auto field = OIIO::ImageInput::open(base_->path() + "/fields/distance.1003.exr");
    EXPECT_EQ(field->spec().get_string_attribute("ccap:plate"), "../plates/shot.1003.png");
    auto matte = OIIO::ImageInput::open(base_->path() + "/mattes/matte.1003.exr");
    EXPECT_EQ(matte->spec().get_string_attribute("ccap:source"), "../snapped.json");
}

}  // namespace
