#include "h5.hpp"

#include <fmt/format.h>
#include <stdlib.h>
#include <string.h>

#include "error.hpp"
#include "text.hpp"

namespace granflow::h5 {

void quiet_errors_in_this_thread() { H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr); }

namespace {

// HDF5 reads HDF5_VDS_PREFIX once, when the library starts (its datasets' package keeps the
// value), and then takes every virtual dataset's sources from under it first: a run's frames
// would come from another run's segments. So it leaves the environment before anything can start
// HDF5 (set_up_hdf5 below does, and other files' static objects might): in a constructor run
// before every C++ static object of the program (priority 101). Kept for dropped_vds_prefix.
char* g_dropped_vds_prefix = nullptr;  // (constant-initialised: null before any constructor runs)

[[gnu::constructor(101)]] void drop_vds_prefix_before_hdf5_starts() {
  if (const char* value = std::getenv("HDF5_VDS_PREFIX")) {
    g_dropped_vds_prefix = ::strdup(value);
    ::unsetenv("HDF5_VDS_PREFIX");
  }
}

// Once, before any other HDF5 call: switch HDF5's automatic error printing off (we report
// errors ourselves), and keep HDF5 from closing files at process exit. A file whose close failed
// (a full disk) stays in HDF5's tables, and closing it again from the exit handler crashes
// HDF5 1.10; every file we open is closed by its owner, so there is nothing left to close.
struct SetUpHdf5 {
  SetUpHdf5() {
    H5dont_atexit();
    quiet_errors_in_this_thread();
  }
};
const SetUpHdf5 set_up_hdf5;

}  // namespace

std::optional<std::string> dropped_vds_prefix() {
  if (g_dropped_vds_prefix == nullptr) return std::nullopt;
  return std::string(g_dropped_vds_prefix);
}

namespace {

// The operating system's reason behind the HDF5 error just raised, if there is one ("No space
// left on device"): HDF5's file drivers put it into the message of the innermost error.
std::string system_reason() {
  std::string reason;
  H5Ewalk2(
      H5E_DEFAULT, H5E_WALK_UPWARD,
      [](unsigned, const H5E_error2_t* e, void* data) -> herr_t {
        auto& r = *static_cast<std::string*>(data);
        if (!r.empty() || e->desc == nullptr) return 0;
        const std::string desc = e->desc;
        const std::string key = "error message = '";
        const auto at = desc.find(key);
        if (at == std::string::npos) return 0;
        const auto start = at + key.size();
        r = desc.substr(start, desc.find('\'', start) - start);
        return 0;
      },
      &reason);
  return reason;
}

[[noreturn]] void fail(const std::string& what, const std::string& file) {
  const std::string reason = system_reason();
  throw IoError(reason.empty() ? fmt::format("HDF5: cannot {} in '{}'", what, file)
                               : fmt::format("HDF5: cannot {} in '{}': {}", what, file, reason));
}

}  // namespace

hid_t check(hid_t id, const std::string& what, const std::string& file) {
  if (id < 0) fail(what, file);
  return id;
}

void check_status(herr_t status, const std::string& what, const std::string& file) {
  if (status < 0) fail(what, file);
}

