// Function multi-versioning for the dynamics the cycle runs (RNEA, G(q)): GCC compiles a
// marked function twice, for x86-64-v3 (AVX2 + FMA) and for the x86-64 baseline, and the
// dynamic loader picks one per CPU at start-up (an IRELATIVE relocation, applied before
// main, never lazily inside the cycle). One package runs on every x86-64 cabinet and is
// ~25 % faster on the ones from the last decade (bench/bench_model). Elsewhere it is empty,
// and under ThreadSanitizer: the loader runs the clones' resolver before TSan's runtime is
// up, and the instrumented resolver then crashes the program before main.
#pragma once

namespace ff::model {

#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__) && !defined(__SANITIZE_THREAD__)
#define FF_HOT_CLONES [[gnu::target_clones("arch=x86-64-v3", "default")]]
// The clone the loader chose, for benchmarks and `ffmodel model`.
inline const char* hot_path_isa() noexcept {
  return __builtin_cpu_supports("x86-64-v3") ? "x86-64-v3" : "x86-64";
}
#else
#define FF_HOT_CLONES
inline const char* hot_path_isa() noexcept { return "generic"; }
#endif

}  // namespace ff::model
