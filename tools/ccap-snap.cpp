#include <cstdio>
int main() { std::fputs("ccap-snap: not written yet\n", stderr); return 1; }
