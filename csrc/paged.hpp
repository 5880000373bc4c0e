// RowStore: fixed-width rows in pages of 2^kLogRows rows that never move once allocated.
//
// Growing never copies (unlike std::vector), so appending a point costs no memmove and the
// memory held is the rows in use plus at most one partly filled page. Pages are 64-byte
// aligned, so rows whose width is a multiple of 64 bytes are each exactly cache lines.
#pragma once

#include <cstddef>
#include <cstring>
#include <memory>
#include <new>
#include <type_traits>
#include <vector>

namespace navfusion {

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

  // Appends one row (contents uninitialised) and returns it.
  T* push_row() {
    if ((size_ >> kLogRows) == pages_.size()) {
      // Trivial element types only (floats, ints, chunks): raw aligned storage.
      void* mem = ::operator new[](page_bytes(), std::align_val_t(kAlign));
      pages_.emplace_back(static_cast<T*>(mem));
    }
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
    void operator()(T* p) const { ::operator delete[](static_cast<void*>(p), std::align_val_t(kAlign)); }
  };
  int width_;
  size_t size_ = 0;
  std::vector<std::unique_ptr<T[], Free>> pages_;

 public:
  // The page table's address and the width, copied: for loops that store through char (flag)
  // pointers, after which the compiler reloads both from the store object for every row.
  // Valid until the next push_row().
  struct View {
    const std::unique_ptr<T[], Free>* pages;
    size_t width;
    T* row(size_t i) const { return pages[i >> kLogRows].get() + (i & kMask) * width; }
  };
  View view() const { return View{pages_.data(), size_t(width_)}; }
};

}  // namespace navfusion
