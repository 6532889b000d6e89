#include <cstdio>
int main() { std::fputs("ccap-solve: not written yet\n", stderr); return 1; }