namespace {

Handle make_dataset(const File& f, const std::string& path, hid_t type, const std::vector<hsize_t>& dims) {
  Handle space(check(H5Screate_simple(static_cast<int>(dims.size()), dims.data(), nullptr), "create dataspace", f.path()));
  Handle lcpl(H5Pcreate(H5P_LINK_CREATE));
  H5Pset_create_intermediate_group(lcpl.id(), 1);
  return Handle(check(H5Dcreate2(f.id(), path.c_str(), type, space.id(), lcpl.id(), H5P_DEFAULT, H5P_DEFAULT),
                      "create dataset " + path, f.path()));
}

template <class T>
void write_array(const File& f, const std::string& path, hid_t type, const T* data, std::vector<hsize_t> dims) {
  Handle ds = make_dataset(f, path, type, dims);
  hsize_t n = 1;
  for (auto d : dims) n *= d;
  if (n > 0) check_status(H5Dwrite(ds.id(), type, H5S_ALL, H5S_ALL, H5P_DEFAULT, data), "write " + path, f.path());
}

Handle open_dataset(const File& f, const std::string& path) {
  if (!exists(f, path)) throw IoError(fmt::format("'{}': dataset {} is missing", f.path(), path));
  return Handle(check(H5Dopen2(f.id(), path.c_str(), H5P_DEFAULT), "open dataset " + path, f.path()));
}

std::vector<hsize_t> dims_of(const File& f, const Handle& ds, const std::string& path) {
  Handle space(check(H5Dget_space(ds.id()), "get dataspace of " + path, f.path()));
  int rank = H5Sget_simple_extent_ndims(space.id());
  if (rank < 0) throw IoError(fmt::format("'{}': cannot read the shape of {}", f.path(), path));
  std::vector<hsize_t> dims(static_cast<std::size_t>(rank));
  H5Sget_simple_extent_dims(space.id(), dims.data(), nullptr);
  return dims;
}

// The most one read allocates. Far above any granflow dataset (the largest, a checkpoint's pair
// arrays at 10^7 grains, are about 300 MB), far below what a damaged shape can declare.
constexpr std::uint64_t kMaxReadBytes = std::uint64_t{512} << 20;
// The longest string read (run.ini, the parameter hash, version texts are a few hundred bytes).
constexpr std::size_t kMaxStringBytes = std::size_t{16} << 20;

// The element count of a dataset of shape `dims` read as `element_size`-byte values, once it is
// known to be allocatable: the count does not overflow, the bytes stay within kMaxReadBytes, and
// an unfiltered, non-virtual dataset really stores that many values in the file (a shape that
// claims more than the file holds is damage, not data: granflow writes every value it declares).
std::size_t checked_count(const File& f, hid_t ds, hid_t file_type, const std::string& path,
                          const std::vector<hsize_t>& dims, std::size_t element_size) {
  std::uint64_t n = 1;
  for (hsize_t d : dims)
    if (__builtin_mul_overflow(n, static_cast<std::uint64_t>(d), &n) || n > kMaxReadBytes / element_size)
      throw IoError(fmt::format("'{}': dataset {} declares a shape of more than {} MiB: it is damaged", f.path(), path,
                                kMaxReadBytes >> 20));
  const std::size_t file_element = H5Tget_size(file_type);
  if (H5Tget_class(file_type) != H5T_STRING && (file_element == 0 || file_element > 16))
    throw IoError(fmt::format("'{}': dataset {} has {}-byte elements: it is damaged", f.path(), path, file_element));
  Handle dcpl(check(H5Dget_create_plist(ds), "get the creation properties of " + path, f.path()));
  if (H5Pget_layout(dcpl.id()) != H5D_VIRTUAL && H5Pget_nfilters(dcpl.id()) == 0) {
    const std::uint64_t stored = H5Dget_storage_size(ds), declared = n * file_element;
    if (stored < declared)
      throw IoError(fmt::format("'{}': dataset {} declares {} values ({} bytes), but the file stores {} bytes of them: "
                                "it is damaged",
                                f.path(), path, n, declared, stored));
  }
  return static_cast<std::size_t>(n);
}

template <class T>
std::vector<T> read_array(const File& f, const std::string& path, hid_t mem_type, H5T_class_t klass, int want_rank,
                          std::vector<hsize_t>* dims_out = nullptr) {
  Handle ds = open_dataset(f, path);
  Handle type(check(H5Dget_type(ds.id()), "get type of " + path, f.path()));
  if (H5Tget_class(type.id()) != klass)
    throw IoError(fmt::format("'{}': dataset {} has the wrong type", f.path(), path));
  auto dims = dims_of(f, ds, path);
  if (static_cast<int>(dims.size()) != want_rank)
    throw IoError(fmt::format("'{}': dataset {} has rank {}, expected {}", f.path(), path, dims.size(), want_rank));
  const std::size_t n = checked_count(f, ds.id(), type.id(), path, dims, sizeof(T));
  std::vector<T> out(n);
  if (n > 0) check_status(H5Dread(ds.id(), mem_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, out.data()), "read " + path, f.path());
  if (dims_out) *dims_out = dims;
  return out;
}

Handle open_object(const File& f, const std::string& object) {
  return Handle(check(H5Oopen(f.id(), object.c_str(), H5P_DEFAULT), "open " + object, f.path()));
}

void replace_attribute(hid_t obj, const std::string& name) {
  if (H5Aexists(obj, name.c_str()) > 0) H5Adelete(obj, name.c_str());
}

}  // namespace

