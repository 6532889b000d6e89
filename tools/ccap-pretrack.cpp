#include <cstdio>
int main() { std::fputs("ccap-pretrack: not written yet\n", stderr); return 1; }
