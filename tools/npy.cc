#include "tools/npy.h"

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <sstream>

namespace sail::tools {
namespace {

// Value of key in a numpy header dict, e.g. 'descr': '<f4' -> "'<f4'".
std::string Field(const std::string& h, const std::string& key) {
  const size_t k = h.find("'" + key + "'");
  if (k == std::string::npos) return {};
  size_t p = h.find(':', k);
  if (p == std::string::npos) return {};
  ++p;
  while (p < h.size() && h[p] == ' ') ++p;
  if (p < h.size() && h[p] == '(') {
    const size_t e = h.find(')', p);
    return e == std::string::npos ? std::string() : h.substr(p, e - p + 1);
  }
  size_t e = p;
  if (p < h.size() && (h[p] == '\'' || h[p] == '"')) {
    e = h.find(h[p], p + 1);
    return e == std::string::npos ? std::string() : h.substr(p, e - p + 1);
  }
  while (e < h.size() && h[e] != ',' && h[e] != '}') ++e;
  return h.substr(p, e - p);
}

}  // namespace

StatusOr<Matrix> ReadNpy(const std::string& path) {
  FILE* f = std::fopen(path.c_str(), "rb");
  if (f == nullptr) return Status::FromErrno(errno, path);
  std::string bytes;
  char buf[1 << 16];
  size_t got;
  while ((got = std::fread(buf, 1, sizeof buf, f)) > 0) bytes.append(buf, got);
  const bool read_error = std::ferror(f) != 0;
  std::fclose(f);
  if (read_error) return Status::IOError(path + ": read failed");
  const std::string where = path + ": ";
  if (bytes.size() < 10 || bytes.compare(0, 6, "\x93NUMPY") != 0) {
    return Status::InvalidArgument(where + "not a .npy file");
  }
  const int major = static_cast<unsigned char>(bytes[6]);
  size_t hlen, off;
  if (major == 1) {
    hlen = static_cast<unsigned char>(bytes[8]) | (static_cast<size_t>(static_cast<unsigned char>(bytes[9])) << 8);
    off = 10;
  } else if (major == 2 || major == 3) {
    if (bytes.size() < 12) return Status::InvalidArgument(where + "truncated .npy header");
    uint32_t l;
    std::memcpy(&l, bytes.data() + 8, 4);
    hlen = l;
    off = 12;
  } else {
    return Status::InvalidArgument(where + "unsupported .npy version " + std::to_string(major));
  }
  if (bytes.size() < off + hlen) return Status::InvalidArgument(where + "truncated .npy header");
  const std::string h = bytes.substr(off, hlen);
  const std::string descr = Field(h, "descr");
  if (descr != "'<f4'") {
    return Status::InvalidArgument(where + "wrong dtype " + (descr.empty() ? "?" : descr) +
                                   " (need little-endian float32 '<f4')");
  }
  if (Field(h, "fortran_order") != "False") return Status::InvalidArgument(where + "array is not in C order");
  const std::string shape = Field(h, "shape");
  std::vector<uint64_t> dims;
  {
    std::string s = shape.size() >= 2 ? shape.substr(1, shape.size() - 2) : std::string();
    std::stringstream ss(s);
    std::string tok;
    while (std::getline(ss, tok, ',')) {
      size_t a = tok.find_first_not_of(' ');
      if (a == std::string::npos) continue;
      tok = tok.substr(a);
      char* end = nullptr;
      const unsigned long long v = std::strtoull(tok.c_str(), &end, 10);
      if (end == tok.c_str()) return Status::InvalidArgument(where + "bad shape " + shape);
      dims.push_back(v);
    }
  }
  if (dims.size() != 2) {
    return Status::InvalidArgument(where + "wrong shape " + (shape.empty() ? "?" : shape) +
                                   " (need a 2-D array: one row per sample)");
  }
  Matrix m;
  m.rows = dims[0];
  m.cols = dims[1];
  const size_t data_off = off + hlen;
  if (m.cols == 0 || m.rows > (1ull << 40) / std::max<uint64_t>(1, m.cols)) {
    return Status::InvalidArgument(where + "empty or oversized rows (shape " + shape + ")");
  }
  const uint64_t need = m.rows * m.cols * 4;
  if (bytes.size() - data_off != need) {
    return Status::InvalidArgument(where + "data size " + std::to_string(bytes.size() - data_off) +
                                   " bytes does not match shape " + shape);
  }
  m.data.resize(m.rows * m.cols);
  std::memcpy(m.data.data(), bytes.data() + data_off, need);
  for (uint64_t r = 0; r < m.rows; ++r) {
    for (uint64_t c = 0; c < m.cols; ++c) {
      if (!std::isfinite(m.data[r * m.cols + c])) {
        return Status::InvalidArgument(where + "row " + std::to_string(r) + " holds a NaN or infinite value");
      }
    }
  }
  return m;
}

Status WriteNpy(const std::string& path, const Matrix& m) {
  std::string h = "{'descr': '<f4', 'fortran_order': False, 'shape': (" + std::to_string(m.rows) + ", " +
                  std::to_string(m.cols) + "), }";
  const size_t total = 10 + h.size() + 1;
  h.append((64 - total % 64) % 64, ' ');
  h.push_back('\n');
  std::string out = "\x93NUMPY";
  out.push_back('\x01');
  out.push_back('\x00');
  out.push_back(static_cast<char>(h.size() & 0xff));
  out.push_back(static_cast<char>(h.size() >> 8));
  out += h;
  const std::string tmp = path + ".tmp";
  FILE* f = std::fopen(tmp.c_str(), "wb");
  if (f == nullptr) return Status::FromErrno(errno, "open " + tmp);
  bool ok = std::fwrite(out.data(), 1, out.size(), f) == out.size();
  ok = ok && std::fwrite(m.data.data(), 4, m.data.size(), f) == m.data.size();
  ok = (std::fclose(f) == 0) && ok;
  if (!ok) return Status::IOError("write " + tmp + " failed");
  if (std::rename(tmp.c_str(), path.c_str()) != 0) return Status::FromErrno(errno, "rename " + tmp);
  return Status::Ok();
}

}  // namespace sail::tools
