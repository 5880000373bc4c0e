#include "point_map.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

namespace navfusion {
namespace {

// float32 squared distance, evaluated left to right without FMA (the build sets
// -ffp-contract=off) so that it is bit-identical to numpy's float32 arithmetic.
inline float dist2(float ax, float ay, float az, float bx, float by, float bz) {
  const float dx = bx - ax, dy = by - ay, dz = bz - az;
  return dx * dx + dy * dy + dz * dz;
}

// Octant of b as seen from a.
inline int octant(float ax, float ay, float az, float bx, float by, float bz) {
  return (bx >= ax) << 2 | (by >= ay) << 1 | int(bz >= az);
}

inline float square32(double r) {
  const float f = static_cast<float>(r);
  return f * f;
}

// SplitMix64: a small, fast, well-mixed generator; deterministic across platforms.
struct SplitMix64 {
  uint64_t s;
  uint64_t next() {
    uint64_t z = (s += 0x9e3779b97f4a7c15ULL);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    return z ^ (z >> 31);
  }
  // Uniform integer in [0, n) without modulo bias (Lemire's method).
  uint64_t below(uint64_t n) {
    __uint128_t m = static_cast<__uint128_t>(next()) * n;
    uint64_t lo = static_cast<uint64_t>(m);
    if (lo < n) {
      const uint64_t t = (0 - n) % n;
      while (lo < t) {
        m = static_cast<__uint128_t>(next()) * n;
        lo = static_cast<uint64_t>(m);
      }
    }
    return static_cast<uint64_t>(m >> 64);
  }
};

constexpr uint8_t kProbsChanged = 1;
constexpr uint8_t kLinksChanged = 2;
// Coordinates are bounded so that block keys fit the grid's packing (and far below the range
// where float32 spacing approaches the merge radius).
constexpr double kMaxCoordinate = 1.0e5;

}  // namespace

PointMap::PointMap(const PointMapConfig& c) : cfg_(c), M_(c.num_classes), grid_(c.block_size) {
  if (c.num_classes < 1 || c.num_classes > 4096)
    throw InputError("num_classes must be in [1, 4096], got " + std::to_string(c.num_classes));
  if (!(c.block_size > 0.0) || !std::isfinite(c.block_size))
    throw InputError("block_size must be a positive number of metres");
  if (!(c.merge_radius > 0.0) || !std::isfinite(c.merge_radius))
    throw InputError("merge_radius must be a positive number of metres");
  if (!(c.link_radius_min >= 0.0) || !(c.link_radius_max >= c.link_radius_min) ||
      !std::isfinite(c.link_radius_max))
    throw InputError("link_radius must be (min, max) with 0 <= min <= max");
  if (c.max_points < 1 || c.max_points > std::numeric_limits<int32_t>::max())
    throw InputError("max_points must be in [1, 2^31 - 1], got " + std::to_string(c.max_points));
  if (kMaxCoordinate / c.block_size >= double(BlockGrid::kMaxBlockKey))
    throw InputError("block_size is too small for the supported coordinate range (+-1e5 m)");
  merge2_ = square32(c.merge_radius);
  link_lo2_ = square32(c.link_radius_min);
  link_hi2_ = square32(c.link_radius_max);
}

void PointMap::validate(const float* points, const float* probs, int64_t n) const {
  if (n < 0) throw InputError("negative number of points");
  for (int64_t r = 0; r < n; ++r) {
    for (int a = 0; a < 3; ++a) {
      const float v = points[r * 3 + a];
      if (!std::isfinite(v))
        throw InputError("points[" + std::to_string(r) + "] has a NaN or infinite coordinate");
      if (std::fabs(v) > kMaxCoordinate)
        throw InputError("points[" + std::to_string(r) + "] lies beyond +-1e5 m");
    }
    const float* p = probs + r * M_;
    double sum = 0.0;
    for (int k = 0; k < M_; ++k) {
      const float v = p[k];
      if (!std::isfinite(v))
        throw InputError("probs[" + std::to_string(r) + "] has a NaN or infinite value");
      if (v < 0.0f) throw InputError("probs[" + std::to_string(r) + "] has a negative value");
      sum += v;
    }
    if (!(sum > 0.0) || !std::isfinite(sum))
      throw InputError("probs[" + std::to_string(r) + "] sums to " + std::to_string(sum) +
                       "; every row needs a positive, finite sum");
  }
}

int32_t PointMap::nearest_within_merge(float px, float py, float pz) const {
  int32_t best = -1;
  float best_d2 = merge2_;  // strictly closer than the merge radius
  grid_.for_each_in_radius(px, py, pz, cfg_.merge_radius, [&](int32_t j, float qx, float qy, float qz) {
    const float d2 = dist2(px, py, pz, qx, qy, qz);
    if (d2 < best_d2 || (d2 == best_d2 && best >= 0 && j < best)) {
      best_d2 = d2;
      best = j;
    }
  });
  return best;
}

int64_t PointMap::count_inserts(const float* points, int64_t n) const {
  // A read-only replay: which rows would be appended (fused neither into the map nor into an
  // earlier appended row of this call)?
  BlockGrid fresh(cfg_.block_size);
  int64_t count = 0;
  for (int64_t r = 0; r < n; ++r) {
    const float px = points[r * 3], py = points[r * 3 + 1], pz = points[r * 3 + 2];
    if (nearest_within_merge(px, py, pz) >= 0) continue;
    bool near_fresh = false;
    fresh.for_each_in_radius(px, py, pz, cfg_.merge_radius, [&](int32_t, float qx, float qy, float qz) {
      near_fresh = near_fresh || dist2(px, py, pz, qx, qy, qz) < merge2_;
    });
    if (near_fresh) continue;
    fresh.insert(static_cast<int32_t>(count++), px, py, pz);
  }
  return count;
}

IntegrateStats PointMap::integrate(const float* points, const float* probs, int64_t n) {
  validate(points, probs, n);
  if (size() + n > cfg_.max_points) {
    const int64_t would = count_inserts(points, n);
    if (size() + would > cfg_.max_points)
      throw CapacityError("integrate would store " + std::to_string(size() + would) +
                          " points, more than max_points = " + std::to_string(cfg_.max_points));
  }
  IntegrateStats stats;
  std::vector<float> p(M_);
  for (int64_t r = 0; r < n; ++r) {
    const float* in = probs + r * M_;
    float sum = 0.0f;
    for (int k = 0; k < M_; ++k) sum += in[k];
    const float inv = 1.0f / sum;
    for (int k = 0; k < M_; ++k) p[k] = in[k] * inv;
    const float px = points[r * 3], py = points[r * 3 + 1], pz = points[r * 3 + 2];
    const int32_t q = nearest_within_merge(px, py, pz);
    if (q >= 0) {
      fuse_into(q, p.data());
      ++stats.fused;
    } else {
      link_new_point(append(px, py, pz, p.data()));
      ++stats.inserted;
    }
  }
  return stats;
}

void PointMap::insert_unmerged(const float* points, const float* probs, int64_t n) {
  validate(points, probs, n);
  if (size() + n > cfg_.max_points)
    throw CapacityError("the map would hold " + std::to_string(size() + n) +
                        " points, more than max_points = " + std::to_string(cfg_.max_points));
  // Rows are stored verbatim (a saved map round-trips bit for bit), so they must already be
  // normalised.
  for (int64_t r = 0; r < n; ++r) {
    double sum = 0.0;
    for (int k = 0; k < M_; ++k) sum += probs[r * M_ + k];
    if (std::fabs(sum - 1.0) > 1e-3)
      throw InputError("probs[" + std::to_string(r) + "] sums to " + std::to_string(sum) + ", not 1");
  }
  // On a broken precondition the map is left partly filled: load() only uses a fresh map.
  for (int64_t r = 0; r < n; ++r) {
    const float px = points[r * 3], py = points[r * 3 + 1], pz = points[r * 3 + 2];
    if (nearest_within_merge(px, py, pz) >= 0)
      throw InputError("points[" + std::to_string(r) + "] lies within merge_radius of an earlier point");
    link_new_point(append(px, py, pz, probs + r * M_));
  }
}

void PointMap::fuse_into(int32_t q, const float* p) {
  // Paper eq. 1: per-class max over views, then normalise.
  float* s = &probs_[size_t(q) * M_];
  float fused[4096];
  float sum = 0.0f;
  for (int k = 0; k < M_; ++k) {
    fused[k] = s[k] > p[k] ? s[k] : p[k];
    sum += fused[k];
  }
  const float inv = 1.0f / sum;
  bool changed = false;
  for (int k = 0; k < M_; ++k) {
    const float v = fused[k] * inv;
    changed |= v != s[k];
    s[k] = v;
  }
  // Unchanged probabilities (e.g. the same one-hot label again) leave the KL cache valid.
  if (changed && !(flags_[q] & kProbsChanged)) {
    flags_[q] |= kProbsChanged;
    dirty_probs_.push_back(q);
  }
}

int32_t PointMap::append(float px, float py, float pz, const float* p) {
  const int32_t i = static_cast<int32_t>(size());
  const size_t P = size_t(i) + 1;
  BlockGrid::grow(x_, P);
  BlockGrid::grow(y_, P);
  BlockGrid::grow(z_, P);
  BlockGrid::grow(probs_, P * M_);
  BlockGrid::grow(logp_, P * M_);
  BlockGrid::grow(links_, P * kOctants);
  BlockGrid::grow(consistency_, P);
  BlockGrid::grow(flags_, P);
  x_.push_back(px);
  y_.push_back(py);
  z_.push_back(pz);
  probs_.insert(probs_.end(), p, p + M_);
  logp_.resize(P * M_);
  links_.resize(P * kOctants, -1);
  consistency_.push_back(0.0f);
  flags_.push_back(kProbsChanged | kLinksChanged);
  dirty_probs_.push_back(i);
  dirty_links_.push_back(i);
  grid_.insert(i, px, py, pz);
  return i;
}

void PointMap::mark_links_dirty(int32_t j) {
  if (!(flags_[j] & kLinksChanged)) {
    flags_[j] |= kLinksChanged;
    dirty_links_.push_back(j);
  }
}

void PointMap::link_new_point(int32_t i) {
  const float px = x_[i], py = y_[i], pz = z_[i];
  float best_d2[kOctants];
  int32_t best[kOctants];
  std::fill(best_d2, best_d2 + kOctants, std::numeric_limits<float>::infinity());
  std::fill(best, best + kOctants, -1);
  int32_t* L = links_.data();
  grid_.for_each_in_radius(px, py, pz, cfg_.link_radius_max, [&](int32_t j, float qx, float qy, float qz) {
    if (j == i) return;
    const float d2 = dist2(px, py, pz, qx, qy, qz);
    if (d2 < link_lo2_ || d2 > link_hi2_) return;
    const int o = octant(px, py, pz, qx, qy, qz);
    if (d2 < best_d2[o] || (d2 == best_d2[o] && j < best[o])) {
      best_d2[o] = d2;
      best[o] = j;
    }
    // Is the new point i nearer to j than j's current link in i's octant? i has the highest
    // index, so it wins only when strictly nearer.
    const int oj = octant(qx, qy, qz, px, py, pz);
    int32_t& lj = L[size_t(j) * kOctants + oj];
    if (lj < 0 || d2 < dist2(qx, qy, qz, x_[lj], y_[lj], z_[lj])) {
      lj = i;
      mark_links_dirty(j);
    }
  });
  std::copy(best, best + kOctants, L + size_t(i) * kOctants);
}

float PointMap::kl_max(int64_t i) const {
  const float* p = &probs_[size_t(i) * M_];
  const float* lp = &logp_[size_t(i) * M_];
  float self = 0.0f;
  for (int k = 0; k < M_; ++k) self += p[k] * lp[k];
  float best = 0.0f;
  bool any = false;
  const int32_t* L = &links_[size_t(i) * kOctants];
  for (int o = 0; o < kOctants; ++o) {
    const int32_t j = L[o];
    if (j < 0) continue;
    const float* lq = &logp_[size_t(j) * M_];
    float cross = 0.0f;
    for (int k = 0; k < M_; ++k) cross += p[k] * lq[k];
    const float kl = self - cross;
    if (!any || kl > best) best = kl;
    any = true;
  }
  return best;
}

void PointMap::refresh_consistency() {
  if (!consistency_dirty()) return;
  for (int32_t i : dirty_probs_) {
    const float* p = &probs_[size_t(i) * M_];
    float* lp = &logp_[size_t(i) * M_];
    for (int k = 0; k < M_; ++k) lp[k] = std::log(p[k] + kLogEps);
  }
  // A point's KL is stale if its probabilities or links changed, or if the probabilities of
  // a point it links to changed (links are not symmetric, so this needs the scan).
  const int64_t P = size();
  const int32_t* L = links_.data();
  const uint8_t* F = flags_.data();
  for (int64_t i = 0; i < P; ++i) {
    bool stale = F[i] != 0;
    const int32_t* li = L + size_t(i) * kOctants;
    for (int o = 0; o < kOctants && !stale; ++o) stale = li[o] >= 0 && (F[li[o]] & kProbsChanged);
    if (stale) consistency_[i] = kl_max(i);
  }
  for (int32_t i : dirty_probs_) flags_[i] = 0;
  for (int32_t i : dirty_links_) flags_[i] = 0;
  dirty_probs_.clear();
  dirty_links_.clear();
}

void PointMap::copy_positions(float* out) const {
  for (int64_t i = 0; i < size(); ++i) {
    out[3 * i] = x_[i];
    out[3 * i + 1] = y_[i];
    out[3 * i + 2] = z_[i];
  }
}

void PointMap::copy_probs(float* out) const { std::memcpy(out, probs_.data(), probs_.size() * sizeof(float)); }

void PointMap::copy_links(int32_t* out) const {
  std::memcpy(out, links_.data(), links_.size() * sizeof(int32_t));
}

void PointMap::copy_consistency(float* out) {
  refresh_consistency();
  std::memcpy(out, consistency_.data(), consistency_.size() * sizeof(float));
}

std::vector<int64_t> PointMap::identify(int c, double tau, IdentifyRule rule) const {
  if (c < 0 || c >= M_)
    throw InputError("category " + std::to_string(c) + " is out of range [0, " + std::to_string(M_) + ")");
  if (!std::isfinite(tau)) throw InputError("threshold must be finite");
  const int64_t P = size();
  std::vector<uint8_t> cand(P);
  for (int64_t i = 0; i < P; ++i) cand[i] = double(probs_[size_t(i) * M_ + c]) > tau;
  std::vector<int64_t> out;
  const int32_t* L = links_.data();
  if (rule == IdentifyRule::kTwoRing) {
    // i is kept if some linked j is a candidate that itself links to a candidate k != i.
    for (int64_t i = 0; i < P; ++i) {
      if (!cand[i]) continue;
      bool keep = false;
      for (int a = 0; a < kOctants && !keep; ++a) {
        const int32_t j = L[size_t(i) * kOctants + a];
        if (j < 0 || !cand[j]) continue;
        for (int b = 0; b < kOctants && !keep; ++b) {
          const int32_t k = L[size_t(j) * kOctants + b];
          keep = k >= 0 && k != i && cand[k];
        }
      }
      if (keep) out.push_back(i);
    }
  } else {
    // The public release: more than 4 of the 8 linked points share the point's argmax label.
    auto argmax = [&](int64_t i) {
      const float* p = &probs_[size_t(i) * M_];
      return int(std::max_element(p, p + M_) - p);
    };
    for (int64_t i = 0; i < P; ++i) {
      if (!cand[i]) continue;
      const int label = argmax(i);
      int agree = 0;
      for (int a = 0; a < kOctants; ++a) {
        const int32_t j = L[size_t(i) * kOctants + a];
        agree += j >= 0 && argmax(j) == label;
      }
      if (agree > 4) out.push_back(i);
    }
  }
  return out;
}

void PointMap::sample(int64_t k, uint64_t seed, float* out) {
  if (k < 0) throw InputError("k must be non-negative");
  refresh_consistency();
  const int64_t P = size();
  const int W = 3 + M_ + 1;
  std::memset(out, 0, sizeof(float) * size_t(k) * W);
  auto write = [&](int64_t row, int64_t i) {
    float* o = out + size_t(row) * W;
    o[0] = x_[i];
    o[1] = y_[i];
    o[2] = z_[i];
    std::memcpy(o + 3, &probs_[size_t(i) * M_], sizeof(float) * M_);
    o[3 + M_] = consistency_[i];
  };
  if (P <= k) {
    for (int64_t i = 0; i < P; ++i) write(i, i);
    return;
  }
  // Floyd's algorithm: k distinct indices, uniform over all k-subsets, in O(k) draws; a bitmap
  // keeps membership and yields the indices in ascending order.
  SplitMix64 rng{seed};
  std::vector<uint64_t> bits((P + 63) / 64, 0);
  for (int64_t j = P - k; j < P; ++j) {
    int64_t t = static_cast<int64_t>(rng.below(uint64_t(j) + 1));
    if (bits[t >> 6] >> (t & 63) & 1) t = j;
    bits[t >> 6] |= uint64_t(1) << (t & 63);
  }
  int64_t row = 0;
  for (size_t w = 0; w < bits.size(); ++w)
    for (uint64_t b = bits[w]; b; b &= b - 1) write(row++, int64_t(w * 64 + __builtin_ctzll(b)));
}

size_t PointMap::nbytes() const {
  return x_.capacity() * 3 * sizeof(float) + probs_.capacity() * sizeof(float) +
         logp_.capacity() * sizeof(float) + links_.capacity() * sizeof(int32_t) +
         consistency_.capacity() * sizeof(float) + flags_.capacity() +
         (dirty_probs_.capacity() + dirty_links_.capacity()) * sizeof(int32_t) + grid_.nbytes() +
         sizeof(*this);
}

void PointMap::clear() {
  grid_.clear();
  for (auto* v : {&x_, &y_, &z_, &probs_, &logp_, &consistency_}) v->clear();
  links_.clear();
  flags_.clear();
  dirty_probs_.clear();
  dirty_links_.clear();
}

}  // namespace navfusion
