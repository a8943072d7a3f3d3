// Runs LLVMFuzzerTestOneInput without libFuzzer: every file under the given directories (the
// golden examples), then random mutations of them (bit flips, byte insertions and deletions,
// splices, truncations) until the time budget is spent. Exit 0 when nothing crashed.
//   message_parser_fuzz_smoke SECONDS DIR...

#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <string>
#include <vector>

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size);

int main(int argc, char** argv) {
  if (argc < 3) {
    std::fprintf(stderr, "usage: %s SECONDS DIR...\n", argv[0]);
    return 2;
  }
  const double seconds = std::atof(argv[1]);
  std::vector<std::string> corpus;
  for (int k = 2; k < argc; ++k)
    for (const auto& e : std::filesystem::recursive_directory_iterator(argv[k]))
      if (e.is_regular_file() && e.file_size() < (1 << 20)) {
        std::ifstream in(e.path(), std::ios::binary);
        std::ostringstream s;
        s << in.rdbuf();
        corpus.push_back(s.str());
      }
  corpus.push_back("--B\r\nContent-Disposition: form-data; name=\"mesh\"\r\n\r\nx\r\n--B--");
  corpus.push_back("{\"op\":\"undo\"}");
  // The remote crash of issue 12: an edit with a field nested 70,000 objects / 300,000 arrays deep.
  std::string deep = "{\"op\":\"undo\",\"x\":";
  for (int k = 0; k < 70000; ++k) deep += "{\"a\":";
  deep += "1" + std::string(70000, '}') + "}";
  corpus.push_back(deep);
  corpus.push_back("{\"op\":\"undo\",\"x\":" + std::string(300000, '[') + std::string(300000, ']') + "}");
  for (const std::string& c : corpus) LLVMFuzzerTestOneInput(reinterpret_cast<const uint8_t*>(c.data()), c.size());
  std::mt19937_64 rng(12345);
  const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
  long runs = 0;
  while (std::chrono::steady_clock::now() < end) {
    std::string s = corpus[rng() % corpus.size()];
    const int mutations = 1 + int(rng() % 8);
    for (int m = 0; m < mutations; ++m) {
      const size_t at = s.empty() ? 0 : rng() % s.size();
      switch (rng() % 6) {
        case 0: if (!s.empty()) s[at] ^= char(1u << (rng() % 8)); break;
        case 1: s.insert(s.begin() + at, char(rng() % 256)); break;
        case 2: if (!s.empty()) s.erase(at, 1 + rng() % 8); break;
        case 3: s.insert(at, corpus[rng() % corpus.size()].substr(0, rng() % 64)); break;
        case 4: s.resize(at); break;
        default: {
          static const char* tokens[] = {"{", "}", "[", "]", "\"", ",", ":", "null", "1e999", "-1", "\"op\"",
                                         "\"vertex\"", "\"face\"", "\"bary\"", "\\u0000", "\r\n", "--B"};
          s.insert(at, tokens[rng() % (sizeof(tokens) / sizeof(*tokens))]);
        }
      }
    }
    LLVMFuzzerTestOneInput(reinterpret_cast<const uint8_t*>(s.data()), s.size());
    ++runs;
  }
  std::printf("%zu corpus inputs, %ld mutated inputs, no crash\n", corpus.size(), runs);
  return 0;
}
