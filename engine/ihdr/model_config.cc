#include "engine/ihdr/model_config.h"

#include <cmath>
#include <cstring>

namespace sail::engine::ihdr {
namespace {

class Writer {
 public:
  template <class T>
  void Put(T v) {
    const size_t at = out.size();
    out.resize(at + sizeof(T));
    std::memcpy(out.data() + at, &v, sizeof(T));
  }
  std::vector<std::byte> out;
};

class Reader {
 public:
  explicit Reader(std::span<const std::byte> in) : in_(in) {}
  template <class T>
  bool Get(T& v) {
    if (at_ + sizeof(T) > in_.size()) return false;
    std::memcpy(&v, in_.data() + at_, sizeof(T));
    at_ += sizeof(T);
    return true;
  }
  size_t remaining() const { return in_.size() - at_; }

 private:
  std::span<const std::byte> in_;
  size_t at_ = 0;
};

template <class F>
void Fields(const ModelConfig& c, F&& f) {
  f(c.shape.x_dim); f(c.shape.y_dim); f(c.shape.payload_bytes);
  const IhdrParams& p = c.params;
  f(p.delta_x); f(p.delta_y); f(p.q); f(p.leaf_capacity); f(p.spawn_nspp); f(p.beam);
  f(p.rho2); f(p.n_s);
  for (const AmnesicParams* a : {&p.leaf_amnesic, &p.node_amnesic}) { f(a->t1); f(a->t2); f(a->c); f(a->m); }
  f(p.refit_cap);  // format version >= 2
  f(p.sw_live);    // format version >= 3
}

// Bytes of the config body (after kind, and after config_version in versions 3 and 4)
// per format version: version 2 ends before sw_live, version 1 before refit_cap.
size_t BodyBytes(uint32_t format_version) {
  size_t n = 0;
  Fields(ModelConfig{}, [&](auto v) { n += sizeof v; });
  if (format_version < 3) n -= sizeof(uint32_t);
  if (format_version < 2) n -= sizeof(uint64_t);
  return n;
}

}  // namespace

std::vector<std::byte> EncodeConfig(const ModelConfig& c) {
  Writer w;
  char kind[8] = {};
  std::memcpy(kind, c.kind.data(), std::min<size_t>(8, c.kind.size()));
  for (char ch : kind) w.Put(ch);
  w.Put(kConfigVersion);
  Fields(c, [&](auto v) { w.Put(v); });
  return w.out;
}

StatusOr<ModelConfig> DecodeConfig(std::span<const std::byte> meta, uint32_t format_version) {
  // The layout is named by the file's format version (its arena header), never
  // inferred from the byte count: version 1 and 2 have no config_version field
  // and end without / with refit_cap; version 3 carries config_version = 3.
  if (format_version < 1 || format_version > kModelFormatVersion) {
    return Status::Unsupported("model config of format version " + std::to_string(format_version));
  }
  Reader r(meta);
  ModelConfig c;
  char kind[9] = {};
  for (int i = 0; i < 8; ++i) {
    if (!r.Get(kind[i])) return Status::Corruption("model config truncated");
  }
  c.kind = kind;
  if (format_version >= 3) {
    uint32_t cv = 0;
    if (!r.Get(cv)) return Status::Corruption("model config truncated");
    if (cv != kConfigVersion) {
      return Status::Corruption("model config version " + std::to_string(cv) + " in a version-" +
                                std::to_string(format_version) + " file");
    }
  }
  if (r.remaining() != BodyBytes(format_version)) {
    return Status::Corruption("model config is " + std::to_string(meta.size()) + " bytes, not the size of format version " +
                              std::to_string(format_version));
  }
  bool ok = true;
  ModelConfig& m = c;
  auto get = [&](auto& v) { ok = ok && r.Get(v); };
  get(m.shape.x_dim); get(m.shape.y_dim); get(m.shape.payload_bytes);
  IhdrParams& p = m.params;
  get(p.delta_x); get(p.delta_y); get(p.q); get(p.leaf_capacity); get(p.spawn_nspp); get(p.beam);
  get(p.rho2); get(p.n_s);
  for (AmnesicParams* a : {&p.leaf_amnesic, &p.node_amnesic}) { get(a->t1); get(a->t2); get(a->c); get(a->m); }
  // Version 1 has no refit_cap: 0 = no cap, the version-1 behaviour.
  p.refit_cap = 0;
  if (format_version >= 2) get(p.refit_cap);
  // Versions 1 and 2 weighted S_w by the live counts.
  p.sw_live = 1;
  if (format_version >= 3) get(p.sw_live);
  if (!ok) return Status::Corruption("model config truncated");
  Status s = ValidateConfig(c);
  if (!s.ok()) return Status::Corruption("stored model config invalid: " + s.message());
  return c;
}

Status ValidateConfig(const ModelConfig& c) {
  if (c.kind != "ihdr" && c.kind != "nn") return Status::InvalidArgument("regressor kind must be ihdr or nn");
  if (c.shape.x_dim == 0) return Status::InvalidArgument("x_dim must be positive");
  if (c.shape.x_dim > (1u << 20) || c.shape.y_dim > (1u << 20) || c.shape.payload_bytes > (1u << 24)) {
    return Status::InvalidArgument("shape too large");
  }
  const IhdrParams& p = c.params;
  if (!(p.delta_x >= 0) || !std::isfinite(p.delta_x)) return Status::InvalidArgument("delta_x must be finite and >= 0");
  if (!(p.delta_y >= 0) || !std::isfinite(p.delta_y)) return Status::InvalidArgument("delta_y must be finite and >= 0");
  if (p.q < 2 || p.q > kMaxQ) return Status::InvalidArgument("q must be in [2, 16]");
  if (p.leaf_capacity < p.q || p.leaf_capacity > 4096) return Status::InvalidArgument("leaf_capacity must be in [q, 4096]");
  if (!(p.spawn_nspp > 0)) return Status::InvalidArgument("spawn_nspp must be > 0");
  if (p.beam < 1 || p.beam > 64) return Status::InvalidArgument("beam must be in [1, 64]");
  if (!(p.rho2 > 0) || !(p.n_s >= 1)) return Status::InvalidArgument("rho2 must be > 0 and n_s >= 1");
  if (p.sw_live > 1) return Status::InvalidArgument("sw_live must be 0 or 1");
  for (const AmnesicParams* a : {&p.leaf_amnesic, &p.node_amnesic}) {
    if (!(a->t1 >= 1 && a->t2 > a->t1 && a->c >= 0 && a->m > 0)) {
      return Status::InvalidArgument("amnesic params need 1 <= t1 < t2, c >= 0, m > 0");
    }
  }
  return Status::Ok();
}

void HashConfig(const ModelConfig& c, Hasher& h) {
  h.UpdateString(c.kind);
  Fields(c, [&](auto v) { h.Update(&v, sizeof v); });
}

}  // namespace sail::engine::ihdr