Handle& Handle::operator=(Handle&& o) noexcept {
  if (this != &o) {
    close();
    id_ = o.id_;
    o.id_ = H5I_INVALID_HID;
  }
  return *this;
}

void Handle::close() {
  if (id_ < 0) return;
  switch (H5Iget_type(id_)) {
    case H5I_FILE: H5Fclose(id_); break;
    case H5I_GROUP: H5Gclose(id_); break;
    case H5I_DATASET: H5Dclose(id_); break;
    case H5I_DATASPACE: H5Sclose(id_); break;
    case H5I_DATATYPE: H5Tclose(id_); break;
    case H5I_ATTR: H5Aclose(id_); break;
    case H5I_GENPROP_LST: H5Pclose(id_); break;
    default: H5Oclose(id_); break;
  }
  id_ = H5I_INVALID_HID;
}

File File::create(const std::filesystem::path& path, hsize_t page_aligned_from) {
  File f;
  f.path_ = path.string();
  // The HDF5 1.10 file format (superblock 3, object headers 2, compact groups, fixed and
  // extensible array chunk indexes) rather than the 1.8-compatible default: every piece of file
  // metadata then carries a checksum that HDF5 verifies on reading, so a damaged file is refused
  // instead of parsed, and the files are smaller. Readable by HDF5 >= 1.10 (Debian 12's h5py
  // too); virtual datasets need 1.10 anyway. Pinned to 1.10, not "latest", so that a newer HDF5
  // still writes files that 1.10 reads.
  Handle fapl(check(H5Pcreate(H5P_FILE_ACCESS), "create a file access list", f.path_));
  check_status(H5Pset_libver_bounds(fapl.id(), H5F_LIBVER_V110, H5F_LIBVER_V110), "set the file format", f.path_);
  if (page_aligned_from > 0)
    check_status(H5Pset_alignment(fapl.id(), page_aligned_from, 4096), "set the file's alignment", f.path_);
  f.h_ = Handle(check(H5Fcreate(f.path_.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, fapl.id()), "create file", f.path_));
  return f;
}

File File::open_read(const std::filesystem::path& path) {
  File f;
  f.path_ = path.string();
  if (!std::filesystem::exists(path)) throw IoError(fmt::format("'{}' does not exist", f.path_));
  // (Opening a FIFO or a device would wait on it forever.)
  if (!std::filesystem::is_regular_file(path)) throw IoError(fmt::format("'{}' is not a regular file", f.path_));
  if (H5Fis_hdf5(f.path_.c_str()) <= 0) throw IoError(fmt::format("'{}' is not an HDF5 file", f.path_));
  f.h_ = Handle(check(H5Fopen(f.path_.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), "open file", f.path_));
  return f;
}

void File::flush() { check_status(H5Fflush(h_.id(), H5F_SCOPE_GLOBAL), "flush", path_); }

void File::close() {
  const hid_t id = h_.release();
  if (id >= 0) check_status(H5Fclose(id), "close", path_);
}

void create_group(const File& f, const std::string& path) {
  Handle lcpl(H5Pcreate(H5P_LINK_CREATE));
  H5Pset_create_intermediate_group(lcpl.id(), 1);
  Handle g(check(H5Gcreate2(f.id(), path.c_str(), lcpl.id(), H5P_DEFAULT, H5P_DEFAULT), "create group " + path, f.path()));
}

