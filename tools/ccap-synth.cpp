#include <cstdio>
int main() { std::fputs("ccap-synth: not written yet\n", stderr); return 1; }
