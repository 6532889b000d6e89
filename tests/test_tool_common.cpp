// What the tools set for their own process (tools/tool_common.hpp).
#include <gtest/gtest.h>

#include <cstddef>
#include <cstdlib>

#if defined(__GLIBC__)
#include <malloc.h>
#endif

#include "tool_common.hpp"

namespace {

#if defined(__GLIBC__) && !defined(__SANITIZE_ADDRESS__)
//! A block the compiler cannot drop: touched through a volatile pointer.
void* touchedBlock(size_t bytes) {
    void* p = std::malloc(bytes);
    static_cast<volatile char*>(p)[0] = 1;
    static_cast<volatile char*>(p)[bytes - 1] = 1;
    return p;
}
#endif

}  // namespace

TEST(ToolCommon, LargeFreedBlocksAreKeptForTheNextAllocation) {
#if !defined(__GLIBC__) || defined(__SANITIZE_ADDRESS__)
    GTEST_SKIP() << "glibc's own allocator only (AddressSanitizer replaces it)";
#else
    if (std::getenv("MALLOC_MMAP_THRESHOLD_") || std::getenv("MALLOC_TRIM_THRESHOLD_"))
        GTEST_SKIP() << "the environment sets the allocator";
    constexpr size_t kBlock = size_t(64) << 20;  // over glibc's largest default mmap threshold (32 MiB)
    // glibc's default: the block is a mapping of its own, gone again when freed.
    const size_t mappedBefore = mallinfo2().hblkhd;
    void* p = touchedBlock(kBlock);
    EXPECT_GE(mallinfo2().hblkhd, mappedBefore + kBlock);
    std::free(p);
    EXPECT_EQ(mallinfo2().hblkhd, mappedBefore);

    ccap_tool::keepFreedMemoryForReuse();
    p = touchedBlock(kBlock);
    EXPECT_LT(mallinfo2().hblkhd, mappedBefore + kBlock);  // from the heap now
    std::free(p);
    const size_t heap = mallinfo2().arena;
    EXPECT_GE(mallinfo2().fordblks, kBlock);  // kept, free, in the heap
    p = touchedBlock(kBlock);
    EXPECT_EQ(mallinfo2().arena, heap);  // and reused: the heap did not grow
    std::free(p);
#endif
}