bool exists(const File& f, const std::string& path) {
  // Walk the path so that a missing intermediate group is "absent", not an error.
  std::string partial;
  std::size_t pos = 1;
  while (pos <= path.size()) {
    std::size_t next = path.find('/', pos);
    if (next == std::string::npos) next = path.size();
    partial = path.substr(0, next);
    if (H5Lexists(f.id(), partial.c_str(), H5P_DEFAULT) <= 0) return false;
    pos = next + 1;
  }
  return true;
}

void write(const File& f, const std::string& path, std::span<const double> v) {
  write_array(f, path, H5T_NATIVE_DOUBLE, v.data(), {v.size()});
}
void write(const File& f, const std::string& path, std::span<const std::int64_t> v) {
  write_array(f, path, H5T_NATIVE_INT64, v.data(), {v.size()});
}
void write(const File& f, const std::string& path, std::span<const std::int32_t> v) {
  write_array(f, path, H5T_NATIVE_INT32, v.data(), {v.size()});
}
void write_matrix(const File& f, const std::string& path, const std::vector<double>& v, std::size_t rows,
                  std::size_t cols) {
  if (v.size() != rows * cols) throw IoError(fmt::format("'{}': {} has {} values, not {} x {}", f.path(), path, v.size(), rows, cols));
  write_array(f, path, H5T_NATIVE_DOUBLE, v.data(), {rows, cols});
}
void write_scalar(const File& f, const std::string& path, double x) { write_array(f, path, H5T_NATIVE_DOUBLE, &x, {}); }
void write_scalar(const File& f, const std::string& path, std::int64_t x) {
  write_array(f, path, H5T_NATIVE_INT64, &x, {});
}

namespace {
Handle string_type(std::size_t n) {
  Handle t(H5Tcopy(H5T_C_S1));
  H5Tset_size(t.id(), n == 0 ? 1 : n);
  H5Tset_strpad(t.id(), H5T_STR_NULLPAD);
  H5Tset_cset(t.id(), H5T_CSET_UTF8);
  return t;
}
}  // namespace

void write_string(const File& f, const std::string& path, const std::string& s) {
  Handle t = string_type(s.size());
  Handle space(H5Screate(H5S_SCALAR));
  Handle lcpl(H5Pcreate(H5P_LINK_CREATE));
  H5Pset_create_intermediate_group(lcpl.id(), 1);
  Handle ds(check(H5Dcreate2(f.id(), path.c_str(), t.id(), space.id(), lcpl.id(), H5P_DEFAULT, H5P_DEFAULT),
                  "create " + path, f.path()));
  std::string padded = s.empty() ? std::string(1, '\0') : s;
  check_status(H5Dwrite(ds.id(), t.id(), H5S_ALL, H5S_ALL, H5P_DEFAULT, padded.data()), "write " + path, f.path());
}

void hard_link(const File& f, const std::string& target, const std::string& link) {
  check_status(H5Lcreate_hard(f.id(), target.c_str(), f.id(), link.c_str(), H5P_DEFAULT, H5P_DEFAULT),
               "link " + link + " to " + target, f.path());
}

void set_attribute(const File& f, const std::string& object, const std::string& name, const std::string& value) {
  Handle obj = open_object(f, object);
  replace_attribute(obj.id(), name);
  Handle t = string_type(value.size());
  Handle space(H5Screate(H5S_SCALAR));
  Handle a(check(H5Acreate2(obj.id(), name.c_str(), t.id(), space.id(), H5P_DEFAULT, H5P_DEFAULT),
                 "create attribute " + name, f.path()));
  std::string padded = value.empty() ? std::string(1, '\0') : value;
  check_status(H5Awrite(a.id(), t.id(), padded.data()), "write attribute " + name, f.path());
}

