// Links against an installed ccap and uses it: builds a rig and reports its segments.
#include <iostream>

#include <opencv2/ccap.hpp>

int main() {
    cv::ccap::Rig rig({"a", "b", "c", "d"}, {{"quad", {0, 1, 2, 3}}, {"tri", {1, 0, 2}}});
    std::cout << rig.segments().size() << "\n";
    return rig.segments().size() == 5 ? 0 : 1;
}
