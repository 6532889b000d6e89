// Updating the committed report with a partial run: its "## " sections replace the same sections of
// the previous report, the others are kept as they were.
#include "bench_core.hpp"

#include <sstream>

namespace ccap_bench {

std::vector<std::pair<std::string, std::string>> reportSections(const std::string& markdown) {
    std::vector<std::pair<std::string, std::string>> out = {{"", ""}};
    std::istringstream in(markdown);
    std::string line;
    while (std::getline(in, line)) {
        if (line.rfind("## ", 0) == 0) out.push_back({line, ""});
        out.back().second += line + "\n";
    }
    return out;
}

namespace {
//! Index of the first of @p order that @p title starts with; order.size() when none.
size_t rank(const std::string& title, const std::vector<std::string>& order) {
    for (size_t i = 0; i < order.size(); ++i)
        if (title.rfind(order[i], 0) == 0) return i;
    return order.size();
}
}  // namespace

std::string mergeReports(const std::string& previous, const std::string& fresh, const std::vector<std::string>& order) {
    const auto old = reportSections(previous), now = reportSections(fresh);
    std::string out = now[0].second;  // this run's preamble
    for (size_t r = 0; r <= order.size(); ++r) {
        // Within one rank this run's sections if it has any, else the previous report's; sections of no
        // known rank come last, the previous report's first.
        std::string mine, theirs;
        for (size_t i = 1; i < now.size(); ++i)
            if (rank(now[i].first, order) == r) mine += now[i].second;
        for (size_t i = 1; i < old.size(); ++i)
            if (rank(old[i].first, order) == r) theirs += old[i].second;
        out += r == order.size() ? theirs + mine : (mine.empty() ? theirs : mine);
    }
    return out;
}

}  // namespace ccap_bench
