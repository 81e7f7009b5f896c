#pragma once
// Fan-out of independent work over threads: the optimizer's segment integrations and the
// evaluator's flights.

#include <algorithm>
#include <atomic>
#include <exception>
#include <thread>
#include <vector>

namespace titanrl {

/// Runs work(w) for every worker w in [0, workers): worker 0 on the calling thread, the
/// others on threads of their own. Returns when all are done; rethrows the first failure.
template <typename Work>
void RunWorkers(int workers, const Work& work) {
  std::vector<std::exception_ptr> failures(std::max(workers, 1));
  auto guarded = [&](int w) {
    try {
      work(w);
    } catch (...) {
      failures[w] = std::current_exception();
    }
  };
  std::vector<std::thread> pool;
  for (int w = 1; w < workers; ++w) pool.emplace_back(guarded, w);
  guarded(0);
  for (std::thread& t : pool) t.join();
  for (const std::exception_ptr& failure : failures) {
    if (failure) std::rethrow_exception(failure);
  }
}

/// Runs body(k) for every k in [0, n) on up to `threads` threads, each thread a contiguous
/// chunk of indices. Rethrows the first failure once all threads are done.
template <typename Body>
void ParallelFor(long n, long threads, const Body& body) {
  threads = std::max(1L, std::min(threads, n));
  const long chunk = threads > 0 ? (n + threads - 1) / threads : 0;
  RunWorkers(static_cast<int>(threads), [&](int t) {
    const long begin = t * chunk, end = std::min(n, begin + chunk);
    for (long k = begin; k < end; ++k) body(k);
  });
}

/// Runs body(k) for every k in [0, n) on up to `threads` threads, each thread taking the next
/// index as it comes free: work of uneven cost keeps every thread busy. What body(k) computes
/// must not depend on the thread that runs it. Rethrows the first failure once all are done.
template <typename Body>
void ParallelForDynamic(long n, long threads, const Body& body) {
  threads = std::max(1L, std::min(threads, n));
  std::atomic<long> next{0};
  RunWorkers(static_cast<int>(threads), [&](int) {
    for (long k = next++; k < n; k = next++) body(k);
  });
}

}  // namespace titanrl