namespace {
template <class T>
void numeric_attribute(const File& f, const std::string& object, const std::string& name, hid_t type, const T* v,
                       std::size_t n, bool scalar) {
  Handle obj = open_object(f, object);
  replace_attribute(obj.id(), name);
  hsize_t dims[1] = {n};
  Handle space(scalar ? H5Screate(H5S_SCALAR) : H5Screate_simple(1, dims, nullptr));
  Handle a(check(H5Acreate2(obj.id(), name.c_str(), type, space.id(), H5P_DEFAULT, H5P_DEFAULT),
                 "create attribute " + name, f.path()));
  check_status(H5Awrite(a.id(), type, v), "write attribute " + name, f.path());
}
}  // namespace

void set_attribute(const File& f, const std::string& object, const std::string& name, double value) {
  numeric_attribute(f, object, name, H5T_NATIVE_DOUBLE, &value, 1, true);
}
void set_attribute(const File& f, const std::string& object, const std::string& name, std::int64_t value) {
  numeric_attribute(f, object, name, H5T_NATIVE_INT64, &value, 1, true);
}
void set_attribute(const File& f, const std::string& object, const std::string& name, std::uint64_t value) {
  numeric_attribute(f, object, name, H5T_NATIVE_UINT64, &value, 1, true);
}
void set_attribute(const File& f, const std::string& object, const std::string& name,
                   const std::vector<std::uint64_t>& values) {
  numeric_attribute(f, object, name, H5T_NATIVE_UINT64, values.data(), values.size(), false);
}
void set_attribute(const File& f, const std::string& object, const std::string& name, const std::vector<int>& values) {
  numeric_attribute(f, object, name, H5T_NATIVE_INT, values.data(), values.size(), false);
}
void set_attribute(const File& f, const std::string& object, const std::string& name,
                   const std::vector<std::string>& values) {
  std::size_t width = 1;
  for (const auto& s : values) width = std::max(width, s.size());
  std::string buf(width * values.size(), '\0');
  for (std::size_t i = 0; i < values.size(); ++i) buf.replace(i * width, values[i].size(), values[i]);
  Handle obj = open_object(f, object);
  replace_attribute(obj.id(), name);
  Handle t = string_type(width);
  hsize_t dims[1] = {values.size()};
  Handle space(H5Screate_simple(1, dims, nullptr));
  Handle a(check(H5Acreate2(obj.id(), name.c_str(), t.id(), space.id(), H5P_DEFAULT, H5P_DEFAULT),
                 "create attribute " + name, f.path()));
  check_status(H5Awrite(a.id(), t.id(), buf.data()), "write attribute " + name, f.path());
}

std::vector<double> read_doubles(const File& f, const std::string& path) {
  return read_array<double>(f, path, H5T_NATIVE_DOUBLE, H5T_FLOAT, 1);
}
std::vector<std::int64_t> read_int64s(const File& f, const std::string& path) {
  return read_array<std::int64_t>(f, path, H5T_NATIVE_INT64, H5T_INTEGER, 1);
}
std::vector<std::int32_t> read_int32s(const File& f, const std::string& path) {
  return read_array<std::int32_t>(f, path, H5T_NATIVE_INT32, H5T_INTEGER, 1);
}
std::vector<double> read_matrix(const File& f, const std::string& path, std::size_t& rows, std::size_t& cols) {
  std::vector<hsize_t> dims;
  auto v = read_array<double>(f, path, H5T_NATIVE_DOUBLE, H5T_FLOAT, 2, &dims);
  rows = dims[0];
  cols = dims[1];
  return v;
}
double read_scalar_double(const File& f, const std::string& path) {
  return read_array<double>(f, path, H5T_NATIVE_DOUBLE, H5T_FLOAT, 0).at(0);
}
std::int64_t read_scalar_int64(const File& f, const std::string& path) {
  return read_array<std::int64_t>(f, path, H5T_NATIVE_INT64, H5T_INTEGER, 0).at(0);
}

