#include "memory_budget.h"

#include <unistd.h>

#include <algorithm>
#include <string>

namespace ptsil::server {

std::uint64_t DefaultMemoryBudget() {
  const long pages = ::sysconf(_SC_PHYS_PAGES), page = ::sysconf(_SC_PAGE_SIZE);
  if (pages <= 0 || page <= 0) return 0;
  return static_cast<std::uint64_t>(pages) * static_cast<std::uint64_t>(page) / 4 * 3;
}

MemoryBudget::MemoryBudget(std::uint64_t limit, std::function<std::uint64_t()> resident)
    : limit_(limit), resident_(std::move(resident)) {}

grpc::Status MemoryBudget::Reserve(std::uint64_t bytes, const std::string& what) {
  if (limit_ == 0) return grpc::Status::OK;
  // The datasets' share is read outside the lock (it takes theirs); a race can only let two
  // chunks through that together pass the budget by less than a chunk each.
  const std::uint64_t resident = resident_ ? resident_() : 0;
  std::lock_guard<std::mutex> lock(mu_);
  if (resident + reserved_ + bytes > limit_) {
    ++rejections_;
    return grpc::Status(grpc::StatusCode::RESOURCE_EXHAUSTED,
                        "the server's memory budget of " + std::to_string(limit_) +
                            " bytes (--memory-budget) is used: datasets hold " +
                            std::to_string(resident) + ", uploads in flight " +
                            std::to_string(reserved_) + ", " + what + " needs " +
                            std::to_string(bytes));
  }
  reserved_ += bytes;
  return grpc::Status::OK;
}

void MemoryBudget::Release(std::uint64_t bytes) {
  std::lock_guard<std::mutex> lock(mu_);
  reserved_ -= std::min(bytes, reserved_);
}

std::uint64_t MemoryBudget::reserved() const {
  std::lock_guard<std::mutex> lock(mu_);
  return reserved_;
}

std::uint64_t MemoryBudget::rejections() const {
  std::lock_guard<std::mutex> lock(mu_);
  return rejections_;
}

}  // namespace ptsil::server
