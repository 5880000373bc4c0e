// A sparse two-level grid of point blocks.
//
// Space is cut into cubic blocks of side `block_size`; a block is found by its integer key
// floor(p / block_size). Blocks are grouped into bricks of 8x8x8 blocks; bricks live in an
// open-addressing hash table, and a brick is a dense table of 512 block heads, so a lookup is one
// hash probe per brick plus an array read. A block stores its points in a chain of 128-byte
// chunks holding up to 7 points each (coordinates inline, so a radius query streams through
// contiguous memory without touching the global point arrays).
//
// Guarantees: `for_each_in_radius` visits every stored point q with |q - p| <= r (a
// conservative superset; callers test the exact distance). Insertion is O(1) amortised; no
// point ever moves. Not thread-safe for concurrent mutation.
#pragma once

#include <array>
#include <cmath>
#include <cstdint>
#include <vector>

namespace navfusion {

struct alignas(64) Chunk {
  static constexpr int kCapacity = 7;
  float x[kCapacity];
  float y[kCapacity];
  float z[kCapacity];
  int32_t id[kCapacity];
  int32_t count;
  int32_t next;  // next chunk of the same block, -1 at the end
};
static_assert(sizeof(Chunk) == 128, "a chunk is two cache lines");

class BlockGrid {
 public:
  static constexpr int kBrickBits = 3;  // 8 blocks per brick side
  static constexpr int kBrickSide = 1 << kBrickBits;
  static constexpr int kBrickBlocks = kBrickSide * kBrickSide * kBrickSide;
  // Block keys are kept within +-2^24 so that brick keys pack into 21 bits per axis.
  static constexpr int64_t kMaxBlockKey = int64_t(1) << 23;

  explicit BlockGrid(double block_size) : block_size_(block_size), inv_block_(1.0 / block_size) {
    table_keys_.assign(kInitialTable, kEmptyKey);
    table_vals_.assign(kInitialTable, -1);
  }

  double block_size() const { return block_size_; }

  // Integer block coordinate of a coordinate (floor division).
  int64_t block_of(double v) const { return static_cast<int64_t>(std::floor(v * inv_block_)); }

  // Adds point `id` at (x, y, z) to its block.
  void insert(int32_t id, float x, float y, float z) {
    int64_t bx = block_of(x), by = block_of(y), bz = block_of(z);
    int32_t brick = find_or_add_brick(bx >> kBrickBits, by >> kBrickBits, bz >> kBrickBits);
    int32_t& head = bricks_[brick][local_index(bx, by, bz)];
    if (head < 0 || chunks_[head].count == Chunk::kCapacity) {
      // A full (or missing) head chunk gets a fresh chunk in front of it.
      int32_t c = static_cast<int32_t>(chunks_.size());
      grow(chunks_, chunks_.size() + 1);
      chunks_.emplace_back();
      chunks_[c].count = 0;
      chunks_[c].next = head;
      head = c;
    }
    Chunk& ch = chunks_[head];
    int s = ch.count++;
    ch.x[s] = x;
    ch.y[s] = y;
    ch.z[s] = z;
    ch.id[s] = id;
  }

  // Calls fn(id, x, y, z) for every stored point in the blocks that intersect the ball of radius
  // r around p (a superset of the points within r).
  template <class Fn>
  void for_each_in_radius(float px, float py, float pz, double r, Fn&& fn) const {
    const double eps = 1e-6;  // guards the floor() of bounds against rounding
    const double re = r + eps;
    const int64_t x0 = block_of(px - re), x1 = block_of(px + re);
    const int64_t y0 = block_of(py - re), y1 = block_of(py + re);
    const int64_t z0 = block_of(pz - re), z1 = block_of(pz + re);
    const double r2 = re * re;
    int64_t cached_key = -1;
    int32_t cached_brick = -1;
    for (int64_t bx = x0; bx <= x1; ++bx) {
      const double gx = axis_gap(px, bx);
      const double gx2 = gx * gx;
      if (gx2 > r2) continue;
      for (int64_t by = y0; by <= y1; ++by) {
        const double gy = axis_gap(py, by);
        const double gxy2 = gx2 + gy * gy;
        if (gxy2 > r2) continue;
        for (int64_t bz = z0; bz <= z1; ++bz) {
          const double gz = axis_gap(pz, bz);
          if (gxy2 + gz * gz > r2) continue;
          const int64_t key = pack(bx >> kBrickBits, by >> kBrickBits, bz >> kBrickBits);
          if (key != cached_key) {
            cached_key = key;
            cached_brick = find_brick(key);
          }
          if (cached_brick < 0) continue;
          for (int32_t c = bricks_[cached_brick][local_index(bx, by, bz)]; c >= 0; c = chunks_[c].next) {
            const Chunk& ch = chunks_[c];
            for (int s = 0; s < ch.count; ++s) fn(ch.id[s], ch.x[s], ch.y[s], ch.z[s]);
          }
        }
      }
    }
  }

