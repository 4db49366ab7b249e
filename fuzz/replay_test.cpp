// Every fuzz target's seeds and every input a fuzzer once failed on (tests/fixtures/fuzz/TARGET/)
// replayed through the target's own contract (fuzz/fuzz_TARGET.cpp, compiled into this test
// with the normal compiler): a contract violation aborts, so the test fails. This is how a
// crash, hang or UB found by scripts/fuzz stays fixed.
#include <gtest/gtest.h>

#include <cstdint>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size);

namespace {

std::vector<std::filesystem::path> inputs() {
  std::vector<std::filesystem::path> files;
  for (const char* dir : {FF_FUZZ_SEEDS}) {
    const std::filesystem::path d = std::filesystem::path(FF_SOURCE_DIR) / dir;
    if (!std::filesystem::is_directory(d)) continue;
    for (const auto& e : std::filesystem::directory_iterator(d))
      if (e.is_regular_file() && e.path().filename() != "README.md") files.push_back(e.path());
  }
  return files;
}

TEST(FuzzReplay, every_seed_and_every_past_failure_passes_the_target_contract) {
  const auto files = inputs();
  ASSERT_FALSE(files.empty());
  for (const auto& p : files) {
    SCOPED_TRACE(p.string());
    std::ifstream in(p, std::ios::binary);
    const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    EXPECT_EQ(LLVMFuzzerTestOneInput(reinterpret_cast<const std::uint8_t*>(bytes.data()), bytes.size()), 0);
  }
  // The empty input too (the first one libFuzzer tries).
  EXPECT_EQ(LLVMFuzzerTestOneInput(nullptr, 0), 0);
}

}  // namespace
