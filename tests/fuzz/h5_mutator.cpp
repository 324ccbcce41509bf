#include "h5_mutator.hpp"

#include <hdf5.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <iterator>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "fuzz_support.hpp"

extern "C" std::size_t LLVMFuzzerMutate(std::uint8_t* data, std::size_t size, std::size_t max_size);

namespace fs = std::filesystem;

namespace granflow::fuzz {

namespace {

using Rng = std::mt19937_64;

// Closes an HDF5 identifier of any kind.
struct Id {
  hid_t id = H5I_INVALID_HID;
  Id() = default;
  explicit Id(hid_t i) : id(i) {}
  Id(const Id&) = delete;
  Id& operator=(Id&& o) noexcept {
    std::swap(id, o.id);
    return *this;
  }
  ~Id() { close(); }
  void close() {
    if (id < 0) return;
    switch (H5Iget_type(id)) {
      case H5I_FILE: H5Fclose(id); break;
      case H5I_DATASET: H5Dclose(id); break;
      case H5I_DATASPACE: H5Sclose(id); break;
      case H5I_DATATYPE: H5Tclose(id); break;
      case H5I_ATTR: H5Aclose(id); break;
      case H5I_GENPROP_LST: H5Pclose(id); break;
      default: H5Oclose(id); break;
    }
    id = H5I_INVALID_HID;
  }
  bool ok() const { return id >= 0; }
};

struct Target {
  std::string object;     // path of a dataset, or of the object holding the attribute
  std::string attribute;  // empty for a dataset
};

struct Inventory {
  std::vector<std::string> datasets, groups;
  std::vector<Target> attributes;
  std::vector<std::string> links;  // every link name, hard links to one object included
};

herr_t collect_attribute(hid_t, const char* name, const H5A_info_t*, void* data) {
  auto* p = static_cast<std::pair<Inventory*, std::string>*>(data);
  p->first->attributes.push_back({p->second, name});
  return 0;
}

herr_t collect_link(hid_t, const char* name, const H5L_info_t*, void* data) {
  static_cast<Inventory*>(data)->links.push_back(std::string("/") + name);
  return 0;
}

herr_t collect_object(hid_t obj, const char* name, const H5O_info_t* info, void* data) {
  auto* inv = static_cast<Inventory*>(data);
  const std::string path = std::string("/") + (std::strcmp(name, ".") == 0 ? "" : name);
  if (info->type == H5O_TYPE_DATASET) inv->datasets.push_back(path);
  else if (info->type == H5O_TYPE_GROUP) inv->groups.push_back(path);
  std::pair<Inventory*, std::string> ctx{inv, path};
  H5Aiterate_by_name(obj, name, H5_INDEX_NAME, H5_ITER_NATIVE, nullptr, collect_attribute, &ctx, H5P_DEFAULT);
  return 0;
}

bool inventory(hid_t file, Inventory& inv) {
  if (H5Ovisit(file, H5_INDEX_NAME, H5_ITER_NATIVE, collect_object, &inv) < 0) return false;
  return H5Lvisit(file, H5_INDEX_NAME, H5_ITER_NATIVE, collect_link, &inv) >= 0;
}

template <class T>
const T& pick(const std::vector<T>& v, Rng& rng) {
  return v[std::uniform_int_distribution<std::size_t>(0, v.size() - 1)(rng)];
}
bool chance(Rng& rng, double p) { return std::uniform_real_distribution<double>(0, 1)(rng) < p; }

double interesting_double(double v, Rng& rng) {
  const double table[] = {std::numeric_limits<double>::quiet_NaN(),
                          std::numeric_limits<double>::infinity(),
                          -std::numeric_limits<double>::infinity(),
                          0.0,
                          -0.0,
                          1.0,
                          -1.0,
                          std::numeric_limits<double>::max(),
                          -std::numeric_limits<double>::max(),
                          std::numeric_limits<double>::denorm_min(),
                          1e300,
                          9.3e18,
                          2147483648.0,
                          -v,
                          v * 2,
                          v * 1e10,
                          v / 1e10,
                          std::nextafter(v, 1e300),
                          v + 1,
                          std::uniform_real_distribution<double>(-2, 2)(rng)};
  return table[std::uniform_int_distribution<std::size_t>(0, std::size(table) - 1)(rng)];
}

std::int64_t interesting_int(std::int64_t v, Rng& rng) {
  const auto u = static_cast<std::uint64_t>(v);  // neighbours wrap around, as bit flips would
  const std::int64_t table[] = {0,
                                -1,
                                1,
                                2,
                                255,
                                65536,
                                std::numeric_limits<std::int32_t>::max(),
                                std::numeric_limits<std::int32_t>::min(),
                                std::numeric_limits<std::int64_t>::max(),
                                std::numeric_limits<std::int64_t>::min(),
                                std::int64_t{1} << 31,
                                std::int64_t{1} << 40,
                                std::int64_t{1} << 62,
                                static_cast<std::int64_t>(u + 1),
                                static_cast<std::int64_t>(u - 1),
                                static_cast<std::int64_t>(0 - u),
                                v / 2,
                                std::uniform_int_distribution<std::int64_t>(-1000, 1000)(rng)};
  return table[std::uniform_int_distribution<std::size_t>(0, std::size(table) - 1)(rng)];
}

// A string edited the way a hand or a bug edits run.ini and friends.
std::string mutate_text(std::string s, Rng& rng) {
  const char* tokens[] = {"nan", "inf", "-inf", "1e309", "-1", "0", "auto", "", "1e-320", "18446744073709551616",
                          "0x10", " ", "=", "\n", "[run]", "mu-p = ", "grains = 50", "\xff\xfe", "-0", "1,2"};
  const std::string token = tokens[std::uniform_int_distribution<std::size_t>(0, std::size(tokens) - 1)(rng)];
  const int op = std::uniform_int_distribution<int>(0, 4)(rng);
  if (s.empty() || op == 0) return s + token;
  const std::size_t at = std::uniform_int_distribution<std::size_t>(0, s.size() - 1)(rng);
  if (op == 1) {  // the value of one line replaced
    const std::size_t eq = s.find('=', at), nl = s.find('\n', eq == std::string::npos ? at : eq);
    if (eq != std::string::npos) return s.substr(0, eq + 1) + " " + token + (nl == std::string::npos ? "" : s.substr(nl));
    return token + s;
  }
  if (op == 2) {  // a line deleted or duplicated
    const std::size_t begin = s.rfind('\n', at), end = s.find('\n', at);
    const std::size_t b = begin == std::string::npos ? 0 : begin + 1, e = end == std::string::npos ? s.size() : end + 1;
    return chance(rng, 0.5) ? s.erase(b, e - b) : s.insert(b, s.substr(b, e - b));
  }
  if (op == 3) return s.substr(0, at);  // truncated
  s.insert(at, token);
  return s;
}

// The element count of a dataspace, or -1 for more than `limit` (then its data are not touched).
hssize_t points(hid_t space, hssize_t limit = 1 << 20) {
  const hssize_t n = H5Sget_simple_extent_npoints(space);
  return n < 0 || n > limit ? -1 : n;
}

bool is_virtual(hid_t ds) {
  const Id dcpl(H5Dget_create_plist(ds));
  return dcpl.ok() && H5Pget_layout(dcpl.id) == H5D_VIRTUAL;
}

// Reads a dataset or attribute as doubles or int64s (by its class) or as text; writes it back.
struct Values {
  H5T_class_t klass = H5T_NO_CLASS;
  std::vector<double> f;
  std::vector<std::int64_t> i;
  std::string text;  // fixed-length strings, concatenated
  std::size_t width = 0;
};

bool read_values(hid_t obj, bool attribute, Values& v) {
  const Id type(attribute ? H5Aget_type(obj) : H5Dget_type(obj));
  const Id space(attribute ? H5Aget_space(obj) : H5Dget_space(obj));
  if (!type.ok() || !space.ok()) return false;
  const hssize_t n = points(space.id);
  if (n < 0) return false;
  v.klass = H5Tget_class(type.id);
  auto rd = [&](hid_t mem, void* buf) {
    return (attribute ? H5Aread(obj, mem, buf) : H5Dread(obj, mem, H5S_ALL, H5S_ALL, H5P_DEFAULT, buf)) >= 0;
  };
  if (v.klass == H5T_FLOAT) {
    v.f.resize(static_cast<std::size_t>(n));
    return n == 0 || rd(H5T_NATIVE_DOUBLE, v.f.data());
  }
  if (v.klass == H5T_INTEGER) {
    v.i.resize(static_cast<std::size_t>(n));
    return n == 0 || rd(H5T_NATIVE_INT64, v.i.data());
  }
  if (v.klass == H5T_STRING && H5Tis_variable_str(type.id) <= 0) {
    v.width = H5Tget_size(type.id);
    v.text.assign(v.width * static_cast<std::size_t>(n), '\0');
    return n == 0 || rd(type.id, v.text.data());
  }
  return false;
}

void mutate_values(Values& v, Rng& rng) {
  const bool all = chance(rng, 0.2);
  if (v.klass == H5T_FLOAT && !v.f.empty()) {
    if (all) {
      const double x = interesting_double(v.f[0], rng);
      std::fill(v.f.begin(), v.f.end(), x);
    } else if (chance(rng, 0.15)) {
      std::reverse(v.f.begin(), v.f.end());
    } else {
      for (int k = std::uniform_int_distribution<int>(1, 3)(rng); k > 0; --k) {
        double& x = v.f[std::uniform_int_distribution<std::size_t>(0, v.f.size() - 1)(rng)];
        x = interesting_double(x, rng);
      }
    }
  } else if (v.klass == H5T_INTEGER && !v.i.empty()) {
    if (all) {
      const std::int64_t x = interesting_int(v.i[0], rng);
      std::fill(v.i.begin(), v.i.end(), x);
    } else if (chance(rng, 0.15)) {
      std::reverse(v.i.begin(), v.i.end());
    } else {
      for (int k = std::uniform_int_distribution<int>(1, 3)(rng); k > 0; --k) {
        std::int64_t& x = v.i[std::uniform_int_distribution<std::size_t>(0, v.i.size() - 1)(rng)];
        x = interesting_int(x, rng);
      }
    }
  } else if (v.klass == H5T_STRING) {
    v.text = mutate_text(v.text.substr(0, v.text.find('\0')), rng);
    v.width = std::max<std::size_t>(1, v.text.size());
  }
}

// A fixed-length UTF-8 string type of `width` bytes, as common/h5.cpp writes them.
hid_t string_type(std::size_t width) {
  const hid_t t = H5Tcopy(H5T_C_S1);
  H5Tset_size(t, std::max<std::size_t>(1, width));
  H5Tset_strpad(t, H5T_STR_NULLPAD);
  H5Tset_cset(t, H5T_CSET_UTF8);
  return t;
}

// Rewrites the values of one dataset (not a virtual one: that would write into its sources) or
// attribute. A string is rewritten whole, as one scalar of its new length.
void set_values(hid_t file, const Target& t, Rng& rng) {
  const bool attribute = !t.attribute.empty();
  Id obj(attribute ? H5Aopen_by_name(file, t.object.c_str(), t.attribute.c_str(), H5P_DEFAULT, H5P_DEFAULT)
                   : H5Dopen2(file, t.object.c_str(), H5P_DEFAULT));
  if (!obj.ok() || (!attribute && is_virtual(obj.id))) return;
  Values v;
  if (!read_values(obj.id, attribute, v)) return;
  mutate_values(v, rng);
  if (v.klass == H5T_FLOAT) {
    if (!v.f.empty())
      attribute ? H5Awrite(obj.id, H5T_NATIVE_DOUBLE, v.f.data())
                : H5Dwrite(obj.id, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.f.data());
    return;
  }
  if (v.klass == H5T_INTEGER) {
    if (!v.i.empty())
      attribute ? H5Awrite(obj.id, H5T_NATIVE_INT64, v.i.data())
                : H5Dwrite(obj.id, H5T_NATIVE_INT64, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.i.data());
    return;
  }
  // Strings: delete and create again with the new length.
  obj.close();
  const Id type(string_type(v.width)), space(H5Screate(H5S_SCALAR));
  std::string buf = v.text;
  buf.resize(std::max<std::size_t>(1, v.width), '\0');
  if (attribute) {
    H5Adelete_by_name(file, t.object.c_str(), t.attribute.c_str(), H5P_DEFAULT);
    const Id a(H5Acreate_by_name(file, t.object.c_str(), t.attribute.c_str(), type.id, space.id, H5P_DEFAULT,
                                 H5P_DEFAULT, H5P_DEFAULT));
    if (a.ok()) H5Awrite(a.id, type.id, buf.data());
  } else {
    H5Ldelete(file, t.object.c_str(), H5P_DEFAULT);
    const Id d(H5Dcreate2(file, t.object.c_str(), type.id, space.id, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT));
    if (d.ok()) H5Dwrite(d.id, type.id, H5S_ALL, H5S_ALL, H5P_DEFAULT, buf.data());
  }
}

// Replaces a dataset by a plain chunked one of another shape or type, keeping what of the old
// values fits (read through HDF5's conversion, so a virtual dataset becomes a plain copy).
void reshape_or_retype(hid_t file, const std::string& path, Rng& rng) {
  Id ds(H5Dopen2(file, path.c_str(), H5P_DEFAULT));
  if (!ds.ok()) return;
  const Id space(H5Dget_space(ds.id)), old_type(H5Dget_type(ds.id));
  const int rank = H5Sget_simple_extent_ndims(space.id);
  if (rank < 0 || rank > 8) return;
  std::vector<hsize_t> dims(static_cast<std::size_t>(rank));
  H5Sget_simple_extent_dims(space.id, dims.data(), nullptr);
  Id type(H5Tcopy(old_type.id));
  bool huge = false;
  const int op = std::uniform_int_distribution<int>(0, 5)(rng);
  if (op <= 2 && rank > 0) {  // one dimension changed
    hsize_t& d = dims[std::uniform_int_distribution<std::size_t>(0, dims.size() - 1)(rng)];
    const hsize_t options[] = {0, 1, d + 1, d > 0 ? d - 1 : 2, 2 * d + 1, d / 2};
    d = options[std::uniform_int_distribution<std::size_t>(0, std::size(options) - 1)(rng)];
  } else if (op == 3) {  // the rank changed
    if (chance(rng, 0.5) || dims.empty()) dims.push_back(2);
    else dims.pop_back();
  } else if (op == 4) {  // a huge declared extent with no storage written
    if (dims.empty()) dims.push_back(1);
    dims[0] = hsize_t{1} << std::uniform_int_distribution<int>(24, 44)(rng);
    huge = true;
  } else {  // another element type
    const hid_t types[] = {H5T_NATIVE_DOUBLE, H5T_NATIVE_FLOAT, H5T_NATIVE_INT64, H5T_NATIVE_INT32, H5T_NATIVE_UINT8,
                           H5T_NATIVE_UINT64};
    type = Id(H5Tcopy(types[std::uniform_int_distribution<std::size_t>(0, std::size(types) - 1)(rng)]));
    if (chance(rng, 0.15)) type = Id(string_type(8));
  }
  const H5T_class_t klass = H5Tget_class(type.id);
  const bool numeric = klass == H5T_FLOAT || klass == H5T_INTEGER;
  // The old values as doubles (when there are not too many and they are numbers).
  std::vector<double> old;
  const hssize_t n_old = points(space.id);
  const H5T_class_t old_class = H5Tget_class(old_type.id);
  if (n_old > 0 && (old_class == H5T_FLOAT || old_class == H5T_INTEGER)) {
    old.resize(static_cast<std::size_t>(n_old));
    if (H5Dread(ds.id, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, old.data()) < 0) old.clear();
  }
  ds.close();
  if (H5Ldelete(file, path.c_str(), H5P_DEFAULT) < 0) return;
  const Id new_space(dims.empty() ? H5Screate(H5S_SCALAR)
                                  : H5Screate_simple(static_cast<int>(dims.size()), dims.data(), nullptr));
  const Id dcpl(H5Pcreate(H5P_DATASET_CREATE));
  if (!dims.empty() && std::all_of(dims.begin(), dims.end(), [](hsize_t d) { return d > 0; })) {
    std::vector<hsize_t> chunk(dims.size());
    for (std::size_t k = 0; k < dims.size(); ++k) chunk[k] = std::min<hsize_t>(dims[k], 64);
    H5Pset_chunk(dcpl.id, static_cast<int>(chunk.size()), chunk.data());
  }
  const Id lcpl(H5Pcreate(H5P_LINK_CREATE));
  H5Pset_create_intermediate_group(lcpl.id, 1);
  const Id nds(H5Dcreate2(file, path.c_str(), type.id, new_space.id, lcpl.id, dcpl.id, H5P_DEFAULT));
  if (!nds.ok() || huge || !numeric) return;
  const hssize_t n_new = points(new_space.id);
  if (n_new <= 0) return;
  std::vector<double> values(static_cast<std::size_t>(n_new), 0.0);
  std::copy_n(old.begin(), std::min(old.size(), values.size()), values.begin());
  H5Dwrite(nds.id, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, values.data());
}

// One structural mutation of the open file; false when there was nothing to do.
bool mutate_structure(hid_t file, const Inventory& inv, Rng& rng) {
  const int op = std::uniform_int_distribution<int>(0, 99)(rng);
  if (op < 45 && !inv.datasets.empty()) {
    set_values(file, {pick(inv.datasets, rng), ""}, rng);
  } else if (op < 60 && !inv.attributes.empty()) {
    set_values(file, pick(inv.attributes, rng), rng);
  } else if (op < 85 && !inv.datasets.empty()) {
    reshape_or_retype(file, pick(inv.datasets, rng), rng);
  } else if (op < 93 && !inv.links.empty()) {
    H5Ldelete(file, pick(inv.links, rng).c_str(), H5P_DEFAULT);
  } else if (!inv.attributes.empty()) {
    const Target& t = pick(inv.attributes, rng);
    H5Adelete_by_name(file, t.object.c_str(), t.attribute.c_str(), H5P_DEFAULT);
  } else {
    return false;
  }
  return true;
}

std::vector<std::uint8_t> read_bytes(const fs::path& file) {
  std::ifstream in(file, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

}  // namespace

std::size_t mutate_hdf5(std::uint8_t* data, std::size_t size, std::size_t max_size, unsigned seed,
                        const std::function<void(const fs::path&)>& after) {
  Rng rng(seed);
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  // A quarter of the time, and whenever the input is no longer a readable HDF5 file: bytes.
  if (chance(rng, 0.25)) return LLVMFuzzerMutate(data, size, max_size);
  const fs::path file = scratch() / "mutating.h5";
  write_file(file, data, size);
  {
    // Only a file that HDF5 reads whole, read-only, is opened for writing.
    Inventory inv;
    {
      const Id f(H5Fopen(file.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT));
      if (!f.ok() || !inventory(f.id, inv) || inv.datasets.empty()) return LLVMFuzzerMutate(data, size, max_size);
    }
    const Id f(H5Fopen(file.c_str(), H5F_ACC_RDWR, H5P_DEFAULT));
    if (!f.ok()) return LLVMFuzzerMutate(data, size, max_size);
    for (int k = chance(rng, 0.7) ? 1 : 2; k > 0; --k)
      if (!mutate_structure(f.id, inv, rng)) break;
  }
  if (after) after(file);
  const std::vector<std::uint8_t> out = read_bytes(file);
  if (out.empty() || out.size() > max_size) return LLVMFuzzerMutate(data, size, max_size);
  std::memcpy(data, out.data(), out.size());
  return out.size();
}

}  // namespace granflow::fuzz
