#include <cstdio>
int main() { std::fputs("ccap-label: not written yet\n", stderr); return 1; }