  size_t num_bricks() const { return bricks_.size(); }
  size_t num_chunks() const { return chunks_.size(); }

  size_t nbytes() const {
    return bricks_.capacity() * sizeof(Brick) + chunks_.capacity() * sizeof(Chunk) +
           table_keys_.capacity() * sizeof(int64_t) + table_vals_.capacity() * sizeof(int32_t);
  }

  void clear() {
    bricks_.clear();
    chunks_.clear();
    table_keys_.assign(kInitialTable, kEmptyKey);
    table_vals_.assign(kInitialTable, -1);
  }

  // Grows a vector's capacity by 1.25x (not libstdc++'s 2x) to keep memory per point low.
  template <class V>
  static void grow(V& v, size_t needed) {
    if (needed <= v.capacity()) return;
    size_t cap = v.capacity() + v.capacity() / 4;
    v.reserve(cap > needed ? cap : needed);
  }

 private:
  using Brick = std::array<int32_t, kBrickBlocks>;
  static constexpr size_t kInitialTable = 64;
  static constexpr int64_t kEmptyKey = -1;

  // Distance along one axis from v to the block interval [k*b, (k+1)*b] (0 inside).
  double axis_gap(double v, int64_t k) const {
    const double lo = k * block_size_, hi = lo + block_size_;
    return v < lo ? lo - v : (v > hi ? v - hi : 0.0);
  }

  static int local_index(int64_t bx, int64_t by, int64_t bz) {
    const int m = kBrickSide - 1;
    return ((int(bx) & m) << (2 * kBrickBits)) | ((int(by) & m) << kBrickBits) | (int(bz) & m);
  }

  static int64_t pack(int64_t kx, int64_t ky, int64_t kz) {
    const int64_t off = int64_t(1) << 20, mask = (int64_t(1) << 21) - 1;
    return ((kx + off) & mask) << 42 | ((ky + off) & mask) << 21 | ((kz + off) & mask);
  }

  static uint64_t mix(uint64_t k) {
    k ^= k >> 33;
    k *= 0xff51afd7ed558ccdULL;
    k ^= k >> 33;
    k *= 0xc4ceb9fe1a85ec53ULL;
    k ^= k >> 33;
    return k;
  }

  int32_t find_brick(int64_t key) const {
    const size_t mask = table_keys_.size() - 1;
    for (size_t i = mix(uint64_t(key)) & mask;; i = (i + 1) & mask) {
      if (table_keys_[i] == key) return table_vals_[i];
      if (table_keys_[i] == kEmptyKey) return -1;
    }
  }

  int32_t find_or_add_brick(int64_t kx, int64_t ky, int64_t kz) {
    const int64_t key = pack(kx, ky, kz);
    int32_t b = find_brick(key);
    if (b >= 0) return b;
    if (2 * (bricks_.size() + 1) > table_keys_.size()) rehash(2 * table_keys_.size());
    b = static_cast<int32_t>(bricks_.size());
    grow(bricks_, bricks_.size() + 1);
    bricks_.emplace_back();
    bricks_.back().fill(-1);
    place(key, b);
    return b;
  }

  void place(int64_t key, int32_t val) {
    const size_t mask = table_keys_.size() - 1;
    size_t i = mix(uint64_t(key)) & mask;
    while (table_keys_[i] != kEmptyKey) i = (i + 1) & mask;
    table_keys_[i] = key;
    table_vals_[i] = val;
  }

  void rehash(size_t capacity) {
    std::vector<int64_t> keys;
    std::vector<int32_t> vals;
    keys.swap(table_keys_);
    vals.swap(table_vals_);
    table_keys_.assign(capacity, kEmptyKey);
    table_vals_.assign(capacity, -1);
    for (size_t i = 0; i < keys.size(); ++i)
      if (keys[i] != kEmptyKey) place(keys[i], vals[i]);
  }

  double block_size_;
  double inv_block_;
  std::vector<Brick> bricks_;
  std::vector<Chunk> chunks_;
  std::vector<int64_t> table_keys_;
  std::vector<int32_t> table_vals_;
};

}  // namespace navfusion
