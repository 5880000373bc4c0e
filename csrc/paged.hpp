// RowStore: fixed-width rows in pages of 2^kLogRows rows that never move once allocated.
//
// Growing never copies (unlike std::vector), so appending a point costs no memmove and the
// memory held is the rows in use plus at most one partly filled page. Pages are 64-byte
// aligned, so rows whose width is a multiple of 64 bytes are each exactly cache lines.
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstring>
#include <memory>
#include <new>
#include <type_traits>
#include <vector>

#if defined(__linux__)
#include <sys/mman.h>
#endif

namespace navfusion {

// Pages for the RowStores of one map from slabs of memory advised as transparent huge pages
// (2 MB), once the map is large: its rows are read at random all over it (fusion targets,
// links of neighbours, the KL's rows, sample), and with 4 KB pages nearly every such read
// also misses the TLB. Pages are handed out in order from the current slab and never
// returned one by one (RowStores only grow; release() returns everything). Only the huge
// pages that pages were handed out from are resident, so the memory held beyond the pages in
// use is the rest of the last such huge page (slack(), counted by the map's nbytes), and the
// arena is switched on only when the map can carry that (PointMap::integrate). Where
// huge pages are not available (not Linux, or mmap fails) it hands out nothing and the
// RowStores use operator new.
class PageArena {
 public:
  static constexpr size_t kHuge = size_t(2) << 20;
  static constexpr size_t kSlab = size_t(64) << 20;

  PageArena() = default;
  PageArena(const PageArena&) = delete;
  PageArena& operator=(const PageArena&) = delete;
  ~PageArena() { release(); }

  bool on() const { return on_; }
  void enable() { on_ = true; }

  // `bytes` (a multiple of 64) of 64-byte aligned memory, or nullptr (off, or no memory).
  void* take(size_t bytes) {
#if defined(__linux__)
    if (!on_ || bytes > kSlab) return nullptr;
    if (size_t(end_ - cur_) < bytes) {
      if (cur_) wasted_ += touched_end() - cur_;  // the rest of the last huge page stays resident
      char* base = map_slab();
      if (!base) {
        on_ = false;
        return nullptr;
      }
      cur_ = base;
      end_ = base + kSlab;
    }
    void* p = cur_;
    cur_ += bytes;
    return p;
#else
    (void)bytes;
    return nullptr;
#endif
  }

  // Resident bytes not handed out as pages.
  size_t slack() const { return wasted_ + (cur_ ? size_t(touched_end() - cur_) : 0); }

  void release() {
#if defined(__linux__)
    for (char* s : slabs_) munmap(s, kSlab);
#endif
    slabs_.clear();
    cur_ = end_ = nullptr;
    wasted_ = 0;
    on_ = false;
  }

 private:
  // The end of the huge page that the next page would start in (cur_ itself at a boundary).
  char* touched_end() const {
    const uintptr_t c = reinterpret_cast<uintptr_t>(cur_);
    return reinterpret_cast<char*>((c + kHuge - 1) / kHuge * kHuge);
  }
#if defined(__linux__)
  char* map_slab() {
    // Over-map by one huge page and trim, for a 2 MB-aligned slab.
    const size_t len = kSlab + kHuge;
    void* m = mmap(nullptr, len, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS | MAP_NORESERVE, -1, 0);
    if (m == MAP_FAILED) return nullptr;
    char* raw = static_cast<char*>(m);
    char* base = reinterpret_cast<char*>((reinterpret_cast<uintptr_t>(raw) + kHuge - 1) / kHuge * kHuge);
    if (base > raw) munmap(raw, size_t(base - raw));
    const size_t tail = size_t(raw + len - (base + kSlab));
    if (tail) munmap(base + kSlab, tail);
    madvise(base, kSlab, MADV_HUGEPAGE);
    slabs_.push_back(base);
    return base;
  }
#endif
  bool on_ = false;
  char* cur_ = nullptr;
  char* end_ = nullptr;
  size_t wasted_ = 0;
  std::vector<char*> slabs_;
};

template <class T, int kLogRows = 10>
class RowStore {
  static_assert(std::is_trivially_default_constructible<T>::value && std::is_trivially_destructible<T>::value,
                "rows are raw storage");

 public:
  static constexpr size_t kRows = size_t(1) << kLogRows;
  static constexpr size_t kMask = kRows - 1;

  explicit RowStore(int width = 1) : width_(width) {}

  int width() const { return width_; }
  size_t size() const { return size_; }

  T* row(size_t i) { return pages_[i >> kLogRows].get() + (i & kMask) * width_; }
  const T* row(size_t i) const { return pages_[i >> kLogRows].get() + (i & kMask) * width_; }
  T& operator[](size_t i) { return *row(i); }
  const T& operator[](size_t i) const { return *row(i); }
  // Row i of a store of width 1, without the multiplication by the (run-time) width.
  const T& item(size_t i) const { return pages_[i >> kLogRows][i & kMask]; }

  // New pages come from `arena` when it hands them out (it must outlive the store's pages).
  void set_arena(PageArena* arena) { arena_ = arena; }

  // Appends one row (contents uninitialised) and returns it.
  T* push_row() {
    if ((size_ >> kLogRows) == pages_.size()) pages_.emplace_back(new_page());
    return row(size_++);
  }

  // Copies rows [0, size) into out (size * width values).
  void copy_to(T* out) const {
    for (size_t p = 0, done = 0; done < size_; ++p) {
      const size_t n = (size_ - done < kRows ? size_ - done : kRows);
      std::memcpy(out + done * width_, pages_[p].get(), n * width_ * sizeof(T));
      done += n;
    }
  }

  void clear() {
    pages_.clear();
    size_ = 0;
  }

  size_t nbytes() const { return pages_.size() * page_bytes() + pages_.capacity() * sizeof(void*); }

 private:
  static constexpr size_t kAlign = 64;
  size_t page_bytes() const { return (kRows * width_ * sizeof(T) + kAlign - 1) / kAlign * kAlign; }
  struct Free {
    bool owned = true;  // from operator new (else the arena's)
    void operator()(T* p) const {
      if (owned) ::operator delete[](static_cast<void*>(p), std::align_val_t(kAlign));
    }
  };
  using Page = std::unique_ptr<T[], Free>;
  Page new_page() {
    // Trivial element types only (floats, ints, chunks): raw aligned storage.
    if (arena_)
      if (void* mem = arena_->take(page_bytes())) return Page(static_cast<T*>(mem), Free{false});
    return Page(static_cast<T*>(::operator new[](page_bytes(), std::align_val_t(kAlign))), Free{true});
  }
  int width_;
  size_t size_ = 0;
  PageArena* arena_ = nullptr;
  std::vector<Page> pages_;
};

}  // namespace navfusion