namespace {
std::string read_string_from(const File& f, hid_t obj, bool attribute, const std::string& what) {
  Handle type(check(attribute ? H5Aget_type(obj) : H5Dget_type(obj), "get type of " + what, f.path()));
  if (H5Tget_class(type.id()) != H5T_STRING) throw IoError(fmt::format("'{}': {} is not a string", f.path(), what));
  if (H5Tis_variable_str(type.id()) > 0) throw IoError(fmt::format("'{}': {} is a variable-length string", f.path(), what));
  // One string of a sane length (HDF5 reads every element into the buffer: exactly one must fit).
  Handle space(check(attribute ? H5Aget_space(obj) : H5Dget_space(obj), "get dataspace of " + what, f.path()));
  if (H5Sget_simple_extent_npoints(space.id()) != 1)
    throw IoError(fmt::format("'{}': {} is not a single string", f.path(), what));
  const std::size_t n = H5Tget_size(type.id());
  if (n > kMaxStringBytes)
    throw IoError(fmt::format("'{}': {} declares a string of {} bytes (at most {}): it is damaged", f.path(), what, n,
                              kMaxStringBytes));
  if (!attribute) checked_count(f, obj, type.id(), what, {}, n);
  std::string s(n, '\0');
  Handle mem = string_type(n);
  herr_t st = attribute ? H5Aread(obj, mem.id(), s.data()) : H5Dread(obj, mem.id(), H5S_ALL, H5S_ALL, H5P_DEFAULT, s.data());
  check_status(st, "read " + what, f.path());
  s.resize(s.find('\0') == std::string::npos ? s.size() : s.find('\0'));
  // Written as UTF-8 (string_type); anything else is damage, refused here rather than by a JSON writer later.
  if (!is_valid_utf8(s)) throw IoError(fmt::format("'{}': {} is not valid UTF-8", f.path(), what));
  return s;
}
}  // namespace

std::string read_string(const File& f, const std::string& path) {
  Handle ds = open_dataset(f, path);
  return read_string_from(f, ds.id(), false, path);
}

std::string read_string_attribute(const File& f, const std::string& object, const std::string& name) {
  Handle obj = open_object(f, object);
  if (H5Aexists(obj.id(), name.c_str()) <= 0)
    throw IoError(fmt::format("'{}': attribute {} of {} is missing", f.path(), name, object));
  Handle a(check(H5Aopen(obj.id(), name.c_str(), H5P_DEFAULT), "open attribute " + name, f.path()));
  return read_string_from(f, a.id(), true, object + "@" + name);
}

std::vector<hsize_t> extent(const File& f, const std::string& path) { return dims_of(f, open_dataset(f, path), path); }

std::vector<double> read_block(const File& f, const std::string& path, const std::vector<hsize_t>& start,
                               const std::vector<hsize_t>& count, hid_t access) {
  Handle ds(check(H5Dopen2(f.id(), path.c_str(), access), "open dataset " + path, f.path()));
  Handle space(check(H5Dget_space(ds.id()), "get dataspace of " + path, f.path()));
  const int rank = H5Sget_simple_extent_ndims(space.id());
  if (rank != static_cast<int>(count.size()) || start.size() != count.size())
    throw InputError(fmt::format("'{}': {} has rank {}, expected {}", f.path(), path, rank, count.size()));
  std::vector<hsize_t> dims(count.size());
  H5Sget_simple_extent_dims(space.id(), dims.data(), nullptr);
  for (std::size_t k = 0; k < dims.size(); ++k)
    if (start[k] > dims[k] || count[k] > dims[k] - start[k])
      throw InputError(fmt::format("'{}': {} is too small (dimension {} is {}, {} needed)", f.path(), path, k, dims[k],
                                   start[k] + count[k]));
  hsize_t n = 1;
  for (hsize_t c : count) n *= c;
  std::vector<double> out(n);
  if (n == 0) return out;
  check_status(H5Sselect_hyperslab(space.id(), H5S_SELECT_SET, start.data(), nullptr, count.data(), nullptr),
               "select in " + path, f.path());
  Handle mem(check(H5Screate_simple(static_cast<int>(count.size()), count.data(), nullptr), "create dataspace", f.path()));
  check_status(H5Dread(ds.id(), H5T_NATIVE_DOUBLE, mem.id(), space.id(), H5P_DEFAULT, out.data()), "read " + path,
               f.path());
  return out;
}

}  // namespace granflow::h5
